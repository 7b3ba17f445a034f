//! Mixture density network head (Bishop; paper "Gaze predictor", eq. 1) over a `D`-dimensional
//! target (the 4-d stereo gaze `[x_l, y_l, x_r, y_r]`).
//!
//! **Full covariance**, parametrised by the upper-triangular Cholesky factor `U` of each precision
//! matrix (`P = Uᵀ U`, `diag(U) = exp(raw)`), as scikit-learn's `precisions_cholesky_`. Why full: the
//! two eyes see the same point, so `y_l ≈ y_r` and `x_l - x_r` is the disparity; a diagonal
//! component cannot express that correlation and would need many more components to cover the thin
//! diagonal ridge the data lives on. With the precision factor the log density needs no matrix
//! solve: `log N(x; μ, P⁻¹) = -D/2 log 2π + Σ log U_ii - ½ |U (x - μ)|²`.
//!
//! The loss is the negative log-likelihood with a max-shifted log-sum-exp over components. The mode
//! (the point of highest mixture density, which the robot uses as its gaze) is found on the host by
//! the fixed-point iteration of Carreira-Perpiñán (2000) started from every component mean.

use crate::Result;
use crate::check::{MAX_WIDTH, check_shape, check_size, to_vec};
use crate::init::{ParamRng, linear};
use burn::module::Module;
use burn::nn::Linear;
use burn::tensor::activation::{log_softmax, relu};
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

/// `log_diag` is clamped to this range (precision scale `e^-5 .. e^8`) so the density cannot
/// overflow; in normalised coordinates `[-1, 1]` that spans 150 image widths down to 1/3000 of one.
pub const LOG_DIAG_RANGE: (f32, f32) = (-5.0, 8.0);

/// Largest target dimension (each component holds a `d x d` precision factor; gaze is 4).
const MAX_TARGET: usize = 64;

/// Configuration of an [`Mdn`] head.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MdnConfig {
    /// Input feature width.
    pub d_in: usize,
    /// Width of the hidden FC layer.
    pub d_hidden: usize,
    /// Number of Gaussians (paper: 8).
    pub n_components: usize,
    /// Target dimension (4 for stereo gaze).
    pub d_target: usize,
}

impl MdnConfig {
    /// Outputs per component: weight logit, mean, log-diagonal and strict upper triangle of `U`.
    pub fn params_per_component(&self) -> usize {
        let d = self.d_target;
        1 + d + d + d * (d - 1) / 2
    }

    /// Rejects zero sizes and sizes above the limits of [`crate::check`].
    pub fn validate(&self) -> Result<()> {
        check_size("mdn.d_in", self.d_in, MAX_WIDTH)?;
        check_size("mdn.d_hidden", self.d_hidden, MAX_WIDTH)?;
        check_size("mdn.n_components", self.n_components, MAX_WIDTH)?;
        check_size("mdn.d_target", self.d_target, MAX_TARGET)?;
        Ok(())
    }

    /// Builds the head: two FC layers with ReLU between (paper).
    pub fn init(&self, rng: &mut ParamRng, device: &Device) -> Mdn {
        Mdn {
            fc_1: linear(rng, self.d_in, self.d_hidden, device),
            fc_2: linear(
                rng,
                self.d_hidden,
                self.n_components * self.params_per_component(),
                device,
            ),
            d_in: self.d_in,
            n_components: self.n_components,
            d_target: self.d_target,
        }
    }

    /// FLOPs of one forward of `b_sz` rows.
    pub fn flops(&self, b_sz: usize) -> u64 {
        crate::flops::linear(b_sz, self.d_in, self.d_hidden)
            + crate::flops::linear(
                b_sz,
                self.d_hidden,
                self.n_components * self.params_per_component(),
            )
    }
}

/// The MDN head.
#[derive(Module, Debug)]
pub struct Mdn {
    /// First FC layer.
    pub fc_1: Linear,
    /// Second FC layer, emitting the mixture parameters.
    pub fc_2: Linear,
    /// Input width.
    pub d_in: usize,
    /// Number of Gaussians.
    pub n_components: usize,
    /// Target dimension.
    pub d_target: usize,
}

/// Mixture parameters of a batch, as tensors (differentiable).
#[derive(Debug, Clone)]
pub struct MixtureParams {
    /// `[b, n]` log mixture weights (log-softmax of the logits).
    pub log_weights: Tensor<2>,
    /// `[b, n, d]` component means.
    pub means: Tensor<3>,
    /// `[b, n, d]` clamped log of the diagonal of `U`.
    pub log_diag: Tensor<3>,
    /// `[b, n, d, d]` upper-triangular precision Cholesky factors `U`.
    pub precision_cholesky: Tensor<4>,
}

impl Mdn {
    /// # Shapes
    /// - `features`: `[b, d_in]`
    /// - returns the mixture of each row (`n` components over `d` dims)
    pub fn forward(&self, features: Tensor<2>) -> Result<MixtureParams> {
        check_shape(
            "Mdn::forward features",
            &features.dims(),
            &[None, Some(self.d_in)],
        )?;
        let [b_sz, _] = features.dims();
        let device = features.device();
        let (n, d) = (self.n_components, self.d_target);
        let n_off = d * (d - 1) / 2;
        let raw = self.fc_2.forward(relu(self.fc_1.forward(features))); // [b, n * per]
        let raw = raw.reshape([b_sz, n, 1 + 2 * d + n_off]);
        let logits = raw.clone().narrow(2, 0, 1).reshape([b_sz, n]);
        let means = raw.clone().narrow(2, 1, d);
        let log_diag = raw
            .clone()
            .narrow(2, 1 + d, d)
            .clamp(LOG_DIAG_RANGE.0, LOG_DIAG_RANGE.1);
        let (scatter_diag, scatter_off) = scatter_matrices(d, &device);
        let mut u = log_diag.clone().exp().reshape([b_sz * n, d]).matmul(scatter_diag);
        if n_off > 0 {
            let off = raw.narrow(2, 1 + 2 * d, n_off).reshape([b_sz * n, n_off]);
            u = u + off.matmul(scatter_off);
        }
        Ok(MixtureParams {
            log_weights: log_softmax(logits, 1),
            means,
            log_diag,
            precision_cholesky: u.reshape([b_sz, n, d, d]),
        })
    }
}

/// Constant matrices that place the diagonal (`[d, d*d]`) and the strict upper triangle
/// (`[d(d-1)/2, d*d]`, row-major order) into a flattened `d x d` matrix.
fn scatter_matrices(d: usize, device: &Device) -> (Tensor<2>, Tensor<2>) {
    let mut diag = vec![0.0f32; d * d * d];
    for i in 0..d {
        diag[i * d * d + i * d + i] = 1.0;
    }
    let n_off = d * (d - 1) / 2;
    let mut off = vec![0.0f32; n_off.max(1) * d * d];
    let mut k = 0;
    for i in 0..d {
        for j in (i + 1)..d {
            off[k * d * d + i * d + j] = 1.0;
            k += 1;
        }
    }
    (
        Tensor::from_data(TensorData::new(diag, [d, d * d]), device),
        Tensor::from_data(TensorData::new(off, [n_off.max(1), d * d]), device),
    )
}

impl MixtureParams {
    /// Per-row log density `log Σ_k w_k N(x; μ_k, Σ_k)` with a max-shifted log-sum-exp.
    ///
    /// # Shapes
    /// - `target`: `[b, d]`; returns `[b]`
    pub fn log_prob(&self, target: Tensor<2>) -> Result<Tensor<1>> {
        let [b_sz, n, d] = self.means.dims();
        check_shape(
            "MixtureParams::log_prob target",
            &target.dims(),
            &[Some(b_sz), Some(d)],
        )?;
        let diff = target.reshape([b_sz, 1, d]) - self.means.clone(); // [b, n, d]
        let z = self
            .precision_cholesky
            .clone()
            .reshape([b_sz * n, d, d])
            .matmul(diff.reshape([b_sz * n, d, 1]));
        let maha = z.square().sum_dim(1).reshape([b_sz, n]);
        let log_det = self.log_diag.clone().sum_dim(2).reshape([b_sz, n]);
        let log_norm = -0.5 * d as f32 * (2.0 * std::f32::consts::PI).ln();
        let log_comp = self.log_weights.clone() + log_det - maha * 0.5 + log_norm; // [b, n]
        let max = log_comp.clone().max_dim(1).detach(); // [b, 1]
        let lse = (log_comp - max.clone()).exp().sum_dim(1).log() + max;
        Ok(lse.reshape([b_sz]))
    }

    /// Mean negative log-likelihood (paper eq. 1) of `target`.
    ///
    /// # Shapes
    /// - `target`: `[b, d]`; returns `[1]`
    pub fn nll(&self, target: Tensor<2>) -> Result<Tensor<1>> {
        Ok(-self.log_prob(target)?.mean())
    }

    /// Copies the mixtures to the host, one [`GaussianMixture`] per row.
    pub fn to_host(&self) -> Result<Vec<GaussianMixture>> {
        let [b_sz, n, d] = self.means.dims();
        let w = to_vec("mdn log_weights", self.log_weights.clone())?;
        let mu = to_vec("mdn means", self.means.clone())?;
        let u = to_vec("mdn precision_cholesky", self.precision_cholesky.clone())?;
        Ok((0..b_sz)
            .map(|b| GaussianMixture {
                dim: d,
                log_weights: w[b * n..(b + 1) * n].to_vec(),
                means: (0..n)
                    .map(|k| mu[(b * n + k) * d..(b * n + k + 1) * d].to_vec())
                    .collect(),
                precision_cholesky: (0..n)
                    .map(|k| u[(b * n + k) * d * d..(b * n + k + 1) * d * d].to_vec())
                    .collect(),
            })
            .collect())
    }
}

/// One Gaussian mixture on the host.
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianMixture {
    /// Dimension.
    pub dim: usize,
    /// Log mixture weights (normalised).
    pub log_weights: Vec<f32>,
    /// Component means.
    pub means: Vec<Vec<f32>>,
    /// Row-major upper-triangular precision Cholesky factor of each component.
    pub precision_cholesky: Vec<Vec<f32>>,
}

impl GaussianMixture {
    fn component_log_densities(&self, x: &[f32]) -> Vec<f64> {
        let d = self.dim;
        let log_norm = -0.5 * d as f64 * (2.0 * std::f64::consts::PI).ln();
        (0..self.means.len())
            .map(|k| {
                let u = &self.precision_cholesky[k];
                let mu = &self.means[k];
                let mut maha = 0.0f64;
                let mut log_det = 0.0f64;
                for i in 0..d {
                    let zi: f64 = (i..d).map(|j| u[i * d + j] as f64 * (x[j] - mu[j]) as f64).sum();
                    maha += zi * zi;
                    log_det += (u[i * d + i] as f64).ln();
                }
                self.log_weights[k] as f64 + log_det - 0.5 * maha + log_norm
            })
            .collect()
    }

    /// Log density of the mixture at `x`.
    pub fn log_density(&self, x: &[f32]) -> f64 {
        let lc = self.component_log_densities(x);
        let max = lc.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        max + lc.iter().map(|l| (l - max).exp()).sum::<f64>().ln()
    }

    /// The mixture's mean `Σ_k w_k μ_k`.
    pub fn mean(&self) -> Vec<f32> {
        let mut out = vec![0f32; self.dim];
        for (lw, mu) in self.log_weights.iter().zip(&self.means) {
            for (o, m) in out.iter_mut().zip(mu) {
                *o += lw.exp() * m;
            }
        }
        out
    }

    /// The mean of the heaviest component.
    pub fn heaviest_mean(&self) -> Vec<f32> {
        self.log_weights
            .iter()
            .zip(&self.means)
            .max_by(|a, b| a.0.total_cmp(b.0))
            .map_or_else(|| vec![0.0; self.dim], |(_, m)| m.clone())
    }

    /// The point of highest density: from every mean, `iters` fixed-point steps
    /// `x <- (Σ_k r_k P_k)⁻¹ Σ_k r_k P_k μ_k` (`r_k` the responsibilities at `x`), which climb to a
    /// local maximum; the best of the end points (and of the means) is returned.
    pub fn mode(&self, iters: usize) -> Vec<f32> {
        let d = self.dim;
        let precisions: Vec<Vec<f64>> = self
            .precision_cholesky
            .iter()
            .map(|u| {
                let mut p = vec![0.0f64; d * d];
                for i in 0..d {
                    for j in 0..d {
                        p[i * d + j] = (0..d).map(|k| u[k * d + i] as f64 * u[k * d + j] as f64).sum();
                    }
                }
                p
            })
            .collect();
        let mut best = self.means.first().cloned().unwrap_or_else(|| vec![0.0; d]);
        let mut best_ld = self.log_density(&best);
        for start in &self.means {
            let mut x = start.clone();
            for _ in 0..iters {
                let lc = self.component_log_densities(&x);
                let max = lc.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let r: Vec<f64> = lc.iter().map(|l| (l - max).exp()).collect();
                let mut a = vec![0.0f64; d * d];
                let mut rhs = vec![0.0f64; d];
                for (k, rk) in r.iter().enumerate() {
                    for i in 0..d {
                        for j in 0..d {
                            let pij = precisions[k][i * d + j];
                            a[i * d + j] += rk * pij;
                            rhs[i] += rk * pij * self.means[k][j] as f64;
                        }
                    }
                }
                match solve(&mut a, &mut rhs, d) {
                    Some(next) => {
                        let step: f64 = next.iter().zip(&x).map(|(n, o)| (n - *o as f64).abs()).sum();
                        x = next.iter().map(|v| *v as f32).collect();
                        if step < 1e-7 {
                            break;
                        }
                    }
                    None => break,
                }
            }
            let ld = self.log_density(&x);
            if ld > best_ld {
                best_ld = ld;
                best = x;
            }
        }
        best
    }
}

/// Solves `a x = b` (`d x d`, row-major) by Gaussian elimination with partial pivoting.
fn solve(a: &mut [f64], b: &mut [f64], d: usize) -> Option<Vec<f64>> {
    for col in 0..d {
        let pivot = (col..d).max_by(|&i, &j| a[i * d + col].abs().total_cmp(&a[j * d + col].abs()))?;
        if a[pivot * d + col].abs() < 1e-300 {
            return None;
        }
        for k in 0..d {
            a.swap(col * d + k, pivot * d + k);
        }
        b.swap(col, pivot);
        for row in (col + 1)..d {
            let f = a[row * d + col] / a[col * d + col];
            for k in col..d {
                a[row * d + k] -= f * a[col * d + k];
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = vec![0.0f64; d];
    for row in (0..d).rev() {
        let s: f64 = ((row + 1)..d).map(|k| a[row * d + k] * x[k]).sum();
        x[row] = (b[row] - s) / a[row * d + row];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mixture_1d(weights: &[f32], means: &[f32], stds: &[f32]) -> GaussianMixture {
        let total: f32 = weights.iter().sum();
        GaussianMixture {
            dim: 1,
            log_weights: weights.iter().map(|w| (w / total).ln()).collect(),
            means: means.iter().map(|m| vec![*m]).collect(),
            precision_cholesky: stds.iter().map(|s| vec![1.0 / s]).collect(),
        }
    }

    #[test]
    fn mode_is_not_the_heaviest_mean() {
        // A heavy but broad component at 0 and a light narrow one at 3: the density peaks at 3.
        let gm = mixture_1d(&[0.6, 0.4], &[0.0, 3.0], &[5.0, 0.1]);
        let mode = gm.mode(20);
        assert!((mode[0] - 3.0).abs() < 0.01, "{mode:?}");
        assert!((gm.mean()[0] - 1.2).abs() < 1e-5, "{:?}", gm.mean());
        assert_eq!(gm.heaviest_mean(), vec![0.0]);
        // Two overlapping equal components: the mode is between them, not at a mean.
        let gm = mixture_1d(&[0.5, 0.5], &[-0.5, 0.5], &[1.0, 1.0]);
        let mode = gm.mode(100);
        assert!(mode[0].abs() < 1e-3, "{mode:?}");
    }

    #[test]
    fn log_density_matches_closed_form_and_tensor_path() {
        let device = crate::cpu_device();
        let cfg = MdnConfig {
            d_in: 3,
            d_hidden: 8,
            n_components: 3,
            d_target: 4,
        };
        let mdn = cfg.init(&mut ParamRng::new(11), &device);
        let feats = ParamRng::new(12).normal_tensor([2, 3], 1.0, &device);
        let target = ParamRng::new(13).normal_tensor([2, 4], 0.5, &device);
        let params = mdn.forward(feats).unwrap();
        let lp = to_vec("lp", params.log_prob(target.clone()).unwrap()).unwrap();
        let host = params.to_host().unwrap();
        let t = to_vec("t", target).unwrap();
        for b in 0..2 {
            let want = host[b].log_density(&t[b * 4..(b + 1) * 4]);
            assert!((lp[b] as f64 - want).abs() < 1e-3, "{} vs {want}", lp[b]);
        }
        // U is upper triangular with a positive diagonal.
        for u in &host[0].precision_cholesky {
            assert!(u[4] == 0.0 && u[8] == 0.0 && u[9] == 0.0 && u[12] == 0.0);
            assert!(u[0] > 0.0 && u[5] > 0.0 && u[10] > 0.0 && u[15] > 0.0);
        }
        // A 1-d standard normal: log N(0) = -0.5 ln(2 pi).
        let gm = mixture_1d(&[1.0], &[0.0], &[1.0]);
        assert!((gm.log_density(&[0.0]) + 0.5 * (2.0 * std::f64::consts::PI).ln()).abs() < 1e-9);
    }

    #[test]
    fn nll_is_finite_far_from_every_component() {
        let device = crate::cpu_device();
        let cfg = MdnConfig {
            d_in: 2,
            d_hidden: 4,
            n_components: 8,
            d_target: 4,
        };
        let mdn = cfg.init(&mut ParamRng::new(1), &device);
        let params = mdn.forward(Tensor::zeros([1, 2], &device)).unwrap();
        let far = Tensor::<2>::from_data(TensorData::new(vec![1.0e3f32; 4], [1, 4]), &device);
        let nll = to_vec("nll", params.nll(far).unwrap()).unwrap();
        assert!(nll[0].is_finite() && nll[0] > 1.0e3, "{nll:?}");
    }
}
