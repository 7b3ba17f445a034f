//! Losses the trainer calls: ℓ2 on (normalised) actions, goals, lengths and padded trajectories,
//! the MDN negative log-likelihood (see [`crate::gaze::GazePredictor::loss_px`]) and cross-entropy.

use crate::error::{PolicyError, Result};
use crate::global::GlobalOutput;
use crate::local::LocalOutput;
use burn::tensor::activation::log_softmax;
use burn::tensor::{Int, Tensor, TensorData};
use gcda_nn::check::check_shape;

/// Mean squared error over all elements.
///
/// # Shapes
/// - `pred`, `target`: the same shape; returns `[1]`
pub fn l2<const D: usize>(pred: Tensor<D>, target: Tensor<D>) -> Result<Tensor<1>> {
    if pred.dims() != target.dims() {
        return Err(PolicyError::Input {
            network: "loss::l2",
            reason: format!("pred {:?} vs target {:?}", pred.dims(), target.dims()),
        });
    }
    Ok((pred - target).square().mean())
}

/// Mean squared error over the valid rows of padded sequences: `Σ mask (p - t)² / (d Σ mask)`
/// (0 when nothing is valid).
///
/// # Shapes
/// - `pred`, `target`: `[b, s, d]`; `mask`: `[b, s]` (1.0 valid, 0.0 padding); returns `[1]`
pub fn masked_l2(pred: Tensor<3>, target: Tensor<3>, mask: Tensor<2>) -> Result<Tensor<1>> {
    let [b, s, d] = pred.dims();
    check_shape("masked_l2 target", &target.dims(), &[Some(b), Some(s), Some(d)])?;
    check_shape("masked_l2 mask", &mask.dims(), &[Some(b), Some(s)])?;
    let m = mask.reshape([b, s, 1]);
    let num = ((pred - target).square() * m.clone()).sum();
    let den = m.sum() * d as f32 + 1e-12;
    Ok(num / den)
}

/// Mean cross-entropy of `logits` against class indices.
///
/// # Shapes
/// - `logits`: `[b, k]`; `labels`: `b` indices `< k`; returns `[1]`
pub fn cross_entropy(logits: Tensor<2>, labels: &[usize]) -> Result<Tensor<1>> {
    let [b, k] = logits.dims();
    if labels.len() != b || labels.iter().any(|&l| l >= k) {
        return Err(PolicyError::Input {
            network: "loss::cross_entropy",
            reason: format!("{} labels for batch {b}, classes {k}: {labels:?}", labels.len()),
        });
    }
    let idx = Tensor::<2, Int>::from_data(
        TensorData::new(labels.iter().map(|&l| l as i64).collect::<Vec<_>>(), [b, 1]),
        &logits.device(),
    );
    Ok(-log_softmax(logits, 1).gather(1, idx).mean())
}

/// The parts of an action network's loss.
#[derive(Debug, Clone)]
pub struct LossParts {
    /// The sum that is minimised, `[1]`.
    pub total: Tensor<1>,
    /// Named parts (`action`, `goal`, `length`, `trajectory`), each `[1]`.
    pub parts: Vec<(&'static str, Tensor<1>)>,
}

impl LossParts {
    fn from_parts(parts: Vec<(&'static str, Tensor<1>)>) -> Result<Self> {
        let total = parts
            .iter()
            .map(|(_, t)| t.clone())
            .reduce(|a, b| a + b)
            .ok_or_else(|| PolicyError::Input {
                network: "loss",
                reason: "no loss terms".into(),
            })?;
        Ok(Self { total, parts })
    }
}

/// Local-action loss: ℓ2 on the action plus ℓ2 on the relative goal (when predicted).
///
/// # Shapes
/// - `action`: `[b, 14]`; `relative_goal`: `[b, 20]` (normalised `s_T - s_t`)
pub fn local_loss(
    out: &LocalOutput,
    action: Tensor<2>,
    relative_goal: Option<Tensor<2>>,
) -> Result<LossParts> {
    let mut parts = vec![("action", l2(out.action.clone(), action)?)];
    match (&out.relative_goal, relative_goal) {
        (Some(pred), Some(target)) => parts.push(("goal", l2(pred.clone(), target)?)),
        (None, None) => {}
        (Some(_), None) => {
            return Err(PolicyError::Input {
                network: "local_loss",
                reason: "the network predicts a goal: pass its target".into(),
            });
        }
        (None, Some(_)) => {
            return Err(PolicyError::Input {
                network: "local_loss",
                reason: "goal target given to a network without goal conditioning".into(),
            });
        }
    }
    LossParts::from_parts(parts)
}

/// Targets of the global-action network.
#[derive(Debug, Clone)]
pub struct GlobalTargets {
    /// `[b, 20]` normalised goal state `s_T`.
    pub goal: Option<Tensor<2>>,
    /// Remaining lengths `T - t` (the same values passed as `layout_lengths`).
    pub lengths: Vec<usize>,
    /// `[b, max_len, 20]` normalised `s_{t+1} .. s_T`, zero-padded after each row's end.
    pub trajectory: Option<Tensor<3>>,
    /// `[b, 14]` normalised action (reactive output).
    pub action: Option<Tensor<2>>,
}

/// Global-action loss: ℓ2 on goal, normalised length, masked trajectory (or on the reactive action).
pub fn global_loss(out: &GlobalOutput, targets: &GlobalTargets, max_len: usize) -> Result<LossParts> {
    let mut parts = vec![];
    if let Some(goal) = &out.goal {
        let target = targets.goal.clone().ok_or_else(|| PolicyError::Input {
            network: "global_loss",
            reason: "goal target missing".into(),
        })?;
        parts.push(("goal", l2(goal.clone(), target)?));
    }
    if let Some(action) = &out.action {
        let target = targets.action.clone().ok_or_else(|| PolicyError::Input {
            network: "global_loss",
            reason: "action target missing".into(),
        })?;
        parts.push(("action", l2(action.clone(), target)?));
    }
    if let (Some(length), Some(traj), Some(valid)) = (&out.length, &out.trajectory, &out.valid) {
        if targets.lengths != out.layout_lengths {
            return Err(PolicyError::Input {
                network: "global_loss",
                reason: "target lengths differ from the layout lengths (teacher forcing)".into(),
            });
        }
        let device = length.device();
        let b = targets.lengths.len();
        let norm: Vec<f32> = targets
            .lengths
            .iter()
            .map(|&n| n as f32 / max_len as f32)
            .collect();
        parts.push((
            "length",
            l2(
                length.clone(),
                Tensor::from_data(TensorData::new(norm, [b, 1]), &device),
            )?,
        ));
        let target = targets.trajectory.clone().ok_or_else(|| PolicyError::Input {
            network: "global_loss",
            reason: "trajectory target missing".into(),
        })?;
        let [_, l, d] = traj.dims();
        check_shape(
            "global_loss trajectory target",
            &target.dims(),
            &[Some(b), None, Some(d)],
        )?;
        if target.dims()[1] < l {
            return Err(PolicyError::Input {
                network: "global_loss",
                reason: format!("trajectory target has {} rows, need {l}", target.dims()[1]),
            });
        }
        parts.push((
            "trajectory",
            masked_l2(traj.clone(), target.narrow(1, 0, l), valid.clone())?,
        ));
    }
    LossParts::from_parts(parts)
}
