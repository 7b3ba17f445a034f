//! Normalisation with dataset statistics: `(x - mean) / std` per feature, and the inverse.

use crate::check::check_shape;
use crate::{NnError, Result};
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

/// Per-feature mean and standard deviation (from the dataset's `stats.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    /// Mean of each feature.
    pub mean: Vec<f32>,
    /// Standard deviation of each feature (already floored).
    pub std: Vec<f32>,
}

/// The largest mean magnitude a statistics file may hold: every feature gcda normalises is in
/// metres, radians, newtons or pixels, far below it.
pub const MAX_ABS_MEAN: f32 = 1e6;
/// The smallest standard deviation a statistics file may hold (training floors every std at 1e-4
/// or more).
pub const MIN_STD: f32 = 1e-5;
/// The largest standard deviation a statistics file may hold.
pub const MAX_STD: f32 = 1e6;

impl Normalizer {
    /// From dataset statistics; standard deviations below `min_std` are raised to it (constant
    /// features such as an unused gripper would otherwise divide by zero).
    pub fn from_stats(mean: Vec<f32>, std: Vec<f32>, min_std: f32) -> Result<Self> {
        if mean.len() != std.len() || mean.is_empty() {
            return Err(NnError::Input {
                what: "Normalizer::from_stats".into(),
                reason: format!("mean has {} values, std {}", mean.len(), std.len()),
            });
        }
        if mean.iter().chain(&std).any(|v| !v.is_finite()) {
            return Err(NnError::Input {
                what: "Normalizer::from_stats".into(),
                reason: "non-finite statistic".into(),
            });
        }
        Ok(Self {
            mean,
            std: std.into_iter().map(|s| s.abs().max(min_std)).collect(),
        })
    }

    /// Checks statistics read from a file: `dim` means and `dim` standard deviations, every mean
    /// finite and within ±[`MAX_ABS_MEAN`], every std in [[`MIN_STD`], [`MAX_STD`]] (a zero std
    /// divides by zero, a negative one flips the sign of every value it normalises, a tiny one
    /// turns any input into values that overflow the networks). The error names `what` (the
    /// field) and the first bad entry.
    pub fn validate(&self, what: &str, dim: usize) -> Result<()> {
        let bad = |reason: String| NnError::Input {
            what: what.to_string(),
            reason,
        };
        if self.mean.len() != dim || self.std.len() != dim {
            return Err(bad(format!(
                "{} means and {} stds, expected {dim} of each",
                self.mean.len(),
                self.std.len()
            )));
        }
        if let Some(i) = self
            .mean
            .iter()
            .position(|v| !(v.is_finite() && v.abs() <= MAX_ABS_MEAN))
        {
            return Err(bad(format!(
                "mean[{i}] is {}, expected a finite value within ±{MAX_ABS_MEAN:e}",
                self.mean[i]
            )));
        }
        if let Some(i) = self.std.iter().position(|s| !(MIN_STD..=MAX_STD).contains(s)) {
            return Err(bad(format!(
                "std[{i}] is {}, expected a finite value in [{MIN_STD:e}, {MAX_STD:e}]",
                self.std[i]
            )));
        }
        Ok(())
    }

    /// Mean 0, std 1 (no-op) for `n` features.
    pub fn identity(n: usize) -> Self {
        Self {
            mean: vec![0.0; n],
            std: vec![1.0; n],
        }
    }

    /// Number of features.
    pub fn len(&self) -> usize {
        self.mean.len()
    }

    /// Whether there are no features.
    pub fn is_empty(&self) -> bool {
        self.mean.is_empty()
    }

    fn rows(&self, device: &Device) -> (Tensor<2>, Tensor<2>) {
        let n = self.len();
        (
            Tensor::from_data(TensorData::new(self.mean.clone(), [1, n]), device),
            Tensor::from_data(TensorData::new(self.std.clone(), [1, n]), device),
        )
    }

    /// # Shapes
    /// - `xs`: `[b, n]`; returns `[b, n]`
    pub fn normalize(&self, xs: Tensor<2>) -> Result<Tensor<2>> {
        check_shape("Normalizer::normalize xs", &xs.dims(), &[None, Some(self.len())])?;
        let (mean, std) = self.rows(&xs.device());
        Ok((xs - mean) / std)
    }

    /// # Shapes
    /// - `xs`: `[b, n]`; returns `[b, n]`
    pub fn denormalize(&self, xs: Tensor<2>) -> Result<Tensor<2>> {
        check_shape(
            "Normalizer::denormalize xs",
            &xs.dims(),
            &[None, Some(self.len())],
        )?;
        let (mean, std) = self.rows(&xs.device());
        Ok(xs * std + mean)
    }

    /// Host-side normalisation of one row.
    pub fn normalize_row(&self, xs: &[f32]) -> Result<Vec<f32>> {
        if xs.len() != self.len() {
            return Err(NnError::Input {
                what: "Normalizer::normalize_row".into(),
                reason: format!("{} values, expected {}", xs.len(), self.len()),
            });
        }
        Ok(xs
            .iter()
            .zip(&self.mean)
            .zip(&self.std)
            .map(|((x, m), s)| (x - m) / s)
            .collect())
    }

    /// Host-side inverse of [`Self::normalize_row`].
    pub fn denormalize_row(&self, xs: &[f32]) -> Result<Vec<f32>> {
        if xs.len() != self.len() {
            return Err(NnError::Input {
                what: "Normalizer::denormalize_row".into(),
                reason: format!("{} values, expected {}", xs.len(), self.len()),
            });
        }
        Ok(xs
            .iter()
            .zip(&self.mean)
            .zip(&self.std)
            .map(|((x, m), s)| x * s + m)
            .collect())
    }
}

/// Converts HWC `u8` stereo images to a normalised `[1, 6, h, w]` tensor in `[0, 1]`: channels
/// 0..3 from `left`, 3..6 from `right`.
pub fn stereo_to_tensor(
    left: &[u8],
    right: &[u8],
    width: usize,
    height: usize,
    device: &Device,
) -> Result<Tensor<4>> {
    let n = width * height * 3;
    if left.len() != n || right.len() != n {
        return Err(NnError::Input {
            what: "stereo_to_tensor".into(),
            reason: format!(
                "images have {} and {} bytes, expected {n} ({width}x{height}x3)",
                left.len(),
                right.len()
            ),
        });
    }
    let mut data = vec![0.0f32; 2 * n];
    for (eye, img) in [left, right].into_iter().enumerate() {
        for y in 0..height {
            for x in 0..width {
                for ch in 0..3 {
                    data[((eye * 3 + ch) * height + y) * width + x] =
                        img[(y * width + x) * 3 + ch] as f32 / 255.0;
                }
            }
        }
    }
    Ok(Tensor::from_data(
        TensorData::new(data, [1, 6, height, width]),
        device,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::to_vec;

    #[test]
    fn validate_refuses_wrong_counts_and_bad_stds() {
        let n = |mean: Vec<f32>, std: Vec<f32>| Normalizer { mean, std };
        assert!(n(vec![0.0; 3], vec![1.0; 3]).validate("state", 3).is_ok());
        let cases = [
            (n(vec![0.0; 2], vec![1.0; 2]), "2 means"),
            (n(vec![0.0; 3], vec![1.0; 4]), "4 stds"),
            (n(vec![0.0; 3], vec![1.0, -1.0, 1.0]), "std[1] is -1"),
            (n(vec![0.0; 3], vec![1.0, 1.0, 0.0]), "std[2] is 0"),
            (n(vec![0.0; 3], vec![f32::NAN, 1.0, 1.0]), "std[0] is NaN"),
            (n(vec![0.0; 3], vec![1.0, 1e-30, 1.0]), "std[1] is 0.000000"),
            (
                n(vec![0.0, 1e20, 0.0], vec![1.0; 3]),
                "mean[1] is 100000000000000000000",
            ),
            (n(vec![0.0, f32::INFINITY, 0.0], vec![1.0; 3]), "mean[1] is inf"),
        ];
        for (norm, want) in cases {
            let err = norm.validate("state", 3).unwrap_err().to_string();
            assert!(err.contains("state") && err.contains(want), "{want}: {err}");
        }
    }

    #[test]
    fn round_trip_and_floor() {
        let device = crate::cpu_device();
        let n = Normalizer::from_stats(vec![1.0, -2.0], vec![2.0, 0.0], 1e-3).unwrap();
        assert_eq!(n.std, vec![2.0, 1e-3]);
        let xs = Tensor::<2>::from_data(TensorData::new(vec![3.0f32, -2.0], [1, 2]), &device);
        let z = n.normalize(xs).unwrap();
        assert_eq!(to_vec("z", z.clone()).unwrap(), vec![1.0, 0.0]);
        assert_eq!(to_vec("x", n.denormalize(z).unwrap()).unwrap(), vec![3.0, -2.0]);
        assert_eq!(n.normalize_row(&[3.0, -2.0]).unwrap(), vec![1.0, 0.0]);
        assert!(n.normalize(Tensor::zeros([1, 3], &device)).is_err());
        assert!(Normalizer::from_stats(vec![0.0], vec![1.0, 2.0], 0.1).is_err());
    }

    #[test]
    fn stereo_layout() {
        let device = crate::cpu_device();
        let left = vec![10u8, 20, 30, 40, 50, 60]; // 2x1 image
        let right = vec![0u8, 0, 0, 255, 255, 255];
        let t = stereo_to_tensor(&left, &right, 2, 1, &device).unwrap();
        let v = to_vec("t", t).unwrap();
        assert_eq!(v.len(), 12);
        assert!((v[0] - 10.0 / 255.0).abs() < 1e-6 && (v[1] - 40.0 / 255.0).abs() < 1e-6);
        assert_eq!(v[7], 1.0);
    }
}
