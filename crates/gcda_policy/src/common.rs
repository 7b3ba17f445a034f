//! Pieces shared by the networks: optimiser settings, MLP widths, the vision branch.

use crate::STEREO_CHANNELS;
use crate::error::{PolicyError, Result};
use burn::module::Module;
use burn::tensor::{Device, Tensor};
use gcda_nn::check::check_shape;
use gcda_nn::conv::{ConvSpec, KeypointEncoder, KeypointEncoderConfig, ResBlockSpec, ResNet, ResNetConfig};
use gcda_nn::init::ParamRng;
use gcda_nn::mlp::MlpConfig;
use gcda_nn::radam::RAdamConfig;
use serde::{Deserialize, Serialize};

/// Training settings of a network (appendix "Model training": RAdam, weight decay 0.01, batch 16;
/// learning rate 1e-5 for the action networks and classifiers, 1e-4 for the gaze predictor).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OptimConfig {
    /// Learning rate.
    pub learning_rate: f64,
    /// Batch size.
    pub batch_size: usize,
    /// RAdam hyper-parameters.
    pub radam: RAdamConfig,
}

impl OptimConfig {
    /// Action networks and classifiers: lr 1e-5, batch 16.
    pub fn action() -> Self {
        Self {
            learning_rate: 1e-5,
            batch_size: 16,
            radam: RAdamConfig::default(),
        }
    }

    /// Gaze predictor: lr 1e-4, batch 16.
    pub fn gaze() -> Self {
        Self {
            learning_rate: 1e-4,
            batch_size: 16,
            radam: RAdamConfig::default(),
        }
    }
}

/// Hidden width and depth of an MLP whose input and output widths follow from the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct MlpWidth {
    /// Nodes per hidden layer (paper: 200).
    pub d_hidden: usize,
    /// FC layers (paper: 3).
    pub n_layers: usize,
}

impl MlpWidth {
    /// The paper's MLP: 3 FC layers of 200 nodes.
    pub const PAPER: MlpWidth = MlpWidth {
        d_hidden: 200,
        n_layers: 3,
    };

    /// The full MLP config between `d_in` and `d_out`.
    pub fn config(&self, d_in: usize, d_out: usize) -> MlpConfig {
        MlpConfig {
            d_in,
            d_hidden: self.d_hidden,
            d_out,
            n_layers: self.n_layers,
        }
    }
}

/// Which image a network sees and how it is encoded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VisionConfig {
    /// Foveated image through the residual conv module (GC-DA).
    Foveated(ResNetConfig),
    /// Global image through 5 conv + SpatialSoftmax (Dual-resolution ablation (h)).
    Global(KeypointEncoderConfig),
}

impl VisionConfig {
    /// Width of the feature vector `f_t`.
    pub fn out_dim(&self) -> usize {
        match self {
            VisionConfig::Foveated(c) => c.out_dim(),
            VisionConfig::Global(c) => c.out_dim(),
        }
    }

    /// Validates the encoder config (6 input channels); `at` is where it sits in the network's
    /// config file (`vision.foveated` of a global network, `resnet` of a local one), so an error
    /// names the field by its path there.
    pub fn validate(&self, network: &'static str, at: &str) -> Result<()> {
        let in_channels = match self {
            VisionConfig::Foveated(c) => {
                c.validate().map_err(|e| e.within(at))?;
                c.in_channels
            }
            VisionConfig::Global(c) => {
                c.validate().map_err(|e| e.within(at))?;
                c.in_channels
            }
        };
        if in_channels != STEREO_CHANNELS {
            return Err(PolicyError::Config {
                network,
                field: format!("{at}.in_channels"),
                reason: format!("{in_channels}, expected 6 (stereo RGB)"),
            });
        }
        Ok(())
    }

    /// Builds the branch.
    pub fn init(&self, rng: &mut ParamRng, device: &Device) -> Vision {
        match self {
            VisionConfig::Foveated(c) => Vision {
                resnet: Some(c.init(rng, device)),
                keypoints: None,
            },
            VisionConfig::Global(c) => Vision {
                resnet: None,
                keypoints: Some(c.init(rng, device)),
            },
        }
    }

    /// FLOPs of one forward at `image_wh`.
    pub fn flops(&self, b_sz: usize, image_wh: [usize; 2]) -> u64 {
        match self {
            VisionConfig::Foveated(c) => c.flops(b_sz, image_wh[1], image_wh[0]),
            VisionConfig::Global(c) => c.flops(b_sz, image_wh[1], image_wh[0]),
        }
    }
}

/// The vision branch: exactly one of the two encoders is present.
#[derive(Module, Debug)]
pub struct Vision {
    /// Residual conv module (foveated vision).
    pub resnet: Option<ResNet>,
    /// 5 conv + SpatialSoftmax (global vision).
    pub keypoints: Option<KeypointEncoder>,
}

impl Vision {
    /// # Shapes
    /// - `image`: `[b, 6, h, w]`; returns `f_t`: `[b, out_dim]`
    pub fn forward(&self, image: Tensor<4>) -> Result<Tensor<2>> {
        match (&self.resnet, &self.keypoints) {
            (Some(r), _) => Ok(r.forward(image)?),
            (None, Some(k)) => Ok(k.forward(image)?),
            (None, None) => Err(PolicyError::Input {
                network: "Vision",
                reason: "no encoder".into(),
            }),
        }
    }
}

/// Largest image side a network config may name (the paper's raw camera image is 1280 wide).
pub const MAX_IMAGE_SIDE: usize = 4096;

/// Checks that both sides of image size `wh` (config field `field` of `network`) lie in
/// `1..=MAX_IMAGE_SIDE`.
pub fn check_image_wh(network: &'static str, field: &'static str, wh: [usize; 2]) -> Result<()> {
    if wh.iter().any(|&s| s == 0 || s > MAX_IMAGE_SIDE) {
        return Err(PolicyError::Config {
            network,
            field: field.into(),
            reason: format!("{}x{} is outside 1..={MAX_IMAGE_SIDE} per side", wh[0], wh[1]),
        });
    }
    Ok(())
}

/// Checks `1 <= value <= max` for config field `field` of `network`.
pub fn check_count(network: &'static str, field: &'static str, value: usize, max: usize) -> Result<()> {
    if value == 0 || value > max {
        return Err(PolicyError::Config {
            network,
            field: field.into(),
            reason: format!("{value} is outside 1..={max}"),
        });
    }
    Ok(())
}

/// Checks a stereo image batch `[b, 6, h, w]` against the configured `[w, h]`; returns `b`.
pub fn check_image(what: &str, image: &Tensor<4>, image_wh: [usize; 2]) -> Result<usize> {
    check_shape(
        what,
        &image.dims(),
        &[None, Some(STEREO_CHANNELS), Some(image_wh[1]), Some(image_wh[0])],
    )?;
    Ok(image.dims()[0])
}

/// The foveal residual conv module at the paper preset (320x180 input): stem 32 channels stride 2,
/// four stages 32/64/128/128 (strides 1, 2, 2, 2) -> `f_t` of 128. The paper gives no widths; these
/// follow the ResNet-18 pattern at a quarter of its width, which keeps a batch-1 forward of the
/// whole control step well under the 200 ms budget of 5 Hz control.
pub fn resnet_paper() -> ResNetConfig {
    ResNetConfig {
        in_channels: STEREO_CHANNELS,
        stem_channels: 32,
        stem_kernel: 3,
        stem_stride: 2,
        blocks: vec![
            ResBlockSpec {
                channels: 32,
                stride: 1,
            },
            ResBlockSpec {
                channels: 64,
                stride: 2,
            },
            ResBlockSpec {
                channels: 128,
                stride: 2,
            },
            ResBlockSpec {
                channels: 128,
                stride: 2,
            },
        ],
    }
}

/// The foveal conv module at the sim preset (128x72 input): same layout at half width (`f_t` of 64).
pub fn resnet_sim() -> ResNetConfig {
    ResNetConfig {
        in_channels: STEREO_CHANNELS,
        stem_channels: 16,
        stem_kernel: 3,
        stem_stride: 2,
        blocks: vec![
            ResBlockSpec {
                channels: 16,
                stride: 1,
            },
            ResBlockSpec {
                channels: 32,
                stride: 2,
            },
            ResBlockSpec {
                channels: 64,
                stride: 2,
            },
            ResBlockSpec {
                channels: 64,
                stride: 2,
            },
        ],
    }
}

/// A test-size conv module (8 channels, two stages).
pub fn resnet_tiny() -> ResNetConfig {
    ResNetConfig {
        in_channels: STEREO_CHANNELS,
        stem_channels: 8,
        stem_kernel: 3,
        stem_stride: 2,
        blocks: vec![
            ResBlockSpec {
                channels: 8,
                stride: 1,
            },
            ResBlockSpec {
                channels: 8,
                stride: 2,
            },
        ],
    }
}

/// Five convolutions (3x3; the first two stride 2) ending in `keypoints` channels, for the gaze
/// predictor and the Dual-resolution ablation; `width` is the channel count of the middle layers.
pub fn keypoint_encoder(width: usize, keypoints: usize) -> KeypointEncoderConfig {
    let conv = |channels, stride| ConvSpec {
        channels,
        kernel: 3,
        stride,
    };
    KeypointEncoderConfig {
        in_channels: STEREO_CHANNELS,
        convs: vec![
            conv(width, 2),
            conv(width, 2),
            conv(2 * width, 1),
            conv(2 * width, 1),
            conv(keypoints, 1),
        ],
        initial_temperature: 1.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mono_encoder_is_refused_naming_the_field_by_its_path() {
        let mono = VisionConfig::Foveated(ResNetConfig {
            in_channels: 3,
            ..resnet_tiny()
        });
        let e = mono
            .validate("GlobalActionConfig", "vision.foveated")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("GlobalActionConfig")
                && e.contains("`vision.foveated.in_channels`")
                && e.contains("expected 6"),
            "{e}"
        );
        VisionConfig::Foveated(resnet_tiny())
            .validate("LocalActionConfig", "resnet")
            .unwrap();
    }
}
