//! The paper's MLP: fully connected layers with ReLU between them (paper: three FC layers, 200 nodes).

use crate::Result;
use crate::check::{MAX_LAYERS, MAX_WIDTH, check_shape, check_size};
use crate::init::{ParamRng, linear};
use burn::module::Module;
use burn::nn::Linear;
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

/// Largest input or output width: a trajectory head's output is `max_len` states of 20 values
/// and a fused input concatenates every token, so these exceed [`MAX_WIDTH`].
const MAX_INPUT: usize = 1 << 20;

/// Configuration of an [`Mlp`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MlpConfig {
    /// Input width.
    pub d_in: usize,
    /// Width of every hidden layer (paper: 200).
    pub d_hidden: usize,
    /// Output width.
    pub d_out: usize,
    /// Number of FC layers (paper: 3), so `n_layers - 1` hidden layers of `d_hidden` nodes.
    pub n_layers: usize,
}

impl MlpConfig {
    /// The paper's MLP (3 FC layers, 200 nodes, ReLU between) from `d_in` to `d_out`.
    pub fn paper(d_in: usize, d_out: usize) -> Self {
        Self {
            d_in,
            d_hidden: 200,
            d_out,
            n_layers: 3,
        }
    }

    /// Rejects zero widths or no layers.
    pub fn validate(&self) -> Result<()> {
        check_size("mlp.d_in", self.d_in, MAX_INPUT)?;
        check_size("mlp.d_hidden", self.d_hidden, MAX_WIDTH)?;
        check_size("mlp.d_out", self.d_out, MAX_INPUT)?;
        check_size("mlp.n_layers", self.n_layers, MAX_LAYERS)?;
        Ok(())
    }

    /// Builds the MLP.
    pub fn init(&self, rng: &mut ParamRng, device: &Device) -> Mlp {
        let mut layers = Vec::with_capacity(self.n_layers);
        for i in 0..self.n_layers {
            let d_in = if i == 0 { self.d_in } else { self.d_hidden };
            let d_out = if i + 1 == self.n_layers {
                self.d_out
            } else {
                self.d_hidden
            };
            layers.push(linear(rng, d_in, d_out, device));
        }
        Mlp {
            layers,
            d_in: self.d_in,
        }
    }

    /// Multiply-add FLOPs (2 per MAC) of one forward of `b_sz` rows.
    pub fn flops(&self, b_sz: usize) -> u64 {
        let mut total = 0;
        for i in 0..self.n_layers {
            let d_in = if i == 0 { self.d_in } else { self.d_hidden };
            let d_out = if i + 1 == self.n_layers {
                self.d_out
            } else {
                self.d_hidden
            };
            total += crate::flops::linear(b_sz, d_in, d_out);
        }
        total
    }
}

/// FC layers with ReLU between them (none after the last).
#[derive(Module, Debug)]
pub struct Mlp {
    /// The FC layers, first to last.
    pub layers: Vec<Linear>,
    /// Input width.
    pub d_in: usize,
}

impl Mlp {
    /// # Shapes
    /// - `xs`: `[b, d_in]`
    /// - returns `[b, d_out]`
    pub fn forward(&self, xs: Tensor<2>) -> Result<Tensor<2>> {
        check_shape("Mlp::forward xs", &xs.dims(), &[None, Some(self.d_in)])?;
        Ok(self.forward_unchecked(xs))
    }

    /// Forward without the shape check, for callers that checked already.
    pub fn forward_unchecked<const D: usize>(&self, xs: Tensor<D>) -> Tensor<D> {
        let n = self.layers.len();
        let mut xs = xs;
        for (i, layer) in self.layers.iter().enumerate() {
            xs = layer.forward(xs);
            if i + 1 < n {
                xs = relu(xs);
            }
        }
        xs
    }
}
