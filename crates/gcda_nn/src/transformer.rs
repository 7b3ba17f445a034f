//! A Transformer encoder (Vaswani et al.) that returns its attention weights, plus the two position
//! embeddings of the paper: a learned one for fixed-length token inputs ("a learned position
//! embedding that passes a linear projection": every scalar is linearly projected to a token and a
//! learned per-position vector is added, [`ScalarTokenizer`]) and the sinusoidal one for
//! variable-length trajectories ([`sinusoidal_embedding`]).
//!
//! Written here rather than using `burn::nn::transformer::TransformerEncoder` because that one does
//! not expose the attention weights that the paper's attention-rollout analysis needs.
//! Post-norm layers (PyTorch's `nn.TransformerEncoderLayer` default), ReLU feed-forward, no dropout
//! (the paper is silent; no dropout keeps the forward deterministic and the batch-1 loop cheap).

use crate::check::{MAX_LAYERS, MAX_WIDTH, check_shape, check_size};
use crate::init::{ParamRng, linear};
use crate::{NnError, Result};
use burn::module::{Module, Param};
use burn::nn::{LayerNorm, LayerNormConfig, Linear};
use burn::tensor::activation::{relu, softmax};
use burn::tensor::{Bool, Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

/// Configuration of a [`TransformerEncoder`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransformerConfig {
    /// Token width.
    pub d_model: usize,
    /// Attention heads (`d_model % n_heads == 0`).
    pub n_heads: usize,
    /// Encoder layers.
    pub n_layers: usize,
    /// Hidden width of the feed-forward block.
    pub d_ff: usize,
}

impl TransformerConfig {
    /// Rejects zero sizes and a `d_model` not divisible by `n_heads`.
    pub fn validate(&self) -> Result<()> {
        check_size("transformer.d_model", self.d_model, MAX_WIDTH)?;
        check_size("transformer.n_heads", self.n_heads, MAX_WIDTH)?;
        check_size("transformer.n_layers", self.n_layers, MAX_LAYERS)?;
        check_size("transformer.d_ff", self.d_ff, MAX_WIDTH)?;
        if !self.d_model.is_multiple_of(self.n_heads) {
            return Err(NnError::Config {
                field: "transformer.n_heads".into(),
                reason: format!(
                    "d_model {} is not divisible by n_heads {}",
                    self.d_model, self.n_heads
                ),
            });
        }
        Ok(())
    }

    /// Builds the encoder.
    pub fn init(&self, rng: &mut ParamRng, device: &Device) -> TransformerEncoder {
        let layers = (0..self.n_layers)
            .map(|_| EncoderLayer {
                attention: MultiHeadAttention {
                    query: linear(rng, self.d_model, self.d_model, device),
                    key: linear(rng, self.d_model, self.d_model, device),
                    value: linear(rng, self.d_model, self.d_model, device),
                    output: linear(rng, self.d_model, self.d_model, device),
                    n_heads: self.n_heads,
                },
                norm_1: LayerNormConfig::new(self.d_model).init(device),
                ff_1: linear(rng, self.d_model, self.d_ff, device),
                ff_2: linear(rng, self.d_ff, self.d_model, device),
                norm_2: LayerNormConfig::new(self.d_model).init(device),
            })
            .collect();
        TransformerEncoder {
            layers,
            d_model: self.d_model,
        }
    }

    /// FLOPs of one forward over `b_sz` sequences of `seq_len` tokens.
    pub fn flops(&self, b_sz: usize, seq_len: usize) -> u64 {
        self.n_layers as u64 * crate::flops::encoder_layer(b_sz, seq_len, self.d_model, self.d_ff)
    }
}

/// Multi-head scaled dot-product self-attention.
#[derive(Module, Debug)]
pub struct MultiHeadAttention {
    /// Query projection.
    pub query: Linear,
    /// Key projection.
    pub key: Linear,
    /// Value projection.
    pub value: Linear,
    /// Output projection.
    pub output: Linear,
    /// Number of heads.
    pub n_heads: usize,
}

impl MultiHeadAttention {
    /// Returns the context `[b, s, d]` and the attention weights `[b, heads, s, s]` (rows: queries).
    fn forward(&self, xs: Tensor<3>, pad_mask: Option<&Tensor<2, Bool>>) -> (Tensor<3>, Tensor<4>) {
        let [b_sz, seq_len, d_model] = xs.dims();
        let d_head = d_model / self.n_heads;
        let split = |t: Tensor<3>| t.reshape([b_sz, seq_len, self.n_heads, d_head]).swap_dims(1, 2);
        let q = split(self.query.forward(xs.clone()));
        let k = split(self.key.forward(xs.clone()));
        let v = split(self.value.forward(xs));
        let mut scores = q.matmul(k.transpose()) / (d_head as f32).sqrt(); // [b, h, s, s]
        if let Some(mask) = pad_mask {
            scores = scores.mask_fill(mask.clone().reshape([b_sz, 1, 1, seq_len]), -1.0e9);
        }
        let weights = softmax(scores, 3);
        let context = weights
            .clone()
            .matmul(v)
            .swap_dims(1, 2)
            .reshape([b_sz, seq_len, d_model]);
        (self.output.forward(context), weights)
    }
}

/// One post-norm encoder layer.
#[derive(Module, Debug)]
pub struct EncoderLayer {
    /// Self-attention.
    pub attention: MultiHeadAttention,
    /// Norm after attention + residual.
    pub norm_1: LayerNorm,
    /// Feed-forward input layer.
    pub ff_1: Linear,
    /// Feed-forward output layer.
    pub ff_2: Linear,
    /// Norm after feed-forward + residual.
    pub norm_2: LayerNorm,
}

impl EncoderLayer {
    fn forward(&self, xs: Tensor<3>, pad_mask: Option<&Tensor<2, Bool>>) -> (Tensor<3>, Tensor<4>) {
        let (ctx, weights) = self.attention.forward(xs.clone(), pad_mask);
        let xs = self.norm_1.forward(xs + ctx);
        let ff = self.ff_2.forward(relu(self.ff_1.forward(xs.clone())));
        (self.norm_2.forward(xs + ff), weights)
    }
}

/// The output of a [`TransformerEncoder`].
#[derive(Debug, Clone)]
pub struct EncoderOutput {
    /// `[b, s, d_model]`.
    pub hidden: Tensor<3>,
    /// One `[b, heads, s, s]` tensor per layer, first layer first; rows are queries, rows sum to 1.
    pub attention: Vec<Tensor<4>>,
}

/// A stack of encoder layers.
#[derive(Module, Debug)]
pub struct TransformerEncoder {
    /// The layers.
    pub layers: Vec<EncoderLayer>,
    /// Token width.
    pub d_model: usize,
}

impl TransformerEncoder {
    /// # Shapes
    /// - `xs`: `[b, s, d_model]` (position embeddings already added)
    /// - `pad_mask`: `[b, s]`, `true` at padded positions (keys that must not be attended to)
    /// - returns hidden `[b, s, d_model]` and per-layer attention `[b, heads, s, s]`
    pub fn forward(&self, xs: Tensor<3>, pad_mask: Option<&Tensor<2, Bool>>) -> Result<EncoderOutput> {
        let [b_sz, seq_len, _] = xs.dims();
        check_shape(
            "TransformerEncoder::forward xs",
            &xs.dims(),
            &[None, None, Some(self.d_model)],
        )?;
        if let Some(mask) = pad_mask {
            check_shape(
                "TransformerEncoder::forward pad_mask",
                &mask.dims(),
                &[Some(b_sz), Some(seq_len)],
            )?;
        }
        let mut xs = xs;
        let mut attention = Vec::with_capacity(self.layers.len());
        for layer in &self.layers {
            let (next, weights) = layer.forward(xs, pad_mask);
            xs = next;
            attention.push(weights);
        }
        Ok(EncoderOutput {
            hidden: xs,
            attention,
        })
    }
}

/// Turns `n_tokens` scalars into tokens: `token_i = x_i * w + b + p_i` (a shared linear projection
/// `1 -> d_model` plus a learned position embedding `p_i`).
#[derive(Module, Debug)]
pub struct ScalarTokenizer {
    /// Projection of one scalar to a token (`[1, d_model]` weight).
    pub projection: Linear,
    /// Learned position embedding, `[n_tokens, d_model]`.
    pub position: Param<Tensor<2>>,
    /// Number of scalars.
    pub n_tokens: usize,
}

impl ScalarTokenizer {
    /// A tokenizer for `n_tokens` scalars; position embeddings from `N(0, 0.02^2)`.
    pub fn new(rng: &mut ParamRng, n_tokens: usize, d_model: usize, device: &Device) -> Self {
        Self {
            projection: linear(rng, 1, d_model, device),
            position: Param::from_tensor(rng.normal_tensor([n_tokens, d_model], 0.02, device)),
            n_tokens,
        }
    }

    /// # Shapes
    /// - `xs`: `[b, n_tokens]`
    /// - returns `[b, n_tokens, d_model]`
    pub fn forward(&self, xs: Tensor<2>) -> Result<Tensor<3>> {
        let [b_sz, n] = xs.dims();
        check_shape(
            "ScalarTokenizer::forward xs",
            &[b_sz, n],
            &[None, Some(self.n_tokens)],
        )?;
        let tokens = self.projection.forward(xs.reshape([b_sz, n, 1]));
        Ok(tokens + self.position.val().unsqueeze_dim(0))
    }
}

/// The sinusoidal position embedding of Vaswani et al.: `PE[p, 2i] = sin(p / 10000^(2i/d))`,
/// `PE[p, 2i+1] = cos(..)`.
///
/// # Shapes
/// - returns `[seq_len, d_model]`
pub fn sinusoidal_embedding(seq_len: usize, d_model: usize, device: &Device) -> Tensor<2> {
    let mut data = vec![0.0f32; seq_len * d_model];
    for p in 0..seq_len {
        for i in 0..d_model {
            let exponent = (2 * (i / 2)) as f32 / d_model as f32;
            let angle = p as f32 / 10_000f32.powf(exponent);
            data[p * d_model + i] = if i % 2 == 0 { angle.sin() } else { angle.cos() };
        }
    }
    Tensor::from_data(TensorData::new(data, [seq_len, d_model]), device)
}

/// A padding mask `[b, seq_len]`: `true` at positions `>= lengths[i]`.
pub fn padding_mask(lengths: &[usize], seq_len: usize, device: &Device) -> Tensor<2, Bool> {
    let data: Vec<bool> = lengths
        .iter()
        .flat_map(|&len| (0..seq_len).map(move |p| p >= len))
        .collect();
    Tensor::from_data(TensorData::new(data, [lengths.len(), seq_len]), device)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::to_vec;

    #[test]
    fn attention_rows_sum_to_one_and_padding_gets_none() {
        let device = crate::cpu_device();
        let mut rng = ParamRng::new(3);
        let cfg = TransformerConfig {
            d_model: 8,
            n_heads: 2,
            n_layers: 2,
            d_ff: 16,
        };
        let enc = cfg.init(&mut rng, &device);
        let xs = rng.normal_tensor([2, 5, 8], 1.0, &device);
        let mask = padding_mask(&[5, 3], 5, &device);
        let out = enc.forward(xs.clone(), Some(&mask)).unwrap();
        assert_eq!(out.attention.len(), 2);
        let w = to_vec("w", out.attention[1].clone()).unwrap(); // [2, 2, 5, 5]
        for row in w.chunks(5) {
            assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-4);
        }
        // second sequence: keys 3 and 4 are padded.
        for row in w[50..].chunks(5) {
            assert!(row[3] < 1e-6 && row[4] < 1e-6, "{row:?}");
        }
        // Padded tokens do not change the valid outputs.
        let xs2 = xs.clone().slice([1..2, 0..3, 0..8]);
        let out2 = enc.forward(xs2, None).unwrap();
        let a = to_vec("a", out.hidden.slice([1..2, 0..3, 0..8])).unwrap();
        let b = to_vec("b", out2.hidden).unwrap();
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-4);
        }
        assert!(enc.forward(Tensor::zeros([1, 2, 7], &device), None).is_err());
    }

    #[test]
    fn sinusoid_values() {
        let pe = to_vec("pe", sinusoidal_embedding(3, 4, &crate::cpu_device())).unwrap();
        assert_eq!(&pe[0..4], &[0.0, 1.0, 0.0, 1.0]);
        assert!((pe[4] - 1f32.sin()).abs() < 1e-6);
        assert!((pe[6] - (1.0f32 / 100.0).sin()).abs() < 1e-6);
    }

    #[test]
    fn heads_must_divide_width() {
        assert!(
            TransformerConfig {
                d_model: 10,
                n_heads: 3,
                n_layers: 1,
                d_ff: 4
            }
            .validate()
            .is_err()
        );
    }
}
