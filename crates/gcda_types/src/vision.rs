//! Camera resolution presets: raw stereo image, global (downscaled) image and foveated crop.
//!
//! The paper (Algorithm 1): raw 1280x720 per eye, global image 128x72 (raw resized), foveated crop
//! 320x180 at raw resolution around the gaze. The `sim` preset keeps the same fields of view — the
//! global image sees the whole raw frame, the fovea a quarter of its width and height — at a raw
//! resolution of 512x288, so that global and foveated images are both 128x72 per eye. Why: a
//! 128x72 fovea makes one training step of the action networks ~6x cheaper than 320x180 on a
//! 2-core CPU, and the fovea still resolves 1 cm at the banana (about 5 px at 0.6 m).

use serde::{Deserialize, Serialize};

/// An image size in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Resolution {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
}

impl Resolution {
    /// Builds a resolution.
    pub const fn new(width: u32, height: u32) -> Self {
        Self { width, height }
    }

    /// Number of pixels.
    pub const fn pixels(&self) -> usize {
        (self.width as usize) * (self.height as usize)
    }
}

/// The three resolutions of the GC-DA vision pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct VisionPreset {
    /// Preset name (`paper` or `sim`).
    pub name: &'static str,
    /// Raw stereo camera resolution per eye.
    pub raw: Resolution,
    /// Global image per eye (raw resized), the gaze predictor's input.
    pub global: Resolution,
    /// Foveated crop per eye, taken at raw resolution around the gaze.
    pub fovea: Resolution,
}

impl VisionPreset {
    /// The paper's resolutions (raw 1280x720, global 128x72, fovea 320x180).
    pub const PAPER: VisionPreset = VisionPreset {
        name: "paper",
        raw: Resolution::new(1280, 720),
        global: Resolution::new(128, 72),
        fovea: Resolution::new(320, 180),
    };

    /// Same fields of view at a CPU-friendly raw resolution (raw 512x288, global 128x72, fovea 128x72).
    pub const SIM: VisionPreset = VisionPreset {
        name: "sim",
        raw: Resolution::new(512, 288),
        global: Resolution::new(128, 72),
        fovea: Resolution::new(128, 72),
    };

    /// Looks a preset up by name.
    pub fn by_name(name: &str) -> Option<VisionPreset> {
        match name {
            "paper" => Some(Self::PAPER),
            "sim" => Some(Self::SIM),
            _ => None,
        }
    }

    /// Top-left corner (raw pixels) of the fovea centred at `center_px`, clamped so the window stays
    /// inside the raw image (the crop is never padded).
    pub fn fovea_origin_px(&self, center_px: [f32; 2]) -> [u32; 2] {
        let half_w = self.fovea.width as f32 / 2.0;
        let half_h = self.fovea.height as f32 / 2.0;
        let max_x = (self.raw.width - self.fovea.width) as f32;
        let max_y = (self.raw.height - self.fovea.height) as f32;
        let x = (center_px[0] - half_w).round().clamp(0.0, max_x);
        let y = (center_px[1] - half_h).round().clamp(0.0, max_y);
        [x as u32, y as u32]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_share_fields_of_view() {
        for p in [VisionPreset::PAPER, VisionPreset::SIM] {
            assert_eq!(p.raw.width * p.fovea.height, p.raw.height * p.fovea.width);
            assert_eq!(p.raw.width, 4 * p.fovea.width);
        }
    }

    #[test]
    fn fovea_origin_is_clamped() {
        let p = VisionPreset::SIM;
        assert_eq!(p.fovea_origin_px([256.0, 144.0]), [192, 108]);
        assert_eq!(p.fovea_origin_px([-50.0, 1000.0]), [0, 216]);
    }
}
