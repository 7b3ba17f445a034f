//! burn building blocks for GC-DA (Kim, Ohmura, Kuniyoshi): the residual conv module, SpatialSoftmax,
//! the mixture density network head (paper eq. 1), Transformer encoders with learned and sinusoidal
//! position embeddings and attention rollout, the 3-layer MLP, RAdam with decoupled weight decay,
//! foveated crop, normalisation, checkpoints and FLOP counting.
//!
//! Everything runs on burn 0.22.1 (`Tensor<D>`, `Device`; backend `flex` on CPU). Parameters are
//! initialised from a seeded [`init::ParamRng`] (ChaCha8), never from burn's global RNG, so a network
//! built twice from the same config and seed is bit-identical.

pub mod attention;
pub mod check;
pub mod checkpoint;
pub mod conv;
pub mod error;
pub mod flops;
pub mod fovea;
pub mod init;
pub mod mdn;
pub mod mlp;
pub mod norm;
pub mod radam;
pub mod spatial_softmax;
#[cfg(any(test, feature = "testing"))]
pub mod testing;
pub mod transformer;

pub use burn;
pub use error::NnError;

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, NnError>;

/// The CPU device used throughout gcda (burn `flex`).
pub fn cpu_device() -> burn::tensor::Device {
    burn::tensor::Device::flex()
}
