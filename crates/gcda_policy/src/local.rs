//! Local-action network (paper "Local-action network"): the foveated image `o_t` -> residual conv
//! module -> `f_t` -> MLP -> relative goal `s_T - s_t` (20) -> Goal Transformer (plus the right
//! wrist's force/torque as 6 more tokens for the Peel* subtasks) -> flattened, concatenated with
//! `f_t` -> MLP -> 14-d reactive action. Both the relative goal and the action are outputs and both
//! are trained.
//!
//! Ablations: `goal_conditioned = false` (NoGC(Local), NoGC(Both), Reactive-NoGC) drops the goal
//! head and the goal tokens; the Transformer then sees only the force/torque tokens, or is absent.
//! The predicted goal feeds the Goal Transformer with its gradient (end-to-end; the paper is silent).

use crate::common::{MlpWidth, OptimConfig, check_image, resnet_paper, resnet_sim, resnet_tiny};
use crate::error::{PolicyError, Result};
use crate::{ACTION_DIM, FT_DIM, STATE_DIM};
use burn::module::Module;
use burn::tensor::{Device, Tensor};
use gcda_nn::check::check_shape;
use gcda_nn::conv::{ResNet, ResNetConfig};
use gcda_nn::init::ParamRng;
use gcda_nn::mlp::Mlp;
use gcda_nn::transformer::{ScalarTokenizer, TransformerConfig, TransformerEncoder};
use gcda_types::VisionPreset;
use serde::{Deserialize, Serialize};

/// Configuration of a [`LocalActionNet`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LocalActionConfig {
    /// Foveated image `[w, h]` per eye.
    pub fovea_wh: [usize; 2],
    /// The residual conv module.
    pub resnet: ResNetConfig,
    /// Predict the relative goal and condition the action on it (GC-DA: true).
    pub goal_conditioned: bool,
    /// Feed the right wrist's force/torque to the Goal Transformer (Peel* subtasks).
    pub force_torque: bool,
    /// Goal Transformer (tokens: 20 relative-goal scalars, then 6 force/torque scalars).
    pub transformer: TransformerConfig,
    /// The goal MLP and the action MLP (paper: 3 FC layers of 200).
    pub mlp: MlpWidth,
    /// Optimiser settings (paper: lr 1e-5).
    pub optim: OptimConfig,
    /// Parameter-initialisation seed.
    pub seed: u64,
}

impl LocalActionConfig {
    /// Paper preset: 320x180 fovea; Goal Transformer d_model 64, 4 heads, 2 layers, feed-forward
    /// 256 (paper-silent; the 26-token sequence is short, so width matters more than depth).
    pub fn paper() -> Self {
        Self {
            fovea_wh: [
                VisionPreset::PAPER.fovea.width as usize,
                VisionPreset::PAPER.fovea.height as usize,
            ],
            resnet: resnet_paper(),
            goal_conditioned: true,
            force_torque: false,
            transformer: TransformerConfig {
                d_model: 64,
                n_heads: 4,
                n_layers: 2,
                d_ff: 256,
            },
            mlp: MlpWidth::PAPER,
            optim: OptimConfig::action(),
            seed: 0,
        }
    }

    /// Sim preset: 128x72 fovea, half-width conv module, Goal Transformer d_model 32, 2 heads,
    /// 2 layers, feed-forward 128.
    pub fn sim() -> Self {
        Self {
            fovea_wh: [
                VisionPreset::SIM.fovea.width as usize,
                VisionPreset::SIM.fovea.height as usize,
            ],
            resnet: resnet_sim(),
            transformer: TransformerConfig {
                d_model: 32,
                n_heads: 2,
                n_layers: 2,
                d_ff: 128,
            },
            ..Self::paper()
        }
    }

    /// Test size: 32x18 fovea, tiny conv module and Transformer, MLP width 32.
    pub fn tiny() -> Self {
        Self {
            fovea_wh: [32, 18],
            resnet: resnet_tiny(),
            transformer: TransformerConfig {
                d_model: 8,
                n_heads: 2,
                n_layers: 1,
                d_ff: 16,
            },
            mlp: MlpWidth {
                d_hidden: 32,
                n_layers: 3,
            },
            ..Self::paper()
        }
    }

    /// With the force/torque tokens (Peel* subtasks).
    pub fn with_force_torque(mut self, on: bool) -> Self {
        self.force_torque = on;
        self
    }

    /// With or without goal conditioning.
    pub fn with_goal_conditioning(mut self, on: bool) -> Self {
        self.goal_conditioned = on;
        self
    }

    fn n_tokens(&self) -> usize {
        (if self.goal_conditioned { STATE_DIM } else { 0 }) + if self.force_torque { FT_DIM } else { 0 }
    }

    /// Rejects inconsistent values.
    pub fn validate(&self) -> Result<()> {
        crate::common::VisionConfig::Foveated(self.resnet.clone()).validate("LocalActionConfig", "resnet")?;
        crate::common::check_image_wh("LocalActionConfig", "fovea_wh", self.fovea_wh)?;
        if self.n_tokens() > 0 {
            self.transformer.validate()?;
        }
        self.mlp.config(1, 1).validate()?;
        Ok(())
    }

    /// Builds the network from `seed`.
    pub fn init(&self, device: &Device) -> Result<LocalActionNet> {
        self.validate()?;
        let mut rng = ParamRng::new(self.seed);
        let resnet = self.resnet.init(&mut rng, device);
        let f_dim = self.resnet.out_dim();
        let goal_mlp = self
            .goal_conditioned
            .then(|| self.mlp.config(f_dim, STATE_DIM).init(&mut rng, device));
        let n_tokens = self.n_tokens();
        let d = self.transformer.d_model;
        let (tokenizer, transformer) = if n_tokens > 0 {
            (
                Some(ScalarTokenizer::new(&mut rng, n_tokens, d, device)),
                Some(self.transformer.init(&mut rng, device)),
            )
        } else {
            (None, None)
        };
        let action_mlp = self
            .mlp
            .config(f_dim + n_tokens * d, ACTION_DIM)
            .init(&mut rng, device);
        Ok(LocalActionNet {
            resnet,
            goal_mlp,
            tokenizer,
            goal_transformer: transformer,
            action_mlp,
            fovea_wh: self.fovea_wh,
            force_torque: self.force_torque,
        })
    }

    /// FLOPs of one forward of `b_sz` foveae.
    pub fn flops(&self, b_sz: usize) -> u64 {
        let f_dim = self.resnet.out_dim();
        let n = self.n_tokens();
        let d = self.transformer.d_model;
        let mut total = self.resnet.flops(b_sz, self.fovea_wh[1], self.fovea_wh[0]);
        if self.goal_conditioned {
            total += self.mlp.config(f_dim, STATE_DIM).flops(b_sz);
        }
        if n > 0 {
            total += gcda_nn::flops::linear(b_sz * n, 1, d) + self.transformer.flops(b_sz, n);
        }
        total + self.mlp.config(f_dim + n * d, ACTION_DIM).flops(b_sz)
    }
}

/// Outputs of a [`LocalActionNet`] forward.
#[derive(Debug, Clone)]
pub struct LocalOutput {
    /// `[b, 20]` normalised relative goal `s_T - s_t` (absent without goal conditioning).
    pub relative_goal: Option<Tensor<2>>,
    /// `[b, 14]` normalised action `a_t`.
    pub action: Tensor<2>,
    /// Goal Transformer attention, per layer `[b, heads, n_tokens, n_tokens]`.
    pub attention: Vec<Tensor<4>>,
}

/// The reactive local-action network `π_local`.
#[derive(Module, Debug)]
pub struct LocalActionNet {
    /// Residual conv module.
    pub resnet: ResNet,
    /// `f_t -> s_T - s_t`.
    pub goal_mlp: Option<Mlp>,
    /// Scalars -> tokens with learned positions.
    pub tokenizer: Option<ScalarTokenizer>,
    /// Goal Transformer.
    pub goal_transformer: Option<TransformerEncoder>,
    /// `[f_t, tokens] -> a_t`.
    pub action_mlp: Mlp,
    /// Fovea `[w, h]`.
    pub fovea_wh: [usize; 2],
    /// Whether force/torque tokens are expected.
    pub force_torque: bool,
}

impl LocalActionNet {
    /// # Shapes
    /// - `fovea`: `[b, 6, h, w]` normalised foveated stereo image
    /// - `force_torque`: `[b, 6]` normalised right-wrist F/T, required iff the config says so
    /// - returns [`LocalOutput`]
    pub fn forward(&self, fovea: Tensor<4>, force_torque: Option<Tensor<2>>) -> Result<LocalOutput> {
        let b_sz = check_image("LocalActionNet::forward fovea", &fovea, self.fovea_wh)?;
        let ft = match (self.force_torque, force_torque) {
            (true, Some(ft)) => {
                check_shape(
                    "LocalActionNet::forward force_torque",
                    &ft.dims(),
                    &[Some(b_sz), Some(FT_DIM)],
                )?;
                Some(ft)
            }
            (false, None) => None,
            (true, None) => {
                return Err(PolicyError::Input {
                    network: "LocalActionNet",
                    reason: "force_torque is required (config.force_torque = true)".into(),
                });
            }
            (false, Some(_)) => {
                return Err(PolicyError::Input {
                    network: "LocalActionNet",
                    reason: "force_torque given but config.force_torque = false".into(),
                });
            }
        };
        let f_t = self.resnet.forward(fovea)?; // [b, f]
        let relative_goal = match &self.goal_mlp {
            Some(mlp) => Some(mlp.forward(f_t.clone())?),
            None => None,
        };
        let mut scalars: Vec<Tensor<2>> = relative_goal.iter().cloned().collect();
        scalars.extend(ft);
        let mut attention = vec![];
        let mut feats = vec![f_t];
        if let (Some(tok), Some(enc)) = (&self.tokenizer, &self.goal_transformer) {
            let tokens = tok.forward(Tensor::cat(scalars, 1))?; // [b, n, d]
            let out = enc.forward(tokens, None)?;
            let [_, n, d] = out.hidden.dims();
            feats.push(out.hidden.reshape([b_sz, n * d]));
            attention = out.attention;
        }
        let action = self.action_mlp.forward(Tensor::cat(feats, 1))?;
        Ok(LocalOutput {
            relative_goal,
            action,
            attention,
        })
    }
}
