//! Rectified Adam (Liu et al. 2019, "On the variance of the adaptive learning rate and beyond")
//! with decoupled weight decay, on `burn::optim`. burn 0.22.1 ships no RAdam.
//!
//! The update is PyTorch's `torch.optim.RAdam(decoupled_weight_decay=True)` step for step:
//! `θ <- θ (1 - lr λ)`, then `θ <- θ - lr m̂ r_t sqrt(1 - β₂ᵗ) / (sqrt(v) + ε)` when the variance is
//! tractable (`ρ_t > 5`) and `θ <- θ - lr m̂` otherwise.

use burn::optim::{AdaptiveMomentumState, LearningRate, ModuleOptimizer, Optimizer};
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

/// Hyper-parameters of [`RAdam`]. The defaults are the paper's (weight decay 0.01, appendix
/// "Model training") with PyTorch's betas and epsilon.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RAdamConfig {
    /// First-moment decay.
    pub beta_1: f32,
    /// Second-moment decay.
    pub beta_2: f32,
    /// Denominator epsilon.
    pub epsilon: f32,
    /// Decoupled weight decay λ (paper: 0.01).
    pub weight_decay: f32,
}

impl Default for RAdamConfig {
    fn default() -> Self {
        Self {
            beta_1: 0.9,
            beta_2: 0.999,
            epsilon: 1e-8,
            weight_decay: 0.01,
        }
    }
}

impl RAdamConfig {
    /// The optimizer.
    pub fn build(&self) -> RAdam {
        RAdam { config: *self }
    }

    /// A whole-module optimizer (`opt.step(lr, module, grads)`).
    pub fn init(&self) -> ModuleOptimizer {
        ModuleOptimizer::from(self.build())
    }
}

/// The RAdam optimizer.
#[derive(Debug, Clone)]
pub struct RAdam {
    config: RAdamConfig,
}

impl Optimizer for RAdam {
    type State<const D: usize> = AdaptiveMomentumState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        let RAdamConfig {
            beta_1: b1,
            beta_2: b2,
            epsilon,
            weight_decay,
        } = self.config;
        let state = match state {
            Some(mut s) => {
                s.moment_1 = s.moment_1 * b1 + grad.clone() * (1.0 - b1);
                s.moment_2 = s.moment_2 * b2 + grad.square() * (1.0 - b2);
                s.time += 1;
                s
            }
            None => AdaptiveMomentumState::new(1, grad.clone() * (1.0 - b1), grad.square() * (1.0 - b2)),
        };
        let t = state.time as f64;
        let (b1d, b2d) = (b1 as f64, b2 as f64);
        let bc1 = 1.0 - b1d.powf(t);
        let bc2 = 1.0 - b2d.powf(t);
        let rho_inf = 2.0 / (1.0 - b2d) - 1.0;
        let rho_t = rho_inf - 2.0 * t * b2d.powf(t) / bc2;
        let theta = tensor * (1.0 - lr * weight_decay as f64);
        let m_hat = state.moment_1.clone() / bc1;
        let update = if rho_t > 5.0 {
            let rect = ((rho_t - 4.0) * (rho_t - 2.0) * rho_inf
                / ((rho_inf - 4.0) * (rho_inf - 2.0) * rho_t))
                .sqrt();
            m_hat / (state.moment_2.clone().sqrt() + epsilon as f64) * (lr * rect * bc2.sqrt())
        } else {
            m_hat * lr
        };
        (theta - update, Some(state))
    }

    fn to_device<const D: usize>(mut state: Self::State<D>, device: &Device) -> Self::State<D> {
        state.moment_1 = state.moment_1.to_device(device);
        state.moment_2 = state.moment_2.to_device(device);
        state
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::to_vec;
    use burn::tensor::TensorData;

    /// PyTorch's RAdam (decoupled weight decay) on one scalar, in f64.
    fn reference(theta0: f64, grads: &[f64], lr: f64, wd: f64) -> Vec<f64> {
        let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-8f64);
        let (mut m, mut v, mut th) = (0.0, 0.0, theta0);
        let rho_inf = 2.0 / (1.0 - b2) - 1.0;
        let mut out = vec![];
        for (i, g) in grads.iter().enumerate() {
            let t = (i + 1) as f64;
            th *= 1.0 - lr * wd;
            m = b1 * m + (1.0 - b1) * g;
            v = b2 * v + (1.0 - b2) * g * g;
            let bc1 = 1.0 - b1.powf(t);
            let bc2 = 1.0 - b2.powf(t);
            let m_hat = m / bc1;
            let rho_t = rho_inf - 2.0 * t * b2.powf(t) / bc2;
            if rho_t > 5.0 {
                let rect = ((rho_t - 4.0) * (rho_t - 2.0) * rho_inf
                    / ((rho_inf - 4.0) * (rho_inf - 2.0) * rho_t))
                    .sqrt();
                th -= lr * m_hat * rect * bc2.sqrt() / (v.sqrt() + eps);
            } else {
                th -= lr * m_hat;
            }
            out.push(th);
        }
        out
    }

    #[test]
    fn matches_pytorch_formula_through_the_rectification_switch() {
        let device = crate::cpu_device();
        let opt = RAdamConfig::default().build();
        let grads: Vec<f64> = (0..12).map(|i| ((i as f64) * 0.7).sin() + 0.3).collect();
        let want = reference(1.5, &grads, 1e-2, 0.01);
        let mut theta = Tensor::<1>::from_data(TensorData::new(vec![1.5f32], [1]), &device);
        let mut state = None;
        for (g, w) in grads.iter().zip(&want) {
            let grad = Tensor::<1>::from_data(TensorData::new(vec![*g as f32], [1]), &device);
            let (next, st) = opt.step(1e-2, theta, grad, state);
            theta = next;
            state = st;
            let got = to_vec("theta", theta.clone()).unwrap()[0] as f64;
            assert!((got - w).abs() < 1e-5, "{got} vs {w}");
        }
    }
}
