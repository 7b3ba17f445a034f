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

    /// True when every byte is zero (a dead camera frame).
    pub fn is_all_zero(&self) -> bool {
        self.data.iter().all(|&b| b == 0)
    }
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
