//! Foveated crop (Algorithm 1, `o_t <- crop(I_t, g_t)`): each eye's window of the raw stereo image
//! at full resolution around that eye's gaze point.
//!
//! The window origin follows `gcda_types::VisionPreset::fovea_origin_px`: centred at the gaze,
//! rounded, and clamped so the window stays inside the raw image (never padded).

use crate::check::check_shape;
use crate::{NnError, Result};
use burn::tensor::Tensor;

/// Top-left corner `[x, y]` (pixels) of a `fovea_wh` window centred at `center_px` inside a
/// `raw_wh` image, clamped to stay inside.
pub fn fovea_origin_px(center_px: [f32; 2], raw_wh: [usize; 2], fovea_wh: [usize; 2]) -> [usize; 2] {
    let max_x = raw_wh[0].saturating_sub(fovea_wh[0]) as f32;
    let max_y = raw_wh[1].saturating_sub(fovea_wh[1]) as f32;
    let x = (center_px[0] - fovea_wh[0] as f32 / 2.0)
        .round()
        .clamp(0.0, max_x);
    let y = (center_px[1] - fovea_wh[1] as f32 / 2.0)
        .round()
        .clamp(0.0, max_y);
    [x as usize, y as usize]
}

/// Crops the stereo fovea of every batch row.
///
/// # Shapes
/// - `raw`: `[b, 6, H, W]` (left RGB in channels 0..3, right RGB in 3..6)
/// - `gaze_px`: `b` rows of `[x_left, y_left, x_right, y_right]` in raw pixels
/// - returns `[b, 6, fovea_h, fovea_w]`
pub fn foveated_crop(raw: Tensor<4>, gaze_px: &[[f32; 4]], fovea_wh: [usize; 2]) -> Result<Tensor<4>> {
    let [b_sz, c, h, w] = raw.dims();
    check_shape(
        "foveated_crop raw",
        &raw.dims(),
        &[Some(gaze_px.len()), Some(6), None, None],
    )?;
    let [fw, fh] = fovea_wh;
    if fw == 0 || fh == 0 || fw > w || fh > h {
        return Err(NnError::Input {
            what: "foveated_crop fovea_wh".into(),
            reason: format!("fovea {fw}x{fh} does not fit the raw image {w}x{h}"),
        });
    }
    if gaze_px.iter().flatten().any(|v| !v.is_finite()) {
        return Err(NnError::Input {
            what: "foveated_crop gaze_px".into(),
            reason: "non-finite gaze".into(),
        });
    }
    let mut rows = Vec::with_capacity(b_sz);
    for (i, g) in gaze_px.iter().enumerate() {
        let mut eyes = Vec::with_capacity(2);
        for (eye, center) in [[g[0], g[1]], [g[2], g[3]]].into_iter().enumerate() {
            let [x0, y0] = fovea_origin_px(center, [w, h], fovea_wh);
            let c0 = eye * c / 2;
            eyes.push(
                raw.clone()
                    .slice([i..i + 1, c0..c0 + c / 2, y0..y0 + fh, x0..x0 + fw]),
            );
        }
        rows.push(Tensor::cat(eyes, 1));
    }
    Ok(Tensor::cat(rows, 0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::to_vec;
    use burn::tensor::TensorData;

    #[test]
    fn crops_each_eye_at_its_gaze_and_clamps() {
        let device = crate::cpu_device();
        // value = channel * 10000 + y * 100 + x
        let (h, w) = (12usize, 16usize);
        let data: Vec<f32> = (0..6 * h * w)
            .map(|i| ((i / (h * w)) * 10000 + (i % (h * w)) / w * 100 + i % w) as f32)
            .collect();
        let raw = Tensor::<4>::from_data(TensorData::new(data, [1, 6, h, w]), &device);
        let crop = foveated_crop(raw, &[[8.0, 6.0, 100.0, -5.0]], [4, 3]).unwrap();
        assert_eq!(crop.dims(), [1, 6, 3, 4]);
        let v = to_vec("crop", crop).unwrap();
        // left eye: origin (6, 4.5->5)
        assert_eq!(v[0], (5 * 100 + 6) as f32);
        // right eye (channel 3): clamped to (12, 0)
        assert_eq!(v[3 * 12], (30000 + 12) as f32);
        assert_eq!(fovea_origin_px([256.0, 144.0], [512, 288], [128, 72]), [192, 108]);
        assert_eq!(fovea_origin_px([-50.0, 1000.0], [512, 288], [128, 72]), [0, 216]);
    }
}
