//! Sensor readings: stereo gaze, wrist force/torque, RGB images, and the [`Observation`] of a tick.

use crate::arm::Bimanual;
use crate::error::TypesError;
use crate::state::{BimanualState, check_finite, check_len};
use serde::{Deserialize, Serialize};

/// Stereo gaze `g_t`: where the operator (or the gaze predictor) looks, in raw-image pixels of
/// each eye. Encoded as `[x_left, y_left, x_right, y_right]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Gaze {
    /// `[x, y]` in the left raw image, pixels (origin top-left, x to the right, y down).
    pub left_px: [f32; 2],
    /// `[x, y]` in the right raw image, pixels.
    pub right_px: [f32; 2],
}

impl Gaze {
    /// Length of the encoding.
    pub const DIM: usize = 4;

    /// `[x_left, y_left, x_right, y_right]`.
    pub fn encode(&self) -> [f32; 4] {
        [
            self.left_px[0],
            self.left_px[1],
            self.right_px[0],
            self.right_px[1],
        ]
    }

    /// Decodes `[x_left, y_left, x_right, y_right]`; rejects non-finite values.
    pub fn decode(xs: &[f32]) -> Result<Self, TypesError> {
        check_len("observation.gaze", xs, Self::DIM)?;
        check_finite("observation.gaze", xs)?;
        Ok(Self {
            left_px: [xs[0], xs[1]],
            right_px: [xs[2], xs[3]],
        })
    }

    /// Column names of the encoding.
    pub fn names() -> [&'static str; 4] {
        ["x_left", "y_left", "x_right", "y_right"]
    }

    /// Mean Euclidean distance of the two eyes' points to `other`'s, pixels.
    pub fn error_px(&self, other: &Gaze) -> f32 {
        let d = |a: [f32; 2], b: [f32; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
        0.5 * (d(self.left_px, other.left_px) + d(self.right_px, other.right_px))
    }
}

/// Six-axis force/torque at the right wrist, in the sensor frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ForceTorque {
    /// Force, newtons.
    pub force_n: [f32; 3],
    /// Torque, newton-metres.
    pub torque_nm: [f32; 3],
}

impl ForceTorque {
    /// Length of the encoding.
    pub const DIM: usize = 6;

    /// `[fx, fy, fz, tx, ty, tz]`.
    pub fn encode(&self) -> [f32; 6] {
        let [fx, fy, fz] = self.force_n;
        let [tx, ty, tz] = self.torque_nm;
        [fx, fy, fz, tx, ty, tz]
    }

    /// Decodes `[fx, fy, fz, tx, ty, tz]`; rejects non-finite values.
    pub fn decode(xs: &[f32]) -> Result<Self, TypesError> {
        check_len("observation.force_torque", xs, Self::DIM)?;
        check_finite("observation.force_torque", xs)?;
        Ok(Self {
            force_n: [xs[0], xs[1], xs[2]],
            torque_nm: [xs[3], xs[4], xs[5]],
        })
    }

    /// Column names of the encoding.
    pub fn names() -> [&'static str; 6] {
        ["fx", "fy", "fz", "tx", "ty", "tz"]
    }
}

/// An 8-bit RGB image, row-major, `height * width * 3` bytes (HWC, as LeRobot stores images).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RgbImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `height * width * 3` bytes, row-major RGB.
    pub data: Vec<u8>,
}

impl RgbImage {
    /// An all-black image.
    pub fn black(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![0; (width * height * 3) as usize],
        }
    }

    /// Wraps raw bytes, checking the length.
    pub fn from_raw(width: u32, height: u32, data: Vec<u8>) -> Result<Self, TypesError> {
        let expected = (width as usize) * (height as usize) * 3;
        if data.len() != expected {
            return Err(TypesError::WrongLength {
                what: "rgb image bytes",
                expected,
                got: data.len(),
            });
        }
        Ok(Self { width, height, data })
    }

    /// The RGB value at `(x, y)`, or `None` outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = ((y * self.width + x) * 3) as usize;
        Some([self.data[i], self.data[i + 1], self.data[i + 2]])
    }

    /// Sets the pixel at `(x, y)`; ignored outside the image.
    pub fn put_pixel(&mut self, x: i64, y: i64, rgb: [u8; 3]) {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return;
        }
        let i = ((y as u32 * self.width + x as u32) * 3) as usize;
        self.data[i..i + 3].copy_from_slice(&rgb);
    }

    /// A copy of the `width x height` window whose top-left corner is `(x0, y0)`. Parts of the
    /// window outside the image are black (callers normally clamp the window first, see
    /// [`crate::VisionPreset::fovea_origin_px`]).
    pub fn crop(&self, x0: u32, y0: u32, width: u32, height: u32) -> RgbImage {
        let mut out = RgbImage::black(width, height);
        for y in 0..height {
            let sy = y0 + y;
            if sy >= self.height {
                break;
            }
            let x_end = (x0 + width).min(self.width);
            if x0 >= x_end {
                break;
            }
            let src = ((sy * self.width + x0) * 3) as usize;
            let n = ((x_end - x0) * 3) as usize;
            let dst = (y * width * 3) as usize;
            out.data[dst..dst + n].copy_from_slice(&self.data[src..src + n]);
        }
        out
    }

    /// Downscales by area averaging (box filter) to `width x height` (contact sheets, pictures;
    /// the global image is [`Self::resize_linear`]). Exact when the factors are integers (1280x720 -> 128x72,
    /// 512x288 -> 128x72); otherwise each output pixel averages the source pixels whose centres fall
    /// inside it.
    pub fn resize_area(&self, width: u32, height: u32) -> RgbImage {
        let mut out = RgbImage::black(width, height);
        if width == 0 || height == 0 || self.width == 0 || self.height == 0 {
            return out;
        }
        let span = |o: u32, n_out: u32, n_in: u32| {
            let a = (o as u64 * n_in as u64 / n_out as u64) as u32;
            let b = (((o + 1) as u64 * n_in as u64).div_ceil(n_out as u64) as u32)
                .max(a + 1)
                .min(n_in);
            (a, b)
        };
        for oy in 0..height {
            let (y0, y1) = span(oy, height, self.height);
            for ox in 0..width {
                let (x0, x1) = span(ox, width, self.width);
                let mut acc = [0u32; 3];
                for y in y0..y1 {
                    let row = ((y * self.width) * 3) as usize;
                    for x in x0..x1 {
                        let i = row + (x * 3) as usize;
                        acc[0] += self.data[i] as u32;
                        acc[1] += self.data[i + 1] as u32;
                        acc[2] += self.data[i + 2] as u32;
                    }
                }
                let n = (y1 - y0) * (x1 - x0);
                let i = ((oy * width + ox) * 3) as usize;
                for (dst, sum) in out.data[i..i + 3].iter_mut().zip(acc) {
                    *dst = ((sum + n / 2) / n) as u8;
                }
            }
        }
        out
    }

    /// Bilinear downscale to `width x height` with half-pixel centres — OpenCV's `INTER_LINEAR`,
    /// the default of `cv2.resize` — the way a camera's raw image becomes the global image (the
    /// paper: "resized into a 128x72 global image"). Each output pixel blends the 2x2 source
    /// pixels around its centre ([`linear_taps`]); at the even integer factors of the presets
    /// (1280x720 -> 128x72, 512x288 -> 128x72) that is the mean of each block's central 2x2.
    pub fn resize_linear(&self, width: u32, height: u32) -> RgbImage {
        let mut out = RgbImage::black(width, height);
        if width == 0 || height == 0 || self.width == 0 || self.height == 0 {
            return out;
        }
        let xs = linear_taps(self.width, width);
        let ys = linear_taps(self.height, height);
        let at = |x: u32, y: u32, k: usize| f32::from(self.data[((y * self.width + x) * 3) as usize + k]);
        for (oy, &(y0, y1, wy)) in ys.iter().enumerate() {
            for (ox, &(x0, x1, wx)) in xs.iter().enumerate() {
                let i = (oy * width as usize + ox) * 3;
                for k in 0..3 {
                    let top = at(x0, y0, k) * (1.0 - wx) + at(x1, y0, k) * wx;
                    let bottom = at(x0, y1, k) * (1.0 - wx) + at(x1, y1, k) * wx;
                    out.data[i + k] = (top * (1.0 - wy) + bottom * wy).round().clamp(0.0, 255.0) as u8;
                }
            }
        }
        out
    }

    /// True when every byte is zero (a dead camera frame).
    pub fn is_all_zero(&self) -> bool {
        self.data.iter().all(|&b| b == 0)
    }
}

/// The source taps of [`RgbImage::resize_linear`] along one axis: for each of the `n_out`
/// output pixels, the two source pixels `(a, b)` it blends and the weight of `b`. Public so that
/// a renderer can produce exactly the source pixels a resize will read (`gcda_sim` renders only
/// those for its global images).
pub fn linear_taps(n_in: u32, n_out: u32) -> Vec<(u32, u32, f32)> {
    let scale = f64::from(n_in) / f64::from(n_out.max(1));
    let last = n_in.saturating_sub(1);
    (0..n_out)
        .map(|o| {
            let src = ((f64::from(o) + 0.5) * scale - 0.5).max(0.0);
            let a = (src.floor() as u32).min(last);
            let b = (a + 1).min(last);
            let w = if a == b { 0.0 } else { (src - f64::from(a)) as f32 };
            (a, b, w)
        })
        .collect()
}

/// A stereo pair of images.
pub type StereoImage = Bimanual<RgbImage>;

/// Everything the robot senses in one 5 Hz tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Seconds since the start of the episode.
    pub timestamp_secs: f64,
    /// The raw stereo camera images (left eye in `left`, right eye in `right`).
    pub raw_images: StereoImage,
    /// Robot kinematic state `s_t`.
    pub state: BimanualState,
    /// Right-wrist force/torque.
    pub force_torque: ForceTorque,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(w: u32, h: u32) -> RgbImage {
        let data = (0..h)
            .flat_map(|y| (0..w).flat_map(move |x| [x as u8, y as u8, 7]))
            .collect();
        RgbImage::from_raw(w, h, data).unwrap()
    }

    #[test]
    fn crop_takes_the_window() {
        let img = ramp(16, 8);
        let c = img.crop(4, 2, 4, 3);
        assert_eq!((c.width, c.height), (4, 3));
        assert_eq!(c.pixel(0, 0), Some([4, 2, 7]));
        assert_eq!(c.pixel(3, 2), Some([7, 4, 7]));
        // Outside the source: black.
        assert_eq!(img.crop(14, 0, 4, 1).pixel(3, 0), Some([0, 0, 0]));
    }

    #[test]
    fn resize_area_averages_blocks() {
        let img = ramp(8, 4);
        let r = img.resize_area(2, 1);
        // Left block: x 0..4 -> mean 1.5 -> rounds to 2; y 0..4 -> mean 1.5 -> 2.
        assert_eq!(r.pixel(0, 0), Some([2, 2, 7]));
        assert_eq!(r.pixel(1, 0), Some([6, 2, 7]));
        assert_eq!(img.resize_area(8, 4), img);
    }

    #[test]
    fn resize_linear_blends_the_central_pixels_like_opencv() {
        let img = ramp(8, 4);
        // 8 -> 2: source centre 4 * o + 1.5, i.e. pixels (1, 2) and (5, 6) with weight 0.5.
        assert_eq!(linear_taps(8, 2), vec![(1, 2, 0.5), (5, 6, 0.5)]);
        let r = img.resize_linear(2, 1);
        // x: mean of 1 and 2 = 1.5 -> 2; of 5 and 6 -> 6 (5.5 rounds up); y: rows 1, 2 -> 2.
        assert_eq!(r.pixel(0, 0), Some([2, 2, 7]));
        assert_eq!(r.pixel(1, 0), Some([6, 2, 7]));
        assert_eq!(img.resize_linear(8, 4), img);
        // A one-pixel dot between the taps is not seen; one on a tap is, at a quarter.
        let mut dot = RgbImage::black(8, 8);
        dot.put_pixel(0, 0, [200, 200, 200]);
        assert_eq!(dot.resize_linear(2, 2).pixel(0, 0), Some([0, 0, 0]));
        dot.put_pixel(1, 1, [200, 200, 200]);
        assert_eq!(dot.resize_linear(2, 2).pixel(0, 0), Some([50, 50, 50]));
    }

    #[test]
    fn gaze_roundtrip_and_error() {
        let g = Gaze {
            left_px: [1.0, 2.0],
            right_px: [3.0, 4.0],
        };
        assert_eq!(Gaze::decode(&g.encode()).unwrap(), g);
        let h = Gaze {
            left_px: [4.0, 6.0],
            right_px: [3.0, 4.0],
        };
        assert!((g.error_px(&h) - 2.5).abs() < 1e-6);
        assert!(Gaze::decode(&[0.0, f32::NAN, 0.0, 0.0]).is_err());
    }
}
