//! Gaze predictor (paper "Gaze predictor"): the global image (raw image resized to 128x72, stereo
//! stacked on channels) -> five convolutions + SpatialSoftmax -> MDN with 8 full-covariance
//! Gaussians over `[x_l, y_l, x_r, y_r]`, trained with the NLL of eq. 1. At run time the gaze is
//! the mode of the mixture.
//!
//! Outside the network gaze is in raw-image pixels ([`GazePredictor::predict_px`],
//! [`GazePredictor::loss_px`]). Inside, the mixture is fitted to the **whitened** gaze
//! `z = L⁻¹ (x - m)` ([`GazeWhitening`]: `m`, `L L^T` the mean and covariance of the training
//! split's recorded gaze). An invertible affine map changes the likelihood of eq. 1 by a constant
//! and maps modes to modes, so the objective and the answer are the paper's; what changes is the
//! conditioning. In pixels the stereo gaze lies on a thin ridge (`y_l - y_r` varies by ~0.4 px, the
//! position by tens of pixels): the NLL then keeps falling by sharpening the mixture across the
//! ridge (the log-diagonal clamp allows precisions up to e^16), that direction plausibly dominates
//! the gradient reaching the shared encoder, and the predictor never localizes its target. On synthetic one-blob images
//! (`gcda bench gaze-synthetic`, `docs/benchmarks.md`) it stays at the constant predictor's error in
//! pixel coordinates and comes within 1.3x of the eye tracker's floor in whitened ones, in gcda and
//! in its PyTorch twin alike.
//! Configurations without a whitening (configs without the `whitening` field) use the plain range
//! normalisation `x_n = 2 x / W_raw - 1`, `y_n = 2 y / H_raw - 1`.

use crate::GAZE_DIM;
use crate::common::{OptimConfig, check_image, keypoint_encoder};
use crate::error::{PolicyError, Result};
use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use gcda_nn::conv::{KeypointEncoder, KeypointEncoderConfig};
use gcda_nn::init::ParamRng;
use gcda_nn::mdn::{Mdn, MdnConfig, MixtureParams};
use gcda_types::{Gaze, VisionPreset};
use serde::{Deserialize, Serialize};

/// Most fixed-point iterations of the mode search a config may ask for (paper-silent; the
/// presets use 10-20): each runs on every control tick.
const MAX_MODE_ITERS: usize = 1000;

/// The presets' [`GazePredictorConfig::keypoint_loss_weight`]: the NLL and the cross-entropy are
/// both of order one at the start. At weight 1 the GraspBanana predictor is a third better than the
/// constant over all frames after ~1,000 steps (docs/benchmarks.md); other weights are unmeasured.
pub const KEYPOINT_LOSS_WEIGHT: f32 = 1.0;

/// Configuration of a [`GazePredictor`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GazePredictorConfig {
    /// Global image size `[w, h]` per eye (both presets: 128x72, paper).
    pub image_wh: [usize; 2],
    /// Raw image size `[w, h]` in which gaze pixels are expressed (normalisation range).
    pub raw_wh: [usize; 2],
    /// The five convolutions + SpatialSoftmax.
    pub encoder: KeypointEncoderConfig,
    /// Hidden width of the MDN's first FC layer (paper silent; 200 like the paper's MLPs).
    pub mdn_hidden: usize,
    /// Gaussians in the mixture (paper: 8).
    pub n_components: usize,
    /// Fixed-point iterations per start point when searching the mode.
    pub mode_iters: usize,
    /// Optimiser settings (paper: lr 1e-4).
    pub optim: OptimConfig,
    /// Parameter-initialisation seed.
    pub seed: u64,
    /// The target whitening fitted on the training split ([`GazeWhitening::fit`]); `None` is the
    /// plain range normalisation of checkpoints written before it.
    #[serde(default)]
    pub whitening: Option<GazeWhitening>,
    /// Weight of the keypoint loss added to eq. 1's NLL in training ([`GazePredictor::keypoint_loss_px`]):
    /// the cross-entropy that pulls the softmax of feature point 0 onto the recorded left gaze and
    /// that of feature point 1 onto the right gaze. Paper-silent, our addition; 0 is the paper's
    /// loss (and the value of configs without the field). Why: trained on the NLL alone the
    /// predictor learns the cue that late frames give away (the hand on the grasp point) and
    /// memorises scenes, but does not find a small target where nothing else points at it, the
    /// episode's first frame, where the global network plans (GraspBanana at t = 0: no better than
    /// the constant predictor after 5,500 steps; with this loss 0.88x the constant after the `sim`
    /// schedule's 2,076 steps, and the PyTorch twin within 1.1x the eye tracker's floor after
    /// 3,000, `docs/benchmarks.md`). The NLL's gradient reaches a feature point only through its expected
    /// coordinate, `p_j (x_j - E[x])` per pixel, which is ~1/576 of the map at a uniform start; the
    /// cross-entropy's, `p_j - t_j`, is of order one at the target's pixels. The network and its
    /// output are unchanged: at run time the gaze is still the mixture's mode.
    #[serde(default)]
    pub keypoint_loss_weight: f32,
}

/// The affine map between raw-pixel gaze `x` and the whitened coordinates `z = L⁻¹ (x - m)` the
/// mixture is fitted in (see the module header for why).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GazeWhitening {
    /// Mean recorded gaze `m` of the training split, raw pixels `[x_l, y_l, x_r, y_r]`.
    pub mean_px: [f32; GAZE_DIM],
    /// Lower-triangular Cholesky factor `L` (row-major) of the training split's gaze covariance
    /// plus `floor_px^2 I`, raw pixels.
    pub cholesky_px: [f32; GAZE_DIM * GAZE_DIM],
}

impl GazeWhitening {
    /// Variance floor added to the covariance's diagonal (`FLOOR_PX^2`): keeps `L` invertible when
    /// the gaze hardly varies along a direction (a single fixed target, perfectly synchronised
    /// eyes). Any invertible `L` leaves the objective unchanged; the floor only bounds how far the
    /// thinnest direction is stretched.
    pub const FLOOR_PX: f32 = 0.5;

    /// Fits the whitening to gazes in raw pixels; `None` without at least two samples or with a
    /// non-finite one.
    pub fn fit(gazes: &[[f32; GAZE_DIM]]) -> Option<Self> {
        const D: usize = GAZE_DIM;
        if gazes.len() < 2 || gazes.iter().flatten().any(|v| !v.is_finite()) {
            return None;
        }
        let n = gazes.len() as f64;
        let mut mean = [0f64; D];
        for g in gazes {
            for (m, v) in mean.iter_mut().zip(g) {
                *m += f64::from(*v) / n;
            }
        }
        let mut cov = [0f64; D * D];
        for g in gazes {
            for i in 0..D {
                for j in 0..D {
                    cov[i * D + j] += (f64::from(g[i]) - mean[i]) * (f64::from(g[j]) - mean[j]) / (n - 1.0);
                }
            }
        }
        for i in 0..D {
            cov[i * D + i] += f64::from(Self::FLOOR_PX).powi(2);
        }
        let mut l = [0f64; D * D];
        for i in 0..D {
            for j in 0..=i {
                let s: f64 = (0..j).map(|k| l[i * D + k] * l[j * D + k]).sum();
                if i == j {
                    let d = cov[i * D + i] - s;
                    if d <= 0.0 {
                        return None;
                    }
                    l[i * D + i] = d.sqrt();
                } else {
                    l[i * D + j] = (cov[i * D + j] - s) / l[j * D + j];
                }
            }
        }
        Some(Self {
            mean_px: mean.map(|v| v as f32),
            cholesky_px: l.map(|v| v as f32),
        })
    }

    /// Rejects a non-finite mean or a factor that is not lower-triangular with a diagonal of at
    /// least [`Self::FLOOR_PX`] (what [`Self::fit`] guarantees: the Cholesky factor of `C + f^2 I`
    /// has every diagonal entry `>= f`).
    pub fn validate(&self) -> Result<()> {
        const D: usize = GAZE_DIM;
        let bad = |reason: String| PolicyError::Config {
            network: "GazePredictorConfig",
            field: "whitening".into(),
            reason,
        };
        if self
            .mean_px
            .iter()
            .chain(&self.cholesky_px)
            .any(|v| !v.is_finite())
        {
            return Err(bad("non-finite value".into()));
        }
        for i in 0..D {
            let d = self.cholesky_px[i * D + i];
            if d < 0.999 * Self::FLOOR_PX {
                return Err(bad(format!(
                    "diagonal entry {i} is {d}, expected at least the floor {} px",
                    Self::FLOOR_PX
                )));
            }
            for j in (i + 1)..D {
                if self.cholesky_px[i * D + j] != 0.0 {
                    return Err(bad(format!("entry ({i}, {j}) above the diagonal is not zero")));
                }
            }
        }
        Ok(())
    }

    /// `L⁻¹` (lower-triangular, row-major), by forward substitution.
    pub fn inverse(&self) -> [f32; GAZE_DIM * GAZE_DIM] {
        const D: usize = GAZE_DIM;
        let l = self.cholesky_px.map(f64::from);
        let mut inv = [0f64; D * D];
        for col in 0..D {
            for i in col..D {
                let rhs = if i == col { 1.0 } else { 0.0 };
                let s: f64 = (col..i).map(|k| l[i * D + k] * inv[k * D + col]).sum();
                inv[i * D + col] = (rhs - s) / l[i * D + i];
            }
        }
        inv.map(|v| v as f32)
    }

    /// Raw pixels of a whitened point: `m + L z`.
    pub fn to_px(&self, z: &[f32]) -> [f32; GAZE_DIM] {
        const D: usize = GAZE_DIM;
        let mut x = self.mean_px;
        for (i, xi) in x.iter_mut().enumerate() {
            *xi += (0..=i)
                .map(|k| self.cholesky_px[i * D + k] * z.get(k).copied().unwrap_or(0.0))
                .sum::<f32>();
        }
        x
    }
}

impl GazePredictorConfig {
    /// Paper preset: 128x72 global image of a 1280x720 raw image; convolutions 32-32-64-64 and
    /// 32 feature points (paper-silent widths, those of Kim et al. 2021's gaze predictor scale).
    pub fn paper() -> Self {
        Self::for_preset(VisionPreset::PAPER, 32, 32)
    }

    /// Sim preset: the same 128x72 global image (of a 512x288 raw image) at half the channels.
    pub fn sim() -> Self {
        Self::for_preset(VisionPreset::SIM, 16, 16)
    }

    /// Test size: 32x18 images, 4 channels, 2 Gaussians.
    pub fn tiny() -> Self {
        Self {
            image_wh: [32, 18],
            raw_wh: [128, 72],
            encoder: keypoint_encoder(4, 4),
            mdn_hidden: 16,
            n_components: 2,
            mode_iters: 10,
            optim: OptimConfig::gaze(),
            seed: 0,
            whitening: None,
            keypoint_loss_weight: KEYPOINT_LOSS_WEIGHT,
        }
    }

    fn for_preset(preset: VisionPreset, width: usize, keypoints: usize) -> Self {
        Self {
            image_wh: [preset.global.width as usize, preset.global.height as usize],
            raw_wh: [preset.raw.width as usize, preset.raw.height as usize],
            encoder: keypoint_encoder(width, keypoints),
            mdn_hidden: 200,
            n_components: 8,
            mode_iters: 20,
            optim: OptimConfig::gaze(),
            seed: 0,
            whitening: None,
            keypoint_loss_weight: KEYPOINT_LOSS_WEIGHT,
        }
    }

    fn mdn(&self) -> MdnConfig {
        MdnConfig {
            d_in: self.encoder.out_dim(),
            d_hidden: self.mdn_hidden,
            n_components: self.n_components,
            d_target: GAZE_DIM,
        }
    }

    /// Rejects inconsistent values.
    pub fn validate(&self) -> Result<()> {
        const NET: &str = "GazePredictorConfig";
        crate::common::check_image_wh(NET, "image_wh", self.image_wh)?;
        crate::common::check_image_wh(NET, "raw_wh", self.raw_wh)?;
        if self.mode_iters > MAX_MODE_ITERS {
            return Err(PolicyError::Config {
                network: NET,
                field: "mode_iters".into(),
                reason: format!("{} > {MAX_MODE_ITERS}", self.mode_iters),
            });
        }
        crate::common::VisionConfig::Global(self.encoder.clone())
            .validate("GazePredictorConfig", "encoder")?;
        self.mdn().validate()?;
        if let Some(w) = &self.whitening {
            w.validate()?;
            // The mean of recorded gazes lies in the raw image they were recorded on.
            let [rw, rh] = self.raw_wh.map(|v| v as f32);
            if let Some(k) = (0..GAZE_DIM).find(|&k| {
                let limit = if k % 2 == 0 { rw } else { rh };
                !(0.0..=limit).contains(&w.mean_px[k])
            }) {
                return Err(PolicyError::Config {
                    network: NET,
                    field: format!("whitening.mean_px[{k}]"),
                    reason: format!(
                        "{} px lies outside the {rw}x{rh} raw image (a mean of recorded gazes lies inside it)",
                        w.mean_px[k]
                    ),
                });
            }
        }
        let w = self.keypoint_loss_weight;
        if !(w.is_finite() && w >= 0.0) {
            return Err(PolicyError::Config {
                network: NET,
                field: "keypoint_loss_weight".into(),
                reason: format!("{w} (expected a finite number >= 0)"),
            });
        }
        if w > 0.0 && self.encoder.out_dim() < 2 * 2 {
            return Err(PolicyError::Config {
                network: NET,
                field: "keypoint_loss_weight".into(),
                reason: format!(
                    "{w} needs at least 2 feature points (one per eye), the encoder has {}",
                    self.encoder.out_dim() / 2
                ),
            });
        }
        Ok(())
    }

    /// Builds the network from `seed`.
    pub fn init(&self, device: &Device) -> Result<GazePredictor> {
        self.validate()?;
        let mut rng = ParamRng::new(self.seed);
        Ok(GazePredictor {
            encoder: self.encoder.init(&mut rng, device),
            mdn: self.mdn().init(&mut rng, device),
            image_wh: self.image_wh,
            raw_wh: self.raw_wh,
            mode_iters: self.mode_iters,
            whitening: self.whitening.clone(),
        })
    }

    /// FLOPs of one forward of `b_sz` images.
    pub fn flops(&self, b_sz: usize) -> u64 {
        self.encoder.flops(b_sz, self.image_wh[1], self.image_wh[0]) + self.mdn().flops(b_sz)
    }
}

/// The gaze predictor `ρ`.
#[derive(Module, Debug)]
pub struct GazePredictor {
    /// Five convolutions + SpatialSoftmax.
    pub encoder: KeypointEncoder,
    /// Mixture density head.
    pub mdn: Mdn,
    /// Global image `[w, h]`.
    pub image_wh: [usize; 2],
    /// Raw image `[w, h]`.
    pub raw_wh: [usize; 2],
    /// Mode-search iterations.
    pub mode_iters: usize,
    /// Target whitening (`None`: range normalisation); saved in the config, not the weights.
    #[module(skip)]
    pub whitening: Option<GazeWhitening>,
}

impl GazePredictor {
    /// The gaze mixture in normalised coordinates.
    ///
    /// # Shapes
    /// - `image`: `[b, 6, h, w]` global stereo image (normalised)
    /// - returns a mixture over `[b, 4]` normalised gaze
    pub fn forward(&self, image: Tensor<4>) -> Result<MixtureParams> {
        Ok(self.forward_with_maps(image)?.0)
    }

    /// [`Self::forward`] and the encoder's last feature maps (before the SpatialSoftmax), from
    /// one pass: what [`Self::keypoint_loss_px`] reads.
    ///
    /// # Shapes
    /// - `image`: `[b, 6, h, w]`; returns the mixture and `[b, c, h', w']`
    pub fn forward_with_maps(&self, image: Tensor<4>) -> Result<(MixtureParams, Tensor<4>)> {
        check_image("GazePredictor::forward image", &image, self.image_wh)?;
        let maps = self.encoder.feature_maps(image)?;
        let points = self.encoder.spatial_softmax.forward(maps.clone())?;
        Ok((self.mdn.forward(points)?, maps))
    }

    /// The keypoint loss ([`GazePredictorConfig::keypoint_loss_weight`]): the cross-entropy of
    /// feature point 0's softmax against the left gaze's pixel and of feature point 1's against
    /// the right gaze's (each a bilinear target on the map's grid,
    /// [`gcda_nn::spatial_softmax::bilinear_target`]), summed over the eyes, averaged over the
    /// batch. Its minimum is the targets' entropy, not 0.
    ///
    /// # Shapes
    /// - `maps`: `[b, c, h', w']` from [`Self::forward_with_maps`], `c >= 2`; `gaze_px`: `b`
    ///   rows of `[x_l, y_l, x_r, y_r]` raw pixels, flat; returns `[1]`
    pub fn keypoint_loss_px(&self, maps: Tensor<4>, gaze_px: &[f32]) -> Result<Tensor<1>> {
        let [b, c, h, w] = maps.dims();
        if c < 2 || gaze_px.len() != b * GAZE_DIM {
            return Err(PolicyError::Input {
                network: "GazePredictor",
                reason: format!(
                    "keypoint loss: {c} feature maps (expected at least 2) and {} gaze values (expected {} for {b} images)",
                    gaze_px.len(),
                    b * GAZE_DIM
                ),
            });
        }
        let [rw, rh] = self.raw_wh.map(|v| v as f32);
        let mut targets = Vec::with_capacity(b * 2 * h * w);
        for g in gaze_px.chunks(GAZE_DIM) {
            for eye in 0..2 {
                let point = [2.0 * g[2 * eye] / rw - 1.0, 2.0 * g[2 * eye + 1] / rh - 1.0];
                targets.extend(gcda_nn::spatial_softmax::bilinear_target(point, h, w));
            }
        }
        let device = maps.device();
        let targets = Tensor::<3>::from_data(TensorData::new(targets, [b, 2, h * w]), &device);
        let log_probs = self.encoder.spatial_softmax.log_probs(maps.narrow(1, 0, 2))?;
        Ok((targets * log_probs).sum().neg() / b.max(1) as f32)
    }

    /// Pixel gaze `[b, 4]` to the mixture's coordinates (whitened, or range-normalised).
    pub fn normalise_px(&self, gaze_px: Tensor<2>) -> Result<Tensor<2>> {
        gcda_nn::check::check_shape("GazePredictor gaze_px", &gaze_px.dims(), &[None, Some(GAZE_DIM)])?;
        let device = gaze_px.device();
        if let Some(w) = &self.whitening {
            let mean = Tensor::<2>::from_data(TensorData::new(w.mean_px.to_vec(), [1, GAZE_DIM]), &device);
            // z = L⁻¹ (x - m), as rows: (x - m) L⁻ᵀ.
            let inv = w.inverse();
            let mut inv_t = [0f32; GAZE_DIM * GAZE_DIM];
            for i in 0..GAZE_DIM {
                for j in 0..GAZE_DIM {
                    inv_t[j * GAZE_DIM + i] = inv[i * GAZE_DIM + j];
                }
            }
            let inv_t =
                Tensor::<2>::from_data(TensorData::new(inv_t.to_vec(), [GAZE_DIM, GAZE_DIM]), &device);
            return Ok((gaze_px - mean).matmul(inv_t));
        }
        let [w, h] = self.raw_wh.map(|v| v as f32);
        let scale = Tensor::<2>::from_data(
            TensorData::new(vec![2.0 / w, 2.0 / h, 2.0 / w, 2.0 / h], [1, 4]),
            &device,
        );
        Ok(gaze_px * scale - 1.0)
    }

    /// NLL (eq. 1) of the measured gaze in pixels.
    ///
    /// # Shapes
    /// - `params`: from [`Self::forward`]; `gaze_px`: `[b, 4]`; returns `[1]`
    pub fn loss_px(&self, params: &MixtureParams, gaze_px: Tensor<2>) -> Result<Tensor<1>> {
        Ok(params.nll(self.normalise_px(gaze_px)?)?)
    }

    /// A point of the mixture's coordinates in raw pixels.
    pub fn to_px(&self, x: &[f32]) -> [f32; GAZE_DIM] {
        if let Some(w) = &self.whitening {
            return w.to_px(x);
        }
        let [w, h] = self.raw_wh.map(|v| v as f32);
        let at = |i: usize| x.get(i).copied().unwrap_or(0.0);
        [
            (at(0) + 1.0) * w / 2.0,
            (at(1) + 1.0) * h / 2.0,
            (at(2) + 1.0) * w / 2.0,
            (at(3) + 1.0) * h / 2.0,
        ]
    }

    /// The predicted gaze (mode of the mixture) of each image, in raw pixels.
    ///
    /// # Shapes
    /// - `image`: `[b, 6, h, w]`; returns `b` gazes
    pub fn predict_px(&self, image: Tensor<4>) -> Result<Vec<Gaze>> {
        let [mode] = self.point_estimates_px(image, [GazeEstimate::Mode])?;
        Ok(mode)
    }

    /// Point estimates of each image's gaze mixture, in raw pixels, from one forward pass: for
    /// each of `estimates`, the `b` gazes.
    ///
    /// # Shapes
    /// - `image`: `[b, 6, h, w]`; returns `N` vectors of `b` gazes
    pub fn point_estimates_px<const N: usize>(
        &self,
        image: Tensor<4>,
        estimates: [GazeEstimate; N],
    ) -> Result<[Vec<Gaze>; N]> {
        let mixtures = self.forward(image)?.to_host()?;
        let point = |m: &gcda_nn::mdn::GaussianMixture, estimate: GazeEstimate| {
            let x = match estimate {
                GazeEstimate::Mode => m.mode(self.mode_iters),
                GazeEstimate::Mean => m.mean(),
                GazeEstimate::HeaviestMean => m.heaviest_mean(),
            };
            Gaze::decode(&self.to_px(&x)).map_err(|e| PolicyError::Input {
                network: "GazePredictor",
                reason: e.to_string(),
            })
        };
        let mut out = estimates.map(|_| Vec::with_capacity(mixtures.len()));
        for m in &mixtures {
            for (gazes, estimate) in out.iter_mut().zip(estimates) {
                gazes.push(point(m, estimate)?);
            }
        }
        Ok(out)
    }
}

/// Which point of the gaze mixture stands for the gaze.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GazeEstimate {
    /// The point of highest density (what the robot uses).
    Mode,
    /// The mixture's mean.
    Mean,
    /// The mean of the heaviest component.
    HeaviestMean,
}

#[cfg(test)]
mod tests {
    use super::*;
    use gcda_nn::check::to_vec;

    /// Stereo gazes on a thin ridge: the position varies by tens of pixels, `y_l - y_r` by 0.3 px.
    fn ridge(n: usize) -> Vec<[f32; GAZE_DIM]> {
        (0..n)
            .map(|i| {
                let (a, b, c) = ((i * 37 % 101) as f32, (i * 53 % 89) as f32, (i * 11 % 7) as f32);
                [
                    200.0 + a,
                    100.0 + 0.5 * b,
                    180.0 + a - 0.1 * c,
                    100.0 + 0.5 * b + 0.05 * c,
                ]
            })
            .collect()
    }

    #[test]
    fn whitening_maps_the_training_gaze_to_unit_covariance_and_back() {
        let gazes = ridge(500);
        let w = GazeWhitening::fit(&gazes).unwrap();
        w.validate().unwrap();
        let mut cfg = GazePredictorConfig::tiny();
        // The gazes are pixels of a 512x288 raw image (training adopts the data's size at `tiny`).
        cfg.raw_wh = [512, 288];
        cfg.whitening = Some(w.clone());
        let device = gcda_nn::cpu_device();
        let net = cfg.init(&device).unwrap();
        let flat: Vec<f32> = gazes.iter().flatten().copied().collect();
        let z = net
            .normalise_px(Tensor::from_data(
                TensorData::new(flat.clone(), [gazes.len(), GAZE_DIM]),
                &device,
            ))
            .unwrap();
        let z = to_vec("z", z).unwrap();
        // Mean 0, and covariance I - f^2 L⁻¹ L⁻ᵀ: unit where the gaze varies far more than the floor
        // f, shrunk where it does not (x_l - x_r here varies by ~0.2 px).
        let inv = w.inverse();
        let f2 = GazeWhitening::FLOOR_PX.powi(2);
        for i in 0..GAZE_DIM {
            let mean: f32 = z.chunks(GAZE_DIM).map(|r| r[i]).sum::<f32>() / gazes.len() as f32;
            assert!(mean.abs() < 1e-3, "mean {i}: {mean}");
            for j in 0..GAZE_DIM {
                let c: f32 = z.chunks(GAZE_DIM).map(|r| r[i] * r[j]).sum::<f32>() / (gazes.len() - 1) as f32;
                let floor: f32 = (0..GAZE_DIM)
                    .map(|k| inv[i * GAZE_DIM + k] * inv[j * GAZE_DIM + k])
                    .sum::<f32>()
                    * f2;
                let want = if i == j { 1.0 } else { 0.0 };
                assert!(
                    (c + floor - want).abs() < 1e-2,
                    "cov ({i}, {j}) = {c}, floor share {floor}"
                );
            }
        }
        // The two largest directions keep ~unit variance (the floor is small against them).
        let var0: f32 = z.chunks(GAZE_DIM).map(|r| r[0] * r[0]).sum::<f32>() / (gazes.len() - 1) as f32;
        assert!((var0 - 1.0).abs() < 0.01, "{var0}");
        // And back to pixels.
        for (row, g) in z.chunks(GAZE_DIM).zip(&gazes) {
            let px = net.to_px(row);
            for (a, b) in px.iter().zip(g) {
                assert!((a - b).abs() < 1e-2, "{px:?} vs {g:?}");
            }
        }
    }

    #[test]
    fn whitening_rejects_what_it_cannot_invert() {
        assert!(GazeWhitening::fit(&[[1.0; GAZE_DIM]]).is_none());
        assert!(GazeWhitening::fit(&[[1.0; GAZE_DIM], [f32::NAN; GAZE_DIM]]).is_none());
        // A constant gaze is invertible thanks to the floor.
        let w = GazeWhitening::fit(&[[5.0; GAZE_DIM]; 4]).unwrap();
        assert!((w.cholesky_px[0] - GazeWhitening::FLOOR_PX).abs() < 1e-6);
        let mut bad = w.clone();
        bad.cholesky_px[1] = 1.0;
        assert!(bad.validate().is_err());
        bad = w;
        bad.cholesky_px[5] = 0.1;
        assert!(bad.validate().is_err());
        // A mean gaze outside the raw image is no training set's mean.
        let mut cfg = GazePredictorConfig::tiny();
        let mut far = GazeWhitening::fit(&[[5.0; GAZE_DIM]; 4]).unwrap();
        far.mean_px[2] = 1e9;
        cfg.whitening = Some(far);
        let e = cfg.validate().unwrap_err().to_string();
        assert!(e.contains("whitening.mean_px[2]") && e.contains("outside"), "{e}");
        // An old config without the field still loads (range normalisation).
        let mut json = serde_json::to_value(GazePredictorConfig::tiny()).unwrap();
        json.as_object_mut().unwrap().remove("whitening");
        let cfg: GazePredictorConfig = serde_json::from_value(json).unwrap();
        assert_eq!(cfg.whitening, None);
    }

    #[test]
    fn the_keypoint_loss_is_lowest_where_each_eyes_feature_point_sits_on_its_gaze() {
        let device = gcda_nn::cpu_device();
        let net = GazePredictorConfig::tiny().init(&device).unwrap();
        let [w, h] = net.raw_wh.map(|v| v as f32);
        // The tiny preset's last map (a few cells per axis for its 32x18 image).
        let maps = net
            .encoder
            .feature_maps(Tensor::zeros([1, 6, 18, 32], &device))
            .unwrap();
        let [_, c, mh, mw] = maps.dims();
        assert!(c >= 2);
        // Channel 0 peaks at pixel (row 1, col 2), channel 1 at (row 2, col 5).
        let peak = |cells: [(usize, usize); 2]| {
            let mut data = vec![0.0f32; c * mh * mw];
            for (ch, (r, col)) in cells.iter().enumerate() {
                data[ch * mh * mw + r * mw + col] = 8.0;
            }
            Tensor::<4>::from_data(TensorData::new(data, [1, c, mh, mw]), &device)
        };
        // Raw pixels of a grid cell's centre (SpatialSoftmax coordinates -1..1 span the image).
        let px = |r: usize, col: usize| [col as f32 / (mw - 1) as f32 * w, r as f32 / (mh - 1) as f32 * h];
        let (l, r) = (px(1, 2), px(2, 5));
        let gaze = [l[0], l[1], r[0], r[1]];
        let loss = |maps| to_vec("kp", net.keypoint_loss_px(maps, &gaze).unwrap()).unwrap()[0];
        let on = loss(peak([(1, 2), (2, 5)]));
        let swapped = loss(peak([(2, 5), (1, 2)]));
        let flat = loss(Tensor::zeros([1, c, mh, mw], &device));
        assert!(
            on < flat && flat < swapped,
            "on {on}, flat {flat}, swapped {swapped}"
        );
        // The uniform map's loss is the log of the number of cells.
        assert!((flat - 2.0 * ((mh * mw) as f32).ln()).abs() < 1e-3, "{flat}");
        // A gaze count that does not match the batch is refused.
        assert!(net.keypoint_loss_px(peak([(0, 0), (0, 0)]), &gaze[..3]).is_err());
    }

    #[test]
    fn the_keypoint_loss_weight_must_be_finite_and_not_negative_and_defaults_to_the_papers_zero() {
        for bad in [-1.0, f32::NAN, f32::INFINITY] {
            let mut cfg = GazePredictorConfig::tiny();
            cfg.keypoint_loss_weight = bad;
            let e = cfg.validate().unwrap_err().to_string();
            assert!(e.contains("keypoint_loss_weight"), "{e}");
        }
        let mut json = serde_json::to_value(GazePredictorConfig::sim()).unwrap();
        json.as_object_mut().unwrap().remove("keypoint_loss_weight");
        let cfg: GazePredictorConfig = serde_json::from_value(json).unwrap();
        assert_eq!(cfg.keypoint_loss_weight, 0.0);
        assert_eq!(
            GazePredictorConfig::sim().keypoint_loss_weight,
            KEYPOINT_LOSS_WEIGHT
        );
    }
}
