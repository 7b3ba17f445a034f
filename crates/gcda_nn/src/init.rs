//! Seeded parameter initialisation (ChaCha8), independent of burn's global RNG.
//!
//! Linear layers use PyTorch's default (`U(-1/sqrt(fan_in), 1/sqrt(fan_in))` for weight and bias).
//! Convolutions use He et al.'s initialisation for ReLU networks (`N(0, 2/fan_in)`, bias 0), as the
//! paper's residual conv modules (He et al.) are meant to be initialised: with PyTorch's default,
//! each conv + ReLU shrinks the signal's second moment ~6x, and the pooled features of the 9-conv
//! foveal module varied by ~2% across real foveae (logits by 1e-5), so the ATC learned only its class
//! prior. The PyTorch twins in `bench/torch/` use the same initialisation.

use burn::module::Param;
use burn::nn::conv::Conv2d;
use burn::nn::{Linear, PaddingConfig2d};
use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A seeded source of initial parameter values.
#[derive(Debug, Clone)]
pub struct ParamRng {
    rng: ChaCha8Rng,
}

impl ParamRng {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// `n` values from `U(-bound, bound)`.
    pub fn uniform(&mut self, n: usize, bound: f32) -> Vec<f32> {
        (0..n)
            .map(|_| self.rng.random_range(-1.0f32..=1.0) * bound)
            .collect()
    }

    /// `n` values from `N(0, std^2)` (Box-Muller).
    pub fn normal(&mut self, n: usize, std: f32) -> Vec<f32> {
        (0..n)
            .map(|_| {
                let u1: f32 = self.rng.random_range(f32::EPSILON..1.0);
                let u2: f32 = self.rng.random_range(0.0..1.0);
                std * (-2.0 * u1.ln()).sqrt() * (2.0 * std::f32::consts::PI * u2).cos()
            })
            .collect()
    }

    /// A tensor of shape `shape` from `U(-bound, bound)`.
    pub fn uniform_tensor<const D: usize>(
        &mut self,
        shape: [usize; D],
        bound: f32,
        device: &Device,
    ) -> Tensor<D> {
        let n = shape.iter().product();
        Tensor::from_data(TensorData::new(self.uniform(n, bound), shape), device)
    }

    /// A tensor of shape `shape` from `N(0, std^2)`.
    pub fn normal_tensor<const D: usize>(
        &mut self,
        shape: [usize; D],
        std: f32,
        device: &Device,
    ) -> Tensor<D> {
        let n = shape.iter().product();
        Tensor::from_data(TensorData::new(self.normal(n, std), shape), device)
    }
}

/// A linear layer `d_in -> d_out` with bias, PyTorch-default initialisation.
pub fn linear(rng: &mut ParamRng, d_in: usize, d_out: usize, device: &Device) -> Linear {
    let bound = 1.0 / (d_in.max(1) as f32).sqrt();
    Linear {
        weight: Param::from_tensor(rng.uniform_tensor([d_in, d_out], bound, device)),
        bias: Some(Param::from_tensor(rng.uniform_tensor([d_out], bound, device))),
    }
}

/// A square-kernel 2-d convolution with symmetric zero padding, He (Kaiming normal, fan-in)
/// initialisation and zero bias.
pub fn conv2d(
    rng: &mut ParamRng,
    c_in: usize,
    c_out: usize,
    kernel: usize,
    stride: usize,
    padding: usize,
    device: &Device,
) -> Conv2d {
    let std = (2.0 / ((c_in * kernel * kernel).max(1) as f32)).sqrt();
    Conv2d {
        weight: Param::from_tensor(rng.normal_tensor([c_out, c_in, kernel, kernel], std, device)),
        bias: Some(Param::from_tensor(Tensor::zeros([c_out], device))),
        stride: [stride, stride],
        kernel_size: [kernel, kernel],
        dilation: [1, 1],
        groups: 1,
        padding: PaddingConfig2d::Explicit(padding, padding, padding, padding),
    }
}

/// Output size of a convolution/pooling along one axis.
pub fn conv_out(size: usize, kernel: usize, stride: usize, padding: usize) -> usize {
    if size + 2 * padding < kernel {
        return 0;
    }
    (size + 2 * padding - kernel) / stride.max(1) + 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_values_and_bounds_hold() {
        let a = ParamRng::new(7).uniform(100, 0.5);
        let b = ParamRng::new(7).uniform(100, 0.5);
        let c = ParamRng::new(8).uniform(100, 0.5);
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert!(a.iter().all(|v| v.abs() <= 0.5));
        let n = ParamRng::new(1).normal(20_000, 2.0);
        let mean = n.iter().sum::<f32>() / n.len() as f32;
        let var = n.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / n.len() as f32;
        assert!(
            mean.abs() < 0.05 && (var.sqrt() - 2.0).abs() < 0.05,
            "{mean} {var}"
        );
    }

    #[test]
    fn conv_out_matches_formula() {
        assert_eq!(conv_out(72, 3, 2, 1), 36);
        assert_eq!(conv_out(128, 3, 1, 1), 128);
        assert_eq!(conv_out(5, 7, 1, 0), 0);
    }
}
