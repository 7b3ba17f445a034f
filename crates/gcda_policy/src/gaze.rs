//! Gaze predictor (paper "Gaze predictor"): the global image (raw image resized to 128x72, stereo
//! stacked on channels) -> five convolutions + SpatialSoftmax -> MDN with 8 full-covariance
//! Gaussians over `[x_l, y_l, x_r, y_r]`, trained with the NLL of eq. 1. At run time the gaze is
//! the mode of the mixture.
//!
//! Coordinates are normalised inside the network (`x_n = 2 x / W_raw - 1`, `y_n = 2 y / H_raw - 1`)
//! and in raw-image pixels outside ([`GazePredictor::predict_px`], [`GazePredictor::loss_px`]).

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
        if self.image_wh.contains(&0) || self.raw_wh.contains(&0) {
            return Err(PolicyError::Config {
                network: "GazePredictorConfig",
                field: "image_wh/raw_wh",
                reason: "zero size".into(),
            });
        }
        crate::common::VisionConfig::Global(self.encoder.clone()).validate("GazePredictorConfig")?;
        self.mdn().validate()?;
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
}

impl GazePredictor {
    /// The gaze mixture in normalised coordinates.
    ///
    /// # Shapes
    /// - `image`: `[b, 6, h, w]` global stereo image (normalised)
    /// - returns a mixture over `[b, 4]` normalised gaze
    pub fn forward(&self, image: Tensor<4>) -> Result<MixtureParams> {
        check_image("GazePredictor::forward image", &image, self.image_wh)?;
        Ok(self.mdn.forward(self.encoder.forward(image)?)?)
    }

    /// Pixel gaze `[b, 4]` to normalised coordinates.
    pub fn normalise_px(&self, gaze_px: Tensor<2>) -> Result<Tensor<2>> {
        gcda_nn::check::check_shape("GazePredictor gaze_px", &gaze_px.dims(), &[None, Some(GAZE_DIM)])?;
        let [w, h] = self.raw_wh.map(|v| v as f32);
        let scale = Tensor::<2>::from_data(
            TensorData::new(vec![2.0 / w, 2.0 / h, 2.0 / w, 2.0 / h], [1, 4]),
            &gaze_px.device(),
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

    /// The predicted gaze (mode of the mixture) of each image, in raw pixels.
    ///
    /// # Shapes
    /// - `image`: `[b, 6, h, w]`; returns `b` gazes
    pub fn predict_px(&self, image: Tensor<4>) -> Result<Vec<Gaze>> {
        let mixtures = self.forward(image)?.to_host()?;
        let [w, h] = self.raw_wh.map(|v| v as f32);
        mixtures
            .iter()
            .map(|m| {
                let x = m.mode(self.mode_iters);
                let px = [
                    (x[0] + 1.0) * w / 2.0,
                    (x[1] + 1.0) * h / 2.0,
                    (x[2] + 1.0) * w / 2.0,
                    (x[3] + 1.0) * h / 2.0,
                ];
                Gaze::decode(&px).map_err(|e| PolicyError::Input {
                    network: "GazePredictor",
                    reason: e.to_string(),
                })
            })
            .collect()
    }
}
