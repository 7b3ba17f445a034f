//! Convolutional feature extractors.
//!
//! - [`ResNet`]: the paper's "Conv module" (Fig. network (d)) for foveated vision: a strided stem
//!   convolution, residual blocks (He et al.; two 3x3 convolutions plus an identity or 1x1 projection
//!   shortcut), then `f_t` = the global average of the last feature map (what is in view) next to
//!   its SpatialSoftmax feature points (where it is). Paper-silent: average pooling alone keeps no
//!   location, and the local-action network, whose only input is the fovea, did not learn at all with
//!   it (GraspNeck, sim preset, lr 1e-3: validation action MSE 0.674 -> 0.674 over two epochs, the
//!   constant predictor's). No batch normalisation: the paper is silent, batches are 16
//!   and the networks run at batch 1 in the loop, where batch statistics would differ from training.
//! - [`KeypointEncoder`]: the gaze predictor's (and the Dual-resolution ablation's) five plain
//!   convolutions with ReLU followed by a [`SpatialSoftmax`] (Kim et al. 2021, Finn et al.).

use crate::check::{MAX_KERNEL, MAX_LAYERS, MAX_STRIDE, MAX_WIDTH, check_shape, check_size};
use crate::init::{ParamRng, conv_out, conv2d};
use crate::spatial_softmax::SpatialSoftmax;
use crate::{NnError, Result};
use burn::module::Module;
use burn::nn::conv::Conv2d;
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

/// One residual stage: output channels and stride of its first convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ResBlockSpec {
    /// Output channels.
    pub channels: usize,
    /// Stride of the first 3x3 convolution (and of the projection shortcut).
    pub stride: usize,
}

/// Configuration of a [`ResNet`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResNetConfig {
    /// Input channels (6: stereo RGB stacked).
    pub in_channels: usize,
    /// Channels of the stem convolution.
    pub stem_channels: usize,
    /// Kernel size of the stem convolution.
    pub stem_kernel: usize,
    /// Stride of the stem convolution.
    pub stem_stride: usize,
    /// The residual blocks, in order.
    pub blocks: Vec<ResBlockSpec>,
}

impl ResNetConfig {
    /// Channels of the last feature map.
    pub fn channels(&self) -> usize {
        self.blocks.last().map_or(self.stem_channels, |b| b.channels)
    }

    /// Width of the feature vector `f_t`: `channels` averages plus `2 * channels` feature points.
    pub fn out_dim(&self) -> usize {
        3 * self.channels()
    }

    /// Rejects zero sizes and sizes above the limits of [`crate::check`].
    pub fn validate(&self) -> Result<()> {
        check_size("resnet.in_channels", self.in_channels, MAX_WIDTH)?;
        check_size("resnet.stem_channels", self.stem_channels, MAX_WIDTH)?;
        check_size("resnet.stem_kernel", self.stem_kernel, MAX_KERNEL)?;
        check_size("resnet.stem_stride", self.stem_stride, MAX_STRIDE)?;
        if self.blocks.len() > MAX_LAYERS {
            return Err(NnError::Config {
                field: "resnet.blocks".into(),
                reason: format!("{} blocks, at most {MAX_LAYERS}", self.blocks.len()),
            });
        }
        for (i, b) in self.blocks.iter().enumerate() {
            check_size(&format!("resnet.blocks[{i}].channels"), b.channels, MAX_WIDTH)?;
            check_size(&format!("resnet.blocks[{i}].stride"), b.stride, MAX_STRIDE)?;
        }
        Ok(())
    }

    /// Builds the network.
    pub fn init(&self, rng: &mut ParamRng, device: &Device) -> ResNet {
        let stem = conv2d(
            rng,
            self.in_channels,
            self.stem_channels,
            self.stem_kernel,
            self.stem_stride,
            self.stem_kernel / 2,
            device,
        );
        let mut c_in = self.stem_channels;
        let mut blocks = Vec::with_capacity(self.blocks.len());
        for spec in &self.blocks {
            let shortcut = (c_in != spec.channels || spec.stride != 1)
                .then(|| conv2d(rng, c_in, spec.channels, 1, spec.stride, 0, device));
            blocks.push(ResBlock {
                conv_1: conv2d(rng, c_in, spec.channels, 3, spec.stride, 1, device),
                conv_2: conv2d(rng, spec.channels, spec.channels, 3, 1, 1, device),
                shortcut,
            });
            c_in = spec.channels;
        }
        ResNet {
            stem,
            blocks,
            spatial_softmax: SpatialSoftmax::new(rng, device),
            in_channels: self.in_channels,
        }
    }

    /// FLOPs (2 per MAC, convolutions only) of one forward of a `[b_sz, c, h, w]` input.
    pub fn flops(&self, b_sz: usize, h: usize, w: usize) -> u64 {
        let pad = self.stem_kernel / 2;
        let (mut h, mut w) = (
            conv_out(h, self.stem_kernel, self.stem_stride, pad),
            conv_out(w, self.stem_kernel, self.stem_stride, pad),
        );
        let mut total =
            crate::flops::conv2d(b_sz, self.in_channels, self.stem_channels, self.stem_kernel, h, w);
        let mut c_in = self.stem_channels;
        for spec in &self.blocks {
            let (ho, wo) = (conv_out(h, 3, spec.stride, 1), conv_out(w, 3, spec.stride, 1));
            total += crate::flops::conv2d(b_sz, c_in, spec.channels, 3, ho, wo);
            total += crate::flops::conv2d(b_sz, spec.channels, spec.channels, 3, ho, wo);
            if c_in != spec.channels || spec.stride != 1 {
                total += crate::flops::conv2d(b_sz, c_in, spec.channels, 1, ho, wo);
            }
            (h, w, c_in) = (ho, wo, spec.channels);
        }
        total
    }
}

/// A residual block: `relu(conv_2(relu(conv_1(x))) + shortcut(x))`.
#[derive(Module, Debug)]
pub struct ResBlock {
    /// First 3x3 convolution (carries the stride).
    pub conv_1: Conv2d,
    /// Second 3x3 convolution.
    pub conv_2: Conv2d,
    /// 1x1 projection when channels or resolution change.
    pub shortcut: Option<Conv2d>,
}

impl ResBlock {
    fn forward(&self, xs: Tensor<4>) -> Tensor<4> {
        let hs = relu(self.conv_1.forward(xs.clone()));
        let hs = self.conv_2.forward(hs);
        let skip = match &self.shortcut {
            Some(conv) => conv.forward(xs),
            None => xs,
        };
        relu(hs + skip)
    }
}

/// Residual conv module; `f_t` = global average and SpatialSoftmax points of the last map.
#[derive(Module, Debug)]
pub struct ResNet {
    /// Stem convolution.
    pub stem: Conv2d,
    /// Residual blocks.
    pub blocks: Vec<ResBlock>,
    /// Feature points of the last map.
    pub spatial_softmax: SpatialSoftmax,
    /// Expected input channels.
    pub in_channels: usize,
}

impl ResNet {
    /// The feature vector `f_t`: `[mean of each channel, (x, y) feature point of each channel]`.
    ///
    /// # Shapes
    /// - `xs`: `[b, in_channels, h, w]`
    /// - returns `[b, out_dim]` (`3 * channels`)
    pub fn forward(&self, xs: Tensor<4>) -> Result<Tensor<2>> {
        let fmap = self.forward_map(xs)?;
        let [b_sz, c, _, _] = fmap.dims();
        let mean = fmap.clone().mean_dims(&[2, 3]).reshape([b_sz, c]);
        let points = self.spatial_softmax.forward(fmap)?;
        Ok(Tensor::cat(vec![mean, points], 1))
    }

    /// The last feature map, before pooling.
    ///
    /// # Shapes
    /// - `xs`: `[b, in_channels, h, w]`
    /// - returns `[b, out_dim, h', w']`
    pub fn forward_map(&self, xs: Tensor<4>) -> Result<Tensor<4>> {
        check_shape(
            "ResNet::forward xs",
            &xs.dims(),
            &[None, Some(self.in_channels), None, None],
        )?;
        let mut xs = relu(self.stem.forward(xs));
        for block in &self.blocks {
            xs = block.forward(xs);
        }
        Ok(xs)
    }
}

/// One plain convolution of a [`KeypointEncoder`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConvSpec {
    /// Output channels.
    pub channels: usize,
    /// Square kernel size (padding `kernel / 2`).
    pub kernel: usize,
    /// Stride.
    pub stride: usize,
}

/// Configuration of a [`KeypointEncoder`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeypointEncoderConfig {
    /// Input channels.
    pub in_channels: usize,
    /// The convolutions (paper: five), each followed by ReLU except the last, whose map feeds the
    /// SpatialSoftmax.
    pub convs: Vec<ConvSpec>,
    /// The SpatialSoftmax's learned temperature at initialisation (paper-silent; Finn et al. learn
    /// it from 1, the default and the value of configs without the field). A lower start makes
    /// the softmax peakier, so the feature points move with image content from the first step:
    /// on synthetic images whose target moves only a few pixels between scenes the gaze predictor
    /// leaves its plateau at the constant predictor's error after ~1,000 steps from 0.1, and not
    /// within 3,000 from 1 (docs/benchmarks.md, "Synthetic blobs").
    #[serde(default = "one")]
    pub initial_temperature: f32,
}

fn one() -> f32 {
    1.0
}

impl KeypointEncoderConfig {
    /// Width of the output (`2 x` channels of the last convolution).
    pub fn out_dim(&self) -> usize {
        2 * self.convs.last().map_or(self.in_channels, |c| c.channels)
    }

    /// Rejects an empty or too deep stack, zero sizes and sizes above the limits of
    /// [`crate::check`].
    pub fn validate(&self) -> Result<()> {
        check_size("keypoint_encoder.in_channels", self.in_channels, MAX_WIDTH)?;
        check_size("keypoint_encoder.convs (count)", self.convs.len(), MAX_LAYERS)?;
        if !(self.initial_temperature.is_finite() && self.initial_temperature > 0.0) {
            return Err(NnError::Config {
                field: "keypoint_encoder.initial_temperature".into(),
                reason: format!("{} (expected a finite number above 0)", self.initial_temperature),
            });
        }
        for (i, c) in self.convs.iter().enumerate() {
            check_size(
                &format!("keypoint_encoder.convs[{i}].channels"),
                c.channels,
                MAX_WIDTH,
            )?;
            check_size(
                &format!("keypoint_encoder.convs[{i}].kernel"),
                c.kernel,
                MAX_KERNEL,
            )?;
            check_size(
                &format!("keypoint_encoder.convs[{i}].stride"),
                c.stride,
                MAX_STRIDE,
            )?;
        }
        Ok(())
    }

    /// Builds the encoder.
    pub fn init(&self, rng: &mut ParamRng, device: &Device) -> KeypointEncoder {
        let mut c_in = self.in_channels;
        let mut convs = Vec::with_capacity(self.convs.len());
        for spec in &self.convs {
            convs.push(conv2d(
                rng,
                c_in,
                spec.channels,
                spec.kernel,
                spec.stride,
                spec.kernel / 2,
                device,
            ));
            c_in = spec.channels;
        }
        KeypointEncoder {
            convs,
            spatial_softmax: SpatialSoftmax::with_temperature(rng, self.initial_temperature, device),
            in_channels: self.in_channels,
        }
    }

    /// FLOPs (2 per MAC, convolutions and the SpatialSoftmax expectation) of one forward.
    pub fn flops(&self, b_sz: usize, h: usize, w: usize) -> u64 {
        let (mut h, mut w, mut c_in) = (h, w, self.in_channels);
        let mut total = 0;
        for spec in &self.convs {
            h = conv_out(h, spec.kernel, spec.stride, spec.kernel / 2);
            w = conv_out(w, spec.kernel, spec.stride, spec.kernel / 2);
            total += crate::flops::conv2d(b_sz, c_in, spec.channels, spec.kernel, h, w);
            c_in = spec.channels;
        }
        total + (b_sz * c_in * h * w * 4) as u64
    }
}

/// Plain convolutions + SpatialSoftmax: image to feature-point coordinates.
#[derive(Module, Debug)]
pub struct KeypointEncoder {
    /// The convolutions.
    pub convs: Vec<Conv2d>,
    /// The SpatialSoftmax on the last map.
    pub spatial_softmax: SpatialSoftmax,
    /// Expected input channels.
    pub in_channels: usize,
}

impl KeypointEncoder {
    /// # Shapes
    /// - `xs`: `[b, in_channels, h, w]`
    /// - returns `[b, 2 * c_last]` feature-point coordinates in `[-1, 1]`
    pub fn forward(&self, xs: Tensor<4>) -> Result<Tensor<2>> {
        self.spatial_softmax.forward(self.feature_maps(xs)?)
    }

    /// The last convolution's map, before the SpatialSoftmax: what an auxiliary loss on a feature
    /// point's distribution ([`SpatialSoftmax::log_probs`]) reads. `forward(x)` equals
    /// `spatial_softmax.forward(feature_maps(x))`.
    ///
    /// # Shapes
    /// - `xs`: `[b, in_channels, h, w]`
    /// - returns `[b, c_last, h', w']`
    pub fn feature_maps(&self, xs: Tensor<4>) -> Result<Tensor<4>> {
        check_shape(
            "KeypointEncoder xs",
            &xs.dims(),
            &[None, Some(self.in_channels), None, None],
        )?;
        let n = self.convs.len();
        let mut xs = xs;
        for (i, conv) in self.convs.iter().enumerate() {
            xs = conv.forward(xs);
            if i + 1 < n {
                xs = relu(xs);
            }
        }
        Ok(xs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn encoder(t: f32) -> KeypointEncoderConfig {
        KeypointEncoderConfig {
            in_channels: 6,
            convs: vec![ConvSpec {
                channels: 4,
                kernel: 3,
                stride: 1,
            }],
            initial_temperature: t,
        }
    }

    #[test]
    fn the_initial_temperature_must_be_a_positive_number_and_defaults_to_one() {
        assert!(encoder(0.1).validate().is_ok());
        for bad in [0.0, -1.0, f32::NAN, f32::INFINITY] {
            let e = encoder(bad).validate().unwrap_err().to_string();
            assert!(e.contains("initial_temperature"), "{e}");
        }
        let legacy: KeypointEncoderConfig = serde_json::from_str(
            r#"{"in_channels": 6, "convs": [{"channels": 4, "kernel": 3, "stride": 1}]}"#,
        )
        .unwrap();
        assert_eq!(legacy.initial_temperature, 1.0);
        let net = encoder(0.1).init(&mut ParamRng::new(0), &crate::cpu_device());
        let t = crate::check::to_vec("t", net.spatial_softmax.log_temperature.val()).unwrap()[0];
        assert!((t - 0.1f32.ln()).abs() < 1e-6, "{t}");
    }
}
