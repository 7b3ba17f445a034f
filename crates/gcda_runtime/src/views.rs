//! Algorithm 1, lines 3-7: raw stereo image -> global image -> (gaze) -> foveated crop.

use gcda_types::{Bimanual, Gaze, RgbImage, StereoImage, VisionPreset};

/// The two views the networks use.
#[derive(Debug, Clone, PartialEq)]
pub struct Views {
    /// Global image per eye.
    pub global: StereoImage,
    /// Foveated crop per eye.
    pub fovea: StereoImage,
}

/// The global image: each raw eye image resized (bilinear, [`RgbImage::resize_linear`], as
/// `cv2.resize` does by default) to the preset's global resolution. Raw images already at global
/// resolution are passed through.
pub fn global_view(raw: &StereoImage, preset: &VisionPreset) -> StereoImage {
    raw.clone()
        .map(|_, img| resize_to(img, preset.global.width, preset.global.height))
}

/// The foveated crop of each raw eye image around that eye's gaze point, at raw resolution.
pub fn fovea_view(raw: &StereoImage, gaze: &Gaze, preset: &VisionPreset) -> StereoImage {
    let centres = Bimanual::new(gaze.left_px, gaze.right_px);
    Bimanual::from_fn(|side| {
        let img = raw.get(side);
        let [x0, y0] = preset.fovea_origin_px(*centres.get(side));
        img.crop(x0, y0, preset.fovea.width, preset.fovea.height)
    })
}

/// Both views, with the gaze computed in between by `gaze_of` (the gaze predictor).
pub fn prepare_views<E>(
    raw: &StereoImage,
    preset: &VisionPreset,
    gaze_of: impl FnOnce(&StereoImage) -> Result<Gaze, E>,
) -> Result<(Views, Gaze), E> {
    let global = global_view(raw, preset);
    let gaze = gaze_of(&global)?;
    let fovea = fovea_view(raw, &gaze, preset);
    Ok((Views { global, fovea }, gaze))
}

fn resize_to(img: RgbImage, width: u32, height: u32) -> RgbImage {
    if img.width == width && img.height == height {
        img
    } else {
        img.resize_linear(width, height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fovea_is_the_raw_window_at_the_gaze() {
        let p = VisionPreset::SIM;
        let mut img = RgbImage::black(p.raw.width, p.raw.height);
        img.put_pixel(300, 100, [255, 0, 0]);
        let raw = Bimanual::new(img.clone(), img);
        let gaze = Gaze {
            left_px: [300.0, 100.0],
            right_px: [300.0, 100.0],
        };
        let (views, g) = prepare_views::<()>(&raw, &p, |_| Ok(gaze)).unwrap();
        assert_eq!(g, gaze);
        assert_eq!(views.global.left.width, p.global.width);
        assert_eq!(views.fovea.left.width, p.fovea.width);
        // The gazed pixel sits at the centre of the fovea.
        assert_eq!(views.fovea.left.pixel(64, 36), Some([255, 0, 0]));
    }
}
