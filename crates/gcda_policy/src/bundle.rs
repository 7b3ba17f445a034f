//! What a training run leaves for the runtime: the per-network checkpoints and the normalisation
//! statistics every network's inputs and outputs were trained with.
//!
//! Layout of a run directory (written by `gcda_train`, read by the runtime):
//! - `normalizers.json`: [`Normalizers`];
//! - `models/NAME/best.safetensors` + `best.json` (config), for `NAME` in `gaze`, `global`,
//!   `local` (or `local-from-left`, `local-from-right`), `atc`, `nsc`, `case`;
//! - `summary.json`, `metrics.csv`, `curves/`, `manifest.json` (training records).

use gcda_nn::norm::Normalizer;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// File name of the [`Normalizers`] in a run directory.
pub const NORMALIZERS_FILE: &str = "normalizers.json";

/// Normalisation statistics of a subtask's training split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalizers {
    /// `s_t` (also the trajectory states, and the goal `s_T` where [`Normalizers::goal`] is
    /// absent). Std floor 1e-3 (1 mm; 0.001 in cos/sin).
    pub state: Normalizer,
    /// The global network's goal `s_T`, fitted over the goal of every acting frame (see
    /// `gcda_train::GoalStatistics`). Absent in run directories written before it existed: their
    /// goals were normalised with [`Normalizers::state`], which [`Normalizers::goal`] then returns.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<Normalizer>,
    /// `a_t` on the frames `t < T`. Std floor 1e-4 (0.1 mm per step).
    pub action: Normalizer,
    /// `s_T - s_t` on the local frames. Std floor 1e-3.
    pub relative_goal: Normalizer,
    /// Right-wrist F/T. Std floor 1e-2 (N, N m).
    pub force_torque: Normalizer,
    /// Gaze pixels -> `[-1, 1]` (mean = std = half the raw size): the gaze input of the global
    /// network, the same map the gaze predictor's mixture lives in.
    pub gaze: Normalizer,
}

impl Normalizers {
    /// The statistics the goal `s_T` is normalised with.
    pub fn goal(&self) -> &Normalizer {
        self.goal.as_ref().unwrap_or(&self.state)
    }
}

/// The best checkpoint of network `name` in run directory `run`.
pub fn best_weights(run: &Path, name: &str) -> PathBuf {
    run.join("models").join(name).join("best.safetensors")
}

/// File name of the [`PolicyManifest`] in a run directory.
pub const POLICY_FILE: &str = "policy.json";

/// What a network does for its subtask.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Gaze predictor.
    Gaze,
    /// Global-action network.
    Global,
    /// Local-action network of one hard-to-reach case.
    Local(gcda_types::HardToReachCase),
    /// Action-type classifier (class 0 global, 1 local).
    Atc,
    /// Next-step classifier (class 0 this subtask, 1 the next).
    Nsc,
    /// Hard-to-reach case classifier (class = [`gcda_types::HardToReachCase::index`]).
    Case,
}

/// Which architecture (and config type) a checkpoint holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Architecture {
    /// [`crate::gaze::GazePredictor`].
    Gaze,
    /// [`crate::global::GlobalActionNet`] (also the Traj ablation's local network).
    Global,
    /// [`crate::local::LocalActionNet`].
    Local,
    /// [`crate::classifier::ConvClassifier`].
    Classifier,
}

/// One network of a run.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct NetworkEntry {
    /// Checkpoint name (`models/NAME/`).
    pub name: String,
    /// What it does.
    pub role: Role,
    /// What it is.
    pub architecture: Architecture,
    /// The image it sees (`fovea` or `global`).
    pub image: ImageInput,
}

/// Image input of a network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImageInput {
    /// The foveated window.
    Fovea,
    /// The global image.
    Global,
}

/// `policy.json`: the networks of one subtask's run, so the runtime can load them without knowing
/// how they were trained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyManifest {
    /// Task name.
    pub task: String,
    /// Subtask.
    pub subtask: gcda_types::SubtaskId,
    /// Method of the ablation table.
    pub method: crate::Method,
    /// Every network.
    pub networks: Vec<NetworkEntry>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_without_goal_statistics_normalises_its_goal_as_a_state() -> Result<(), String> {
        let n = |m: f32| Normalizer::from_stats(vec![m; 2], vec![1.0; 2], 1e-3).map_err(|e| e.to_string());
        let with = Normalizers {
            state: n(0.0)?,
            goal: Some(n(5.0)?),
            action: n(0.0)?,
            relative_goal: n(0.0)?,
            force_torque: n(0.0)?,
            gaze: n(0.0)?,
        };
        let json = serde_json::to_value(&with).map_err(|e| e.to_string())?;
        assert_eq!(with.goal().mean, [5.0, 5.0]);
        let mut legacy = json.clone();
        legacy.as_object_mut().map(|o| o.remove("goal"));
        let legacy: Normalizers = serde_json::from_value(legacy).map_err(|e| e.to_string())?;
        assert_eq!(legacy.goal, None);
        assert_eq!(legacy.goal(), &legacy.state);
        let back: Normalizers = serde_json::from_value(json).map_err(|e| e.to_string())?;
        assert_eq!(back, with);
        Ok(())
    }
}
