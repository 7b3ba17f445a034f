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
    /// `s_t` (also the trajectory states where [`Normalizers::trajectory`] is absent, and the goal
    /// `s_T` where [`Normalizers::goal`] is absent). Std floor 1e-3 (1 mm; 0.001 in cos/sin).
    pub state: Normalizer,
    /// The global network's goal `s_T`, fitted over the goal of every acting frame (see
    /// `gcda_train::GoalStatistics`). Absent (run directories without the field): the goal is
    /// normalised with [`Normalizers::state`], which [`Normalizers::goal`] then returns.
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
    /// Goal-relative statistics of a goal-conditioned trajectory's states (see
    /// [`TrajectoryNormalizer`]). Absent (also in run directories without the field): trajectory
    /// states are normalised as `s_t` ([`Normalizers::state`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<TrajectoryNormalizer>,
    /// What the action's two gripper values mean to the networks that predict actions (absent,
    /// also in run directories without the field: [`GripperAction::Delta`], the paper's).
    /// [`Normalizers::action`] holds the statistics of the values in this form.
    #[serde(default, skip_serializing_if = "GripperAction::is_delta")]
    pub gripper_action: GripperAction,
}

/// The form of the gripper values of an action target (paper-silent on how the gripper is
/// predicted; its action is "the difference between adjacent states", so the gripper is a delta).
///
/// An expert closes in one tick and then commands no change, so the delta target is a single
/// spike per episode, and a local network that does not see the gripper command must decide from
/// the image alone when to fire it and how large. A spike spread over several ticks or cut short
/// integrates to a grasp that never finishes (GraspNeck at 600 demonstrations: the command stalls
/// near 0.8 and creeps up while the hand drifts, docs/benchmarks.md). The absolute form trains on
/// the command itself, `g_{t+1} = g_t + delta`, which the image shows (open or closed fingers); at
/// run time the delta sent is the predicted command minus the current one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GripperAction {
    /// The change of the gripper command (the paper's action: the difference of adjacent states).
    #[default]
    Delta,
    /// The next gripper command `g_{t+1}`; converted to a delta against the measured state.
    Absolute,
}

impl GripperAction {
    fn is_delta(&self) -> bool {
        *self == GripperAction::Delta
    }

    /// The raw target of action `action` (14-d) taken from state `state` (20-d).
    pub fn encode(&self, state: &[f32], action: &[f32]) -> Vec<f32> {
        self.shift_grippers(state, action, 1.0)
    }

    /// The action (14-d, deltas) of raw target `target` predicted at state `state`: the inverse
    /// of [`GripperAction::encode`].
    pub fn decode(&self, state: &[f32], target: &[f32]) -> Vec<f32> {
        self.shift_grippers(state, target, -1.0)
    }

    /// `xs` with `sign` times each arm's gripper command in `state` added to that arm's gripper
    /// value (the last of each arm's action block; the last of each arm's state block), where
    /// the form is absolute; `xs` unchanged for deltas.
    fn shift_grippers(&self, state: &[f32], xs: &[f32], sign: f32) -> Vec<f32> {
        use gcda_types::{ArmAction, ArmState};
        let mut out = xs.to_vec();
        if *self == GripperAction::Absolute {
            for arm in 1..=2 {
                let (a, s) = (arm * ArmAction::DIM - 1, arm * ArmState::DIM - 1);
                if let (Some(o), Some(g)) = (out.get_mut(a), state.get(s)) {
                    *o += sign * g;
                }
            }
        }
        out
    }
}

impl std::str::FromStr for GripperAction {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "delta" => Ok(GripperAction::Delta),
            "absolute" => Ok(GripperAction::Absolute),
            other => Err(format!("`{other}`: expected `delta` or `absolute`")),
        }
    }
}

impl std::fmt::Display for GripperAction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            GripperAction::Delta => "delta",
            GripperAction::Absolute => "absolute",
        })
    }
}

impl Normalizers {
    /// The gaze statistics of a gaze expressed in a `raw_wh` image: mean = std = half its size,
    /// so pixels map to `[-1, 1]` (what training writes and a run must hold).
    pub fn gaze_for_raw(raw_wh: [usize; 2]) -> Normalizer {
        let [w, h] = raw_wh.map(|v| v as f32 / 2.0);
        Normalizer {
            mean: vec![w, h, w, h],
            std: vec![w, h, w, h],
        }
    }

    /// Checks every field against the width of what it normalises (20-d state, goal, relative
    /// goal and trajectory states, 14-d action, 6-d F/T, 4-d gaze), every value finite and every
    /// std above zero; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        use crate::{ACTION_DIM, FT_DIM, GAZE_DIM, STATE_DIM};
        let check = |what: &str, n: &Normalizer, dim: usize| n.validate(what, dim).map_err(|e| e.to_string());
        check("state", &self.state, STATE_DIM)?;
        if let Some(g) = &self.goal {
            check("goal", g, STATE_DIM)?;
        }
        check("action", &self.action, ACTION_DIM)?;
        check("relative_goal", &self.relative_goal, STATE_DIM)?;
        check("force_torque", &self.force_torque, FT_DIM)?;
        check("gaze", &self.gaze, GAZE_DIM)?;
        if let Some(t) = &self.trajectory {
            if t.steps_to_go.is_empty() {
                return Err("trajectory.steps_to_go: no entries".into());
            }
            for (i, s) in t.steps_to_go.iter().enumerate() {
                check(&format!("trajectory.steps_to_go[{i}]"), s, STATE_DIM)?;
            }
        }
        Ok(())
    }

    /// The statistics the goal `s_T` is normalised with.
    pub fn goal(&self) -> &Normalizer {
        self.goal.as_ref().unwrap_or(&self.state)
    }

    /// The normalised target of trajectory state `s` that lies `steps_to_go` steps before the
    /// goal `goal` (both raw): goal-relative where [`Normalizers::trajectory`] is present and
    /// the network is goal-conditioned, else `s` normalised as a state.
    pub fn normalize_trajectory_state(
        &self,
        s: &[f32],
        goal: Option<&[f32]>,
        steps_to_go: usize,
    ) -> Result<Vec<f32>, String> {
        match (&self.trajectory, goal) {
            (Some(t), Some(g)) => t.normalize(s, g, steps_to_go),
            _ => self.state.normalize_row(s).map_err(|e| e.to_string()),
        }
    }

    /// The inverse of [`Normalizers::normalize_trajectory_state`]: the raw state of network
    /// output row `y`, `steps_to_go` steps before the (raw, predicted) goal `goal`.
    pub fn denormalize_trajectory_state(
        &self,
        y: &[f32],
        goal: Option<&[f32]>,
        steps_to_go: usize,
    ) -> Result<Vec<f32>, String> {
        match (&self.trajectory, goal) {
            (Some(t), Some(g)) => t.denormalize(y, g, steps_to_go),
            _ => self.state.denormalize_row(y).map_err(|e| e.to_string()),
        }
    }
}

/// Statistics of a trajectory's states relative to the goal, indexed by steps to go.
///
/// Row `j` of a goal-conditioned trajectory of `n` steps is `s_{t+1+j}`, `r = n - 1 - j` steps
/// before the goal `s_T`; its target is `(s_{T-r} - s_T - mean_r) / std_r`, with `mean_r` and
/// `std_r` the spread of `s_{T-r} - s_T` over the training episodes. The last steps before a
/// grasp are where its precision lies (GraspBanana fails when the closing hand dips 2-9 mm below
/// its goal), and there the state relative to the goal hardly varies between demonstrations while
/// the absolute state spreads over the table: normalised as absolute states, a millimetre of the
/// final approach weighs as little in the loss as a millimetre anywhere in the scene. At run time
/// the rows are decoded against the predicted goal, so the plan ends on it by construction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryNormalizer {
    /// `steps_to_go[r - 1]`: the statistics `r` steps before the goal. Steps beyond the table
    /// use its last entry (the longest demonstration's start).
    pub steps_to_go: Vec<Normalizer>,
}

impl TrajectoryNormalizer {
    fn at(&self, steps_to_go: usize) -> Result<&Normalizer, String> {
        let i = steps_to_go.max(1) - 1;
        self.steps_to_go
            .get(i.min(self.steps_to_go.len().saturating_sub(1)))
            .ok_or_else(|| "trajectory statistics: empty table".to_string())
    }

    fn check(what: &str, xs: &[f32], goal: &[f32]) -> Result<(), String> {
        if xs.len() != goal.len() {
            return Err(format!(
                "trajectory {what}: {} values, goal {} values",
                xs.len(),
                goal.len()
            ));
        }
        Ok(())
    }

    /// `(s - goal - mean_r) / std_r`.
    pub fn normalize(&self, s: &[f32], goal: &[f32], steps_to_go: usize) -> Result<Vec<f32>, String> {
        Self::check("state", s, goal)?;
        let rel: Vec<f32> = s.iter().zip(goal).map(|(a, b)| a - b).collect();
        self.at(steps_to_go)?
            .normalize_row(&rel)
            .map_err(|e| e.to_string())
    }

    /// `goal + mean_r + std_r * y`.
    pub fn denormalize(&self, y: &[f32], goal: &[f32], steps_to_go: usize) -> Result<Vec<f32>, String> {
        Self::check("row", y, goal)?;
        let rel = self
            .at(steps_to_go)?
            .denormalize_row(y)
            .map_err(|e| e.to_string())?;
        Ok(rel.iter().zip(goal).map(|(a, b)| a + b).collect())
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
            trajectory: None,
            gripper_action: GripperAction::Delta,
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

    #[test]
    fn trajectory_rows_are_relative_to_the_goal_by_steps_to_go() -> Result<(), String> {
        let n =
            |m: f32, s: f32| Normalizer::from_stats(vec![m; 2], vec![s; 2], 1e-3).map_err(|e| e.to_string());
        let t = TrajectoryNormalizer {
            steps_to_go: vec![n(0.01, 0.002)?, n(0.05, 0.02)?],
        };
        let goal = [0.3, -0.2];
        let s = [0.312, -0.186];
        // One step before the goal: (0.012 - 0.01) / 0.002 = 1, (0.014 - 0.01) / 0.002 = 2.
        let y = t.normalize(&s, &goal, 1)?;
        assert!((y[0] - 1.0).abs() < 1e-3 && (y[1] - 2.0).abs() < 1e-3, "{y:?}");
        // Beyond the table: its last entry.
        assert_eq!(t.normalize(&s, &goal, 7)?, t.normalize(&s, &goal, 2)?);
        let back = t.denormalize(&y, &goal, 1)?;
        assert!(back.iter().zip(&s).all(|(a, b)| (a - b).abs() < 1e-6), "{back:?}");
        // A row of zeros at r steps is the mean approach, on the goal's frame.
        let mean = t.denormalize(&[0.0, 0.0], &[1.0, 2.0], 2)?;
        assert!((mean[0] - 1.05).abs() < 1e-6 && (mean[1] - 2.05).abs() < 1e-6);
        assert!(t.normalize(&[0.0], &goal, 1).is_err());
        let norms = Normalizers {
            state: n(0.0, 1.0)?,
            goal: None,
            action: n(0.0, 1.0)?,
            relative_goal: n(0.0, 1.0)?,
            force_torque: n(0.0, 1.0)?,
            gaze: n(0.0, 1.0)?,
            trajectory: Some(t),
            gripper_action: GripperAction::Delta,
        };
        // Without a goal (NoGC) the row is an absolute state.
        assert_eq!(norms.normalize_trajectory_state(&s, None, 1)?, s.to_vec());
        assert_eq!(norms.normalize_trajectory_state(&s, Some(&goal), 1)?, y);
        Ok(())
    }

    #[test]
    fn an_absolute_gripper_target_is_the_next_command_and_decodes_to_the_delta() {
        let mut state = [0.0f32; 20];
        state[9] = 0.4;
        state[19] = 1.0;
        let mut action = [0.01f32; 14];
        action[6] = 0.6;
        action[13] = 0.0;
        let y = GripperAction::Absolute.encode(&state, &action);
        assert!((y[6] - 1.0).abs() < 1e-6 && (y[13] - 1.0).abs() < 1e-6, "{y:?}");
        assert_eq!(y[0], 0.01);
        let back = GripperAction::Absolute.decode(&state, &y);
        assert!(
            back.iter().zip(&action).all(|(a, b)| (a - b).abs() < 1e-6),
            "{back:?}"
        );
        assert_eq!(GripperAction::Delta.encode(&state, &action), action.to_vec());
        // Run directories without the field read as delta, and delta is not written.
        let json = serde_json::to_string(&GripperAction::Absolute).unwrap_or_default();
        assert_eq!(json, "\"absolute\"");
        assert_eq!("absolute".parse::<GripperAction>(), Ok(GripperAction::Absolute));
        assert!("open".parse::<GripperAction>().is_err());
    }
}
