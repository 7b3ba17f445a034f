//! Global-action network (paper "Global-action network"), trajectory-based:
//!
//! 1. `o_t` -> residual conv module -> `f_t`; the state `s_t` (20) and gaze `g_t` (4) as 24 scalar
//!    tokens with learned positions -> State Transformer; `e_t` = linear projection of
//!    `[f_t, flattened State Transformer output]`.
//! 2. `e_t` -> MLP -> goal state `s_T` (20) and remaining length `T - t` (normalised by `max_len`).
//! 3. `s_T` -> 20 tokens -> Goal Transformer -> flattened -> linear -> the last embedding.
//! 4. `[e_t, T-t-1 zero embeddings, goal embedding]` + sinusoidal positions -> Trajectory
//!    Transformer (padding-masked: rows of a batch have different lengths) -> linear ->
//!    `s_{t+1} .. s_{T-1}`.
//!
//! In training the ground-truth length lays the sequence out (teacher forcing of the length); at
//! inference the predicted one does (rounded, clamped to `1..=max_len`).
//!
//! Ablation switches (same code):
//! - `goal_conditioned = false` (NoGC(Global), NoGC(Both)): no goal head and no goal embedding; the
//!   MLP predicts only the length and the sequence `[e_t, T-t zero embeddings]` yields
//!   `s_{t+1} .. s_T` (the last state stands in for the goal).
//! - `output = Reactive` (Reactive, Reactive-NoGC): the 14-d action `a_t` from the tokens
//!   `[s_T (20, if goal-conditioned), f_t (one token per feature), s_t (20), g_t (4)]` through a
//!   Transformer whose flattened output passes an MLP (appendix "Attention computation": "the
//!   Transformer output embeddings of the reactive global-action network are flattened and passed
//!   to an MLP"); `s_T` is still predicted from `e_t` when goal-conditioned.
//! - `use_state = use_gaze = false` (Traj, for the local action): foveated vision only.
//! - `vision = Global(..)` (Dual-resolution): the global image through 5 conv + SpatialSoftmax.

use crate::common::{
    MlpWidth, OptimConfig, Vision, VisionConfig, check_image, keypoint_encoder, resnet_paper, resnet_sim,
    resnet_tiny,
};
use crate::error::{PolicyError, Result};
use crate::{ACTION_DIM, GAZE_DIM, STATE_DIM};
use burn::module::Module;
use burn::nn::Linear;
use burn::tensor::{Device, Tensor, TensorData};
use gcda_nn::check::{check_shape, to_vec};
use gcda_nn::init::{ParamRng, linear};
use gcda_nn::mlp::Mlp;
use gcda_nn::transformer::{
    ScalarTokenizer, TransformerConfig, TransformerEncoder, padding_mask, sinusoidal_embedding,
};
use gcda_types::VisionPreset;
use serde::{Deserialize, Serialize};

/// What the global-action network outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GlobalOutputKind {
    /// A trajectory of future states (GC-DA).
    Trajectory,
    /// One reactive 14-d action (Reactive ablations (e), (f)).
    Reactive,
}

/// Longest trajectory a config may ask for: 2,000 steps at 5 Hz (400 s), 20x the paper preset's.
pub const MAX_TRAJECTORY_LEN: usize = 2000;

/// Configuration of a [`GlobalActionNet`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GlobalActionConfig {
    /// Image `[w, h]` per eye (fovea, or the global image for Dual-resolution).
    pub image_wh: [usize; 2],
    /// The vision branch.
    pub vision: VisionConfig,
    /// Feed the state `s_t` (false only for the Traj ablation's local action).
    pub use_state: bool,
    /// Feed the gaze `g_t` (false only for the Traj ablation's local action).
    pub use_gaze: bool,
    /// Predict and condition on the goal state `s_T`.
    pub goal_conditioned: bool,
    /// Trajectory or reactive output.
    pub output: GlobalOutputKind,
    /// Width of `e_t` and of the Trajectory Transformer.
    pub d_model: usize,
    /// State Transformer (over the 24 state and gaze scalars).
    pub state_transformer: TransformerConfig,
    /// Goal Transformer (over the 20 goal scalars).
    pub goal_transformer: TransformerConfig,
    /// Trajectory Transformer (its `d_model` must equal `d_model`).
    pub trajectory_transformer: TransformerConfig,
    /// Token Transformer of the reactive output.
    pub reactive_transformer: TransformerConfig,
    /// The MLPs (paper: 3 FC layers of 200).
    pub mlp: MlpWidth,
    /// Longest remaining length `T - t` (steps at 5 Hz) the trajectory can have.
    pub max_len: usize,
    /// Optimiser settings (paper: lr 1e-5).
    pub optim: OptimConfig,
    /// Parameter-initialisation seed.
    pub seed: u64,
}

impl GlobalActionConfig {
    /// The image this network reads: the global image for Dual-resolution's global vision, else
    /// the fovea.
    pub fn image_input(&self) -> crate::bundle::ImageInput {
        match self.vision {
            VisionConfig::Global(_) => crate::bundle::ImageInput::Global,
            VisionConfig::Foveated(_) => crate::bundle::ImageInput::Fovea,
        }
    }

    /// Paper preset: 320x180 fovea; `e_t` and the Trajectory Transformer d_model 128, 4 heads,
    /// 2 layers; State and Goal Transformers d_model 32, 2 heads, 2 layers; `max_len` 100 steps
    /// (20 s at 5 Hz, longer than any global segment of Table I). Widths are paper-silent.
    pub fn paper() -> Self {
        Self {
            image_wh: [
                VisionPreset::PAPER.fovea.width as usize,
                VisionPreset::PAPER.fovea.height as usize,
            ],
            vision: VisionConfig::Foveated(resnet_paper()),
            use_state: true,
            use_gaze: true,
            goal_conditioned: true,
            output: GlobalOutputKind::Trajectory,
            d_model: 128,
            state_transformer: TransformerConfig {
                d_model: 32,
                n_heads: 2,
                n_layers: 2,
                d_ff: 128,
            },
            goal_transformer: TransformerConfig {
                d_model: 32,
                n_heads: 2,
                n_layers: 2,
                d_ff: 128,
            },
            trajectory_transformer: TransformerConfig {
                d_model: 128,
                n_heads: 4,
                n_layers: 2,
                d_ff: 256,
            },
            reactive_transformer: TransformerConfig {
                d_model: 32,
                n_heads: 2,
                n_layers: 2,
                d_ff: 128,
            },
            mlp: MlpWidth::PAPER,
            max_len: 100,
            optim: OptimConfig::action(),
            seed: 0,
        }
    }

    /// Sim preset: 128x72 fovea, half-width conv module, `e_t`/Trajectory Transformer d_model 64
    /// (4 heads, 2 layers), State/Goal/reactive Transformers d_model 16 (2 heads, 1 layer),
    /// `max_len` 64 (12.8 s).
    pub fn sim() -> Self {
        let small = TransformerConfig {
            d_model: 16,
            n_heads: 2,
            n_layers: 1,
            d_ff: 64,
        };
        Self {
            image_wh: [
                VisionPreset::SIM.fovea.width as usize,
                VisionPreset::SIM.fovea.height as usize,
            ],
            vision: VisionConfig::Foveated(resnet_sim()),
            d_model: 64,
            state_transformer: small.clone(),
            goal_transformer: small.clone(),
            trajectory_transformer: TransformerConfig {
                d_model: 64,
                n_heads: 4,
                n_layers: 2,
                d_ff: 128,
            },
            reactive_transformer: small,
            max_len: 64,
            ..Self::paper()
        }
    }

    /// Test size: 32x18 images, width-8 Transformers, `max_len` 6.
    pub fn tiny() -> Self {
        let t = TransformerConfig {
            d_model: 8,
            n_heads: 2,
            n_layers: 1,
            d_ff: 16,
        };
        Self {
            image_wh: [32, 18],
            vision: VisionConfig::Foveated(resnet_tiny()),
            d_model: 8,
            state_transformer: t.clone(),
            goal_transformer: t.clone(),
            trajectory_transformer: t.clone(),
            reactive_transformer: t,
            mlp: MlpWidth {
                d_hidden: 32,
                n_layers: 3,
            },
            max_len: 6,
            ..Self::paper()
        }
    }

    /// The Dual-resolution variant (h) of `self`: the global image `global_wh` through 5 conv +
    /// SpatialSoftmax (`width` channels, `keypoints` feature points).
    pub fn with_global_vision(mut self, global_wh: [usize; 2], width: usize, keypoints: usize) -> Self {
        self.image_wh = global_wh;
        self.vision = VisionConfig::Global(keypoint_encoder(width, keypoints));
        self
    }

    fn n_state_tokens(&self) -> usize {
        (if self.use_state { STATE_DIM } else { 0 }) + if self.use_gaze { GAZE_DIM } else { 0 }
    }

    fn needs_e_t(&self) -> bool {
        self.output == GlobalOutputKind::Trajectory || self.goal_conditioned
    }

    fn n_reactive_tokens(&self) -> usize {
        (if self.goal_conditioned { STATE_DIM } else { 0 }) + self.vision.out_dim() + self.n_state_tokens()
    }

    fn head_dim(&self) -> usize {
        match self.output {
            GlobalOutputKind::Trajectory => (if self.goal_conditioned { STATE_DIM } else { 0 }) + 1,
            GlobalOutputKind::Reactive => STATE_DIM,
        }
    }

    /// Rejects inconsistent values.
    pub fn validate(&self) -> Result<()> {
        let at = match self.vision {
            crate::common::VisionConfig::Foveated(_) => "vision.foveated",
            crate::common::VisionConfig::Global(_) => "vision.global",
        };
        self.vision.validate("GlobalActionConfig", at)?;
        let bad = |field: &str, reason: String| {
            Err(PolicyError::Config {
                network: "GlobalActionConfig",
                field: field.into(),
                reason,
            })
        };
        crate::common::check_image_wh("GlobalActionConfig", "image_wh", self.image_wh)?;
        crate::common::check_count(
            "GlobalActionConfig",
            "d_model",
            self.d_model,
            gcda_nn::check::MAX_WIDTH,
        )?;
        crate::common::check_count("GlobalActionConfig", "max_len", self.max_len, MAX_TRAJECTORY_LEN)?;
        if self.trajectory_transformer.d_model != self.d_model {
            return bad(
                "trajectory_transformer.d_model",
                format!(
                    "{} != d_model {}",
                    self.trajectory_transformer.d_model, self.d_model
                ),
            );
        }
        for (at, t) in [
            ("state_transformer", &self.state_transformer),
            ("goal_transformer", &self.goal_transformer),
            ("trajectory_transformer", &self.trajectory_transformer),
            ("reactive_transformer", &self.reactive_transformer),
        ] {
            t.validate().map_err(|e| e.within(at))?;
        }
        self.mlp.config(1, 1).validate()?;
        Ok(())
    }

    /// Builds the network from `seed`.
    pub fn init(&self, device: &Device) -> Result<GlobalActionNet> {
        self.validate()?;
        let mut rng = ParamRng::new(self.seed);
        let vision = self.vision.init(&mut rng, device);
        let f_dim = self.vision.out_dim();
        let n_state = self.n_state_tokens();
        let ds = self.state_transformer.d_model;
        let (mut state_tokenizer, mut state_transformer, mut fuse, mut head) = (None, None, None, None);
        if self.needs_e_t() {
            if n_state > 0 {
                state_tokenizer = Some(ScalarTokenizer::new(&mut rng, n_state, ds, device));
                state_transformer = Some(self.state_transformer.init(&mut rng, device));
            }
            fuse = Some(linear(&mut rng, f_dim + n_state * ds, self.d_model, device));
            head = Some(
                self.mlp
                    .config(self.d_model, self.head_dim())
                    .init(&mut rng, device),
            );
        }
        let (
            mut goal_tokenizer,
            mut goal_transformer,
            mut goal_projection,
            mut trajectory_transformer,
            mut state_out,
        ) = (None, None, None, None, None);
        let (mut reactive_tokenizer, mut reactive_transformer, mut action_mlp) = (None, None, None);
        match self.output {
            GlobalOutputKind::Trajectory => {
                if self.goal_conditioned {
                    let dg = self.goal_transformer.d_model;
                    goal_tokenizer = Some(ScalarTokenizer::new(&mut rng, STATE_DIM, dg, device));
                    goal_transformer = Some(self.goal_transformer.init(&mut rng, device));
                    goal_projection = Some(linear(&mut rng, STATE_DIM * dg, self.d_model, device));
                }
                trajectory_transformer = Some(self.trajectory_transformer.init(&mut rng, device));
                state_out = Some(linear(&mut rng, self.d_model, STATE_DIM, device));
            }
            GlobalOutputKind::Reactive => {
                let n = self.n_reactive_tokens();
                let dr = self.reactive_transformer.d_model;
                reactive_tokenizer = Some(ScalarTokenizer::new(&mut rng, n, dr, device));
                reactive_transformer = Some(self.reactive_transformer.init(&mut rng, device));
                action_mlp = Some(self.mlp.config(n * dr, ACTION_DIM).init(&mut rng, device));
            }
        }
        Ok(GlobalActionNet {
            vision,
            state_tokenizer,
            state_transformer,
            fuse,
            head,
            goal_tokenizer,
            goal_transformer,
            goal_projection,
            trajectory_transformer,
            state_out,
            reactive_tokenizer,
            reactive_transformer,
            action_mlp,
            image_wh: self.image_wh,
            use_state: self.use_state,
            use_gaze: self.use_gaze,
            goal_conditioned: self.goal_conditioned,
            max_len: self.max_len,
        })
    }

    /// FLOPs of one forward of `b_sz` rows whose trajectories have `len` remaining steps.
    pub fn flops(&self, b_sz: usize, len: usize) -> u64 {
        let f_dim = self.vision.out_dim();
        let n_state = self.n_state_tokens();
        let ds = self.state_transformer.d_model;
        let mut total = self.vision.flops(b_sz, self.image_wh);
        if self.needs_e_t() {
            if n_state > 0 {
                total += self.state_transformer.flops(b_sz, n_state);
            }
            total += gcda_nn::flops::linear(b_sz, f_dim + n_state * ds, self.d_model);
            total += self.mlp.config(self.d_model, self.head_dim()).flops(b_sz);
        }
        match self.output {
            GlobalOutputKind::Trajectory => {
                if self.goal_conditioned {
                    let dg = self.goal_transformer.d_model;
                    total += self.goal_transformer.flops(b_sz, STATE_DIM)
                        + gcda_nn::flops::linear(b_sz, STATE_DIM * dg, self.d_model);
                }
                let seq = len.clamp(1, self.max_len) + 1;
                total += self.trajectory_transformer.flops(b_sz, seq)
                    + gcda_nn::flops::linear(b_sz * (seq - 1), self.d_model, STATE_DIM);
            }
            GlobalOutputKind::Reactive => {
                let n = self.n_reactive_tokens();
                let dr = self.reactive_transformer.d_model;
                total += self.reactive_transformer.flops(b_sz, n)
                    + self.mlp.config(n * dr, ACTION_DIM).flops(b_sz);
            }
        }
        total
    }
}

/// Outputs of a [`GlobalActionNet`] forward.
#[derive(Debug, Clone)]
pub struct GlobalOutput {
    /// `[b, 20]` normalised goal state `s_T` (goal-conditioned only).
    pub goal: Option<Tensor<2>>,
    /// `[b, 1]` predicted `(T - t) / max_len` (trajectory output only).
    pub length: Option<Tensor<2>>,
    /// The remaining lengths `T - t` used to lay out each row's sequence.
    pub layout_lengths: Vec<usize>,
    /// `[b, L, 20]` normalised states `s_{t+1} ..` where `L = max(layout_lengths)`; row `j` is
    /// `s_{t+1+j}` (trajectory output only).
    pub trajectory: Option<Tensor<3>>,
    /// `[b, L]` 1.0 where `trajectory` is a real prediction: `j < n - 1` goal-conditioned
    /// (`s_{t+1} .. s_{T-1}`; `s_T` is `goal`), `j < n` otherwise (`s_{t+1} .. s_T`).
    pub valid: Option<Tensor<2>>,
    /// `[b, 14]` normalised action (reactive output only).
    pub action: Option<Tensor<2>>,
    /// Attention of the Trajectory (or reactive) Transformer, per layer `[b, heads, s, s]`.
    pub attention: Vec<Tensor<4>>,
}

/// The global-action network `π_global`.
#[derive(Module, Debug)]
pub struct GlobalActionNet {
    /// Vision branch -> `f_t`.
    pub vision: Vision,
    /// State/gaze scalars -> tokens.
    pub state_tokenizer: Option<ScalarTokenizer>,
    /// State Transformer.
    pub state_transformer: Option<TransformerEncoder>,
    /// `[f_t, state tokens] -> e_t`.
    pub fuse: Option<Linear>,
    /// `e_t -> [s_T, length]` (trajectory) or `e_t -> s_T` (reactive).
    pub head: Option<Mlp>,
    /// Goal scalars -> tokens.
    pub goal_tokenizer: Option<ScalarTokenizer>,
    /// Goal Transformer.
    pub goal_transformer: Option<TransformerEncoder>,
    /// Flattened Goal Transformer output -> last embedding.
    pub goal_projection: Option<Linear>,
    /// Trajectory Transformer.
    pub trajectory_transformer: Option<TransformerEncoder>,
    /// Trajectory token -> state.
    pub state_out: Option<Linear>,
    /// Reactive tokens.
    pub reactive_tokenizer: Option<ScalarTokenizer>,
    /// Reactive token Transformer.
    pub reactive_transformer: Option<TransformerEncoder>,
    /// Flattened reactive tokens -> action.
    pub action_mlp: Option<Mlp>,
    /// Image `[w, h]`.
    pub image_wh: [usize; 2],
    /// Whether `s_t` is an input.
    pub use_state: bool,
    /// Whether `g_t` is an input.
    pub use_gaze: bool,
    /// Whether the goal is predicted and used.
    pub goal_conditioned: bool,
    /// Longest trajectory.
    pub max_len: usize,
}

impl GlobalActionNet {
    /// # Shapes
    /// - `image`: `[b, 6, h, w]` normalised fovea (or global image for Dual-resolution)
    /// - `state`: `[b, 20]` normalised `s_t` (required iff `use_state`)
    /// - `gaze`: `[b, 4]` normalised `g_t` (required iff `use_gaze`)
    /// - `layout_lengths`: ground-truth `T - t` per row for training (teacher forcing), `None` at
    ///   inference (the predicted length is used); ignored by the reactive output
    /// - returns [`GlobalOutput`]
    pub fn forward(
        &self,
        image: Tensor<4>,
        state: Option<Tensor<2>>,
        gaze: Option<Tensor<2>>,
        layout_lengths: Option<&[usize]>,
    ) -> Result<GlobalOutput> {
        let b_sz = check_image("GlobalActionNet::forward image", &image, self.image_wh)?;
        let state = self.optional_input("state", state, self.use_state, STATE_DIM, b_sz)?;
        let gaze = self.optional_input("gaze", gaze, self.use_gaze, GAZE_DIM, b_sz)?;
        let device = image.device();
        let f_t = self.vision.forward(image)?; // [b, f]
        let scalars: Vec<Tensor<2>> = state.into_iter().chain(gaze).collect();
        let scalars = (!scalars.is_empty()).then(|| Tensor::cat(scalars, 1)); // [b, 24]

        // e_t and the head.
        let head_out = match (&self.fuse, &self.head) {
            (Some(fuse), Some(head)) => {
                let mut parts = vec![f_t.clone()];
                if let (Some(tok), Some(enc), Some(s)) =
                    (&self.state_tokenizer, &self.state_transformer, &scalars)
                {
                    let hidden = enc.forward(tok.forward(s.clone())?, None)?.hidden;
                    let [_, n, d] = hidden.dims();
                    parts.push(hidden.reshape([b_sz, n * d]));
                }
                let e_t = fuse.forward(Tensor::cat(parts, 1)); // [b, d_model]
                Some((e_t.clone(), head.forward(e_t)?))
            }
            _ => None,
        };

        if let (Some(tok), Some(enc), Some(mlp)) = (
            &self.reactive_tokenizer,
            &self.reactive_transformer,
            &self.action_mlp,
        ) {
            let goal = head_out
                .as_ref()
                .filter(|_| self.goal_conditioned)
                .map(|(_, h)| h.clone());
            let mut parts: Vec<Tensor<2>> = goal.iter().cloned().collect();
            parts.push(f_t);
            parts.extend(scalars);
            let out = enc.forward(tok.forward(Tensor::cat(parts, 1))?, None)?;
            let [_, n, d] = out.hidden.dims();
            let action = mlp.forward(out.hidden.reshape([b_sz, n * d]))?;
            return Ok(GlobalOutput {
                goal,
                length: None,
                layout_lengths: vec![],
                trajectory: None,
                valid: None,
                action: Some(action),
                attention: out.attention,
            });
        }

        let (Some((e_t, head)), Some(traj_enc), Some(state_out)) =
            (head_out, &self.trajectory_transformer, &self.state_out)
        else {
            return Err(PolicyError::Input {
                network: "GlobalActionNet",
                reason: "network has neither a trajectory nor a reactive output".into(),
            });
        };
        let (goal, length) = if self.goal_conditioned {
            (
                Some(head.clone().narrow(1, 0, STATE_DIM)),
                head.narrow(1, STATE_DIM, 1),
            )
        } else {
            (None, head)
        };
        let lengths = match layout_lengths {
            Some(l) => {
                if l.len() != b_sz || l.iter().any(|&n| n < 1 || n > self.max_len) {
                    return Err(PolicyError::Input {
                        network: "GlobalActionNet",
                        reason: format!("layout_lengths {l:?}: need {b_sz} values in 1..={}", self.max_len),
                    });
                }
                l.to_vec()
            }
            None => to_vec("GlobalActionNet length", length.clone())?
                .iter()
                .map(|v| {
                    // A NaN length would become 0 steps (`as usize`), and a plan of 0 steps has no
                    // goal position: refuse it here, before it reaches the robot.
                    if v.is_finite() {
                        Ok((v * self.max_len as f32).round().clamp(1.0, self.max_len as f32) as usize)
                    } else {
                        Err(PolicyError::Input {
                            network: "GlobalActionNet",
                            reason: format!(
                                "the predicted remaining length is {v}: the inputs or the normalizers give non-finite values"
                            ),
                        })
                    }
                })
                .collect::<Result<Vec<_>>>()?,
        };
        let max_n = lengths.iter().copied().max().unwrap_or(1);
        let seq_len = max_n + 1;
        let d = self.d_model_traj(&e_t);
        // Masks: position 0 = e_t, position n = goal embedding, others zero.
        let mut first = vec![0.0f32; b_sz * seq_len];
        let mut last = vec![0.0f32; b_sz * seq_len];
        let mut valid = vec![0.0f32; b_sz * max_n];
        for (i, &n) in lengths.iter().enumerate() {
            first[i * seq_len] = 1.0;
            if self.goal_conditioned {
                last[i * seq_len + n] = 1.0;
            }
            let n_valid = if self.goal_conditioned { n - 1 } else { n };
            for j in 0..n_valid {
                valid[i * max_n + j] = 1.0;
            }
        }
        let first = Tensor::<3>::from_data(TensorData::new(first, [b_sz, seq_len, 1]), &device);
        let mut seq = first * e_t.reshape([b_sz, 1, d]);
        if let (Some(g), Some(tok), Some(enc), Some(proj)) = (
            &goal,
            &self.goal_tokenizer,
            &self.goal_transformer,
            &self.goal_projection,
        ) {
            let hidden = enc.forward(tok.forward(g.clone())?, None)?.hidden;
            let [_, n, dg] = hidden.dims();
            let goal_emb = proj.forward(hidden.reshape([b_sz, n * dg])); // [b, d]
            let last = Tensor::<3>::from_data(TensorData::new(last, [b_sz, seq_len, 1]), &device);
            seq = seq + last * goal_emb.reshape([b_sz, 1, d]);
        }
        seq = seq + sinusoidal_embedding(seq_len, d, &device).unsqueeze_dim(0);
        let n_tokens: Vec<usize> = lengths.iter().map(|n| n + 1).collect();
        let mask = padding_mask(&n_tokens, seq_len, &device);
        let out = traj_enc.forward(seq, Some(&mask))?;
        let trajectory = state_out.forward(out.hidden.narrow(1, 1, max_n)); // [b, L, 20]
        Ok(GlobalOutput {
            goal,
            length: Some(length),
            layout_lengths: lengths,
            trajectory: Some(trajectory),
            valid: Some(Tensor::from_data(TensorData::new(valid, [b_sz, max_n]), &device)),
            action: None,
            attention: out.attention,
        })
    }

    fn d_model_traj(&self, e_t: &Tensor<2>) -> usize {
        e_t.dims()[1]
    }

    fn optional_input(
        &self,
        name: &str,
        xs: Option<Tensor<2>>,
        wanted: bool,
        dim: usize,
        b_sz: usize,
    ) -> Result<Option<Tensor<2>>> {
        match (wanted, xs) {
            (true, Some(xs)) => {
                check_shape(
                    &format!("GlobalActionNet::forward {name}"),
                    &xs.dims(),
                    &[Some(b_sz), Some(dim)],
                )?;
                Ok(Some(xs))
            }
            (false, None) => Ok(None),
            (true, None) => Err(PolicyError::Input {
                network: "GlobalActionNet",
                reason: format!("{name} is required by this config"),
            }),
            (false, Some(_)) => Err(PolicyError::Input {
                network: "GlobalActionNet",
                reason: format!("{name} given but this config does not use it"),
            }),
        }
    }
}
