//! Image classifiers on the foveated image:
//!
//! - [`ConvClassifier`]: the residual conv module (Fig. network (d)) + pooled features + 3-layer
//!   MLP -> logits. With 2 classes it is the action-type classifier ATC (global = 0 / local = 1) or
//!   a next-step classifier NSC (current subtask = 0 / next = 1); with 3 classes the hard-to-reach
//!   case classifier (normal / FromLeft / FromRight, [`gcda_types::HardToReachCase::index`]).
//! - [`AnnotationClassifier`]: the appendix's automatic annotator: ten 3x3 convolutions with ReLU,
//!   2x2 max-pooling between consecutive convolutions while the map is at least 2x2 (ten pools
//!   would shrink a 180-pixel side below one pixel), global average pooling, a 2-layer MLP.

use crate::common::{MlpWidth, OptimConfig, check_image, resnet_paper, resnet_sim, resnet_tiny};
use crate::error::{PolicyError, Result};
use burn::module::Module;
use burn::nn::conv::Conv2d;
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};
use gcda_nn::conv::{ResNet, ResNetConfig};
use gcda_nn::init::{ParamRng, conv_out, conv2d};
use gcda_nn::mlp::Mlp;
use gcda_types::VisionPreset;
use serde::{Deserialize, Serialize};

/// Most classes a classifier config may ask for (the classifiers here have 2 or 3).
const MAX_CLASSES: usize = 64;

/// Configuration of a [`ConvClassifier`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConvClassifierConfig {
    /// Fovea `[w, h]` per eye.
    pub fovea_wh: [usize; 2],
    /// The residual conv module (same as the action networks').
    pub resnet: ResNetConfig,
    /// The MLP (paper: three layers; 200 nodes like the other MLPs).
    pub mlp: MlpWidth,
    /// Number of classes.
    pub n_classes: usize,
    /// Optimiser settings (lr 1e-5).
    pub optim: OptimConfig,
    /// Parameter-initialisation seed.
    pub seed: u64,
}

impl ConvClassifierConfig {
    /// Paper preset with `n_classes` classes (320x180 fovea).
    pub fn paper(n_classes: usize) -> Self {
        Self {
            fovea_wh: [
                VisionPreset::PAPER.fovea.width as usize,
                VisionPreset::PAPER.fovea.height as usize,
            ],
            resnet: resnet_paper(),
            mlp: MlpWidth::PAPER,
            n_classes,
            optim: OptimConfig::action(),
            seed: 0,
        }
    }

    /// Sim preset with `n_classes` classes (128x72 fovea, half-width conv module).
    pub fn sim(n_classes: usize) -> Self {
        Self {
            fovea_wh: [
                VisionPreset::SIM.fovea.width as usize,
                VisionPreset::SIM.fovea.height as usize,
            ],
            resnet: resnet_sim(),
            ..Self::paper(n_classes)
        }
    }

    /// Test size.
    pub fn tiny(n_classes: usize) -> Self {
        Self {
            fovea_wh: [32, 18],
            resnet: resnet_tiny(),
            mlp: MlpWidth {
                d_hidden: 32,
                n_layers: 3,
            },
            ..Self::paper(n_classes)
        }
    }

    /// ATC (global / local) at the paper preset.
    pub fn atc_paper() -> Self {
        Self::paper(2)
    }

    /// ATC at the sim preset.
    pub fn atc_sim() -> Self {
        Self::sim(2)
    }

    /// NSC (this subtask / next) at the paper preset.
    pub fn nsc_paper() -> Self {
        Self::paper(2)
    }

    /// NSC at the sim preset.
    pub fn nsc_sim() -> Self {
        Self::sim(2)
    }

    /// Hard-to-reach case classifier (3 classes) at the paper preset.
    pub fn case_paper() -> Self {
        Self::paper(3)
    }

    /// Hard-to-reach case classifier at the sim preset.
    pub fn case_sim() -> Self {
        Self::sim(3)
    }

    /// Rejects inconsistent values.
    pub fn validate(&self) -> Result<()> {
        crate::common::VisionConfig::Foveated(self.resnet.clone())
            .validate("ConvClassifierConfig", "resnet")?;
        crate::common::check_image_wh("ConvClassifierConfig", "fovea_wh", self.fovea_wh)?;
        if self.n_classes < 2 || self.n_classes > MAX_CLASSES {
            return Err(PolicyError::Config {
                network: "ConvClassifierConfig",
                field: "n_classes".into(),
                reason: format!("{} is outside 2..={MAX_CLASSES}", self.n_classes),
            });
        }
        self.mlp.config(1, 1).validate()?;
        Ok(())
    }

    /// Builds the network from `seed`.
    pub fn init(&self, device: &Device) -> Result<ConvClassifier> {
        self.validate()?;
        let mut rng = ParamRng::new(self.seed);
        Ok(ConvClassifier {
            resnet: self.resnet.init(&mut rng, device),
            mlp: self
                .mlp
                .config(self.resnet.out_dim(), self.n_classes)
                .init(&mut rng, device),
            fovea_wh: self.fovea_wh,
        })
    }

    /// FLOPs of one forward.
    pub fn flops(&self, b_sz: usize) -> u64 {
        self.resnet.flops(b_sz, self.fovea_wh[1], self.fovea_wh[0])
            + self.mlp.config(self.resnet.out_dim(), self.n_classes).flops(b_sz)
    }
}

/// ATC / NSC / case classifier.
#[derive(Module, Debug)]
pub struct ConvClassifier {
    /// Residual conv module.
    pub resnet: ResNet,
    /// Features -> logits.
    pub mlp: Mlp,
    /// Fovea `[w, h]`.
    pub fovea_wh: [usize; 2],
}

impl ConvClassifier {
    /// # Shapes
    /// - `fovea`: `[b, 6, h, w]`; returns logits `[b, n_classes]`
    pub fn forward(&self, fovea: Tensor<4>) -> Result<Tensor<2>> {
        check_image("ConvClassifier::forward fovea", &fovea, self.fovea_wh)?;
        Ok(self.mlp.forward(self.resnet.forward(fovea)?)?)
    }
}

/// Configuration of an [`AnnotationClassifier`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnnotationClassifierConfig {
    /// Fovea `[w, h]` per eye.
    pub fovea_wh: [usize; 2],
    /// Output channels of the ten convolutions.
    pub channels: Vec<usize>,
    /// Hidden width of the 2-layer MLP.
    pub d_hidden: usize,
    /// Classes (2: global / local action).
    pub n_classes: usize,
    /// Optimiser settings (lr 1e-5).
    pub optim: OptimConfig,
    /// Parameter-initialisation seed.
    pub seed: u64,
}

impl AnnotationClassifierConfig {
    /// Paper preset: 320x180, channels 16-16-32-32-64-64-64-64-64-64 (paper-silent), MLP 200.
    pub fn paper() -> Self {
        Self {
            fovea_wh: [
                VisionPreset::PAPER.fovea.width as usize,
                VisionPreset::PAPER.fovea.height as usize,
            ],
            channels: vec![16, 16, 32, 32, 64, 64, 64, 64, 64, 64],
            d_hidden: 200,
            n_classes: 2,
            optim: OptimConfig::action(),
            seed: 0,
        }
    }

    /// Sim preset: 128x72, channels halved.
    pub fn sim() -> Self {
        Self {
            fovea_wh: [
                VisionPreset::SIM.fovea.width as usize,
                VisionPreset::SIM.fovea.height as usize,
            ],
            channels: vec![8, 8, 16, 16, 32, 32, 32, 32, 32, 32],
            ..Self::paper()
        }
    }

    /// Test size.
    pub fn tiny() -> Self {
        Self {
            fovea_wh: [32, 18],
            channels: vec![8; 10],
            d_hidden: 32,
            ..Self::paper()
        }
    }

    /// After which convolutions (index `i`, between conv `i` and `i + 1`) a 2x2 max-pool runs.
    pub fn pool_after(&self) -> Vec<bool> {
        let [mut w, mut h] = self.fovea_wh;
        (0..self.channels.len())
            .map(|i| {
                let pool = i + 1 < self.channels.len() && w >= 2 && h >= 2;
                if pool {
                    (w, h) = (conv_out(w, 2, 2, 0), conv_out(h, 2, 2, 0));
                }
                pool
            })
            .collect()
    }

    /// Rejects inconsistent values.
    pub fn validate(&self) -> Result<()> {
        use gcda_nn::check::{MAX_LAYERS, MAX_WIDTH};
        crate::common::check_image_wh("AnnotationClassifierConfig", "fovea_wh", self.fovea_wh)?;
        if self.channels.is_empty()
            || self.channels.len() > MAX_LAYERS
            || self.channels.iter().any(|&c| c == 0 || c > MAX_WIDTH)
            || self.d_hidden == 0
            || self.d_hidden > MAX_WIDTH
            || self.n_classes < 2
            || self.n_classes > MAX_CLASSES
        {
            return Err(PolicyError::Config {
                network: "AnnotationClassifierConfig",
                field: "channels/d_hidden/n_classes".into(),
                reason: format!("bad sizes in {self:?}"),
            });
        }
        Ok(())
    }

    /// Builds the network from `seed`.
    pub fn init(&self, device: &Device) -> Result<AnnotationClassifier> {
        self.validate()?;
        let mut rng = ParamRng::new(self.seed);
        let mut c_in = crate::STEREO_CHANNELS;
        let mut convs = vec![];
        for &c in &self.channels {
            convs.push(conv2d(&mut rng, c_in, c, 3, 1, 1, device));
            c_in = c;
        }
        let mlp = gcda_nn::mlp::MlpConfig {
            d_in: c_in,
            d_hidden: self.d_hidden,
            d_out: self.n_classes,
            n_layers: 2,
        }
        .init(&mut rng, device);
        Ok(AnnotationClassifier {
            convs,
            pool: MaxPool2dConfig::new([2, 2]).init(),
            pool_after: self.pool_after(),
            mlp,
            fovea_wh: self.fovea_wh,
        })
    }

    /// FLOPs of one forward.
    pub fn flops(&self, b_sz: usize) -> u64 {
        let [mut w, mut h] = self.fovea_wh;
        let mut c_in = crate::STEREO_CHANNELS;
        let mut total = 0;
        for (&c, pool) in self.channels.iter().zip(self.pool_after()) {
            total += gcda_nn::flops::conv2d(b_sz, c_in, c, 3, h, w);
            if pool {
                (w, h) = (conv_out(w, 2, 2, 0), conv_out(h, 2, 2, 0));
            }
            c_in = c;
        }
        total
            + gcda_nn::mlp::MlpConfig {
                d_in: c_in,
                d_hidden: self.d_hidden,
                d_out: self.n_classes,
                n_layers: 2,
            }
            .flops(b_sz)
    }
}

/// The appendix's annotation classifier.
#[derive(Module, Debug)]
pub struct AnnotationClassifier {
    /// The ten convolutions.
    pub convs: Vec<Conv2d>,
    /// 2x2 max-pooling.
    pub pool: MaxPool2d,
    /// Pool after convolution `i`.
    pub pool_after: Vec<bool>,
    /// Pooled features -> logits.
    pub mlp: Mlp,
    /// Fovea `[w, h]`.
    pub fovea_wh: [usize; 2],
}

impl AnnotationClassifier {
    /// # Shapes
    /// - `fovea`: `[b, 6, h, w]`; returns logits `[b, n_classes]`
    pub fn forward(&self, fovea: Tensor<4>) -> Result<Tensor<2>> {
        let b_sz = check_image("AnnotationClassifier::forward fovea", &fovea, self.fovea_wh)?;
        let mut xs = fovea;
        for (conv, &pool) in self.convs.iter().zip(&self.pool_after) {
            xs = relu(conv.forward(xs));
            if pool {
                xs = self.pool.forward(xs);
            }
        }
        let c = xs.dims()[1];
        Ok(self.mlp.forward(xs.mean_dims(&[2, 3]).reshape([b_sz, c]))?)
    }
}
