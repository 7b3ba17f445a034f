//! The methods of the paper's ablation table (Table "Ablation study details") as switches of the
//! same network code. (i) Diffusion Policy is a different model family and is not built here.

use crate::classifier::ConvClassifierConfig;
use crate::common::MlpWidth;
use crate::error::{PolicyError, Result};
use crate::gaze::GazePredictorConfig;
use crate::global::{GlobalActionConfig, GlobalOutputKind};
use crate::local::LocalActionConfig;
use gcda_types::SubtaskId;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// A method of the ablation study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// (a) GC-DA: reactive goal-conditioned local, trajectory goal-conditioned global, foveated.
    GcDa,
    /// (b) NoGC (Global): the global action is not goal-conditioned.
    NogcGlobal,
    /// (c) NoGC (Local): the local action is not goal-conditioned.
    NogcLocal,
    /// (d) NoGC (Both).
    NogcBoth,
    /// (e) Reactive: the global action is reactive (goal-conditioned).
    Reactive,
    /// (f) Reactive-NoGC: reactive global action, no goal conditioning anywhere.
    ReactiveNogc,
    /// (g) Traj: the local action is a trajectory too (global architecture, foveated vision only).
    Traj,
    /// (h) Dual-resolution: the global action from the global image (5 conv + SpatialSoftmax).
    DualResolution,
}

/// Kind of action a network outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionKind {
    /// One action per step.
    Reactive,
    /// A trajectory of future states.
    Trajectory,
}

/// Vision a global action uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VisionKind {
    /// Foveated image (ResNet).
    Foveated,
    /// Global image (5 conv + SpatialSoftmax).
    Global,
}

/// One row of the ablation table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Switches {
    /// Local action type.
    pub local_kind: ActionKind,
    /// Local goal conditioning.
    pub local_goal_conditioned: bool,
    /// Global action type.
    pub global_kind: ActionKind,
    /// Global goal conditioning.
    pub global_goal_conditioned: bool,
    /// Global vision type.
    pub global_vision: VisionKind,
}

/// The local-action network of a method: reactive ([`LocalActionConfig`]) or, for Traj, the
/// trajectory architecture on foveated vision only ([`GlobalActionConfig`] without state/gaze).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LocalNetConfig {
    /// Reactive local action.
    Reactive(LocalActionConfig),
    /// Trajectory local action (Traj ablation).
    Trajectory(GlobalActionConfig),
}

/// Network size preset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// The paper's resolutions (fovea 320x180).
    Paper,
    /// CPU-friendly (fovea 128x72).
    Sim,
    /// Test size.
    Tiny,
}

impl Preset {
    /// The gaze predictor at this preset.
    pub fn gaze_config(self) -> GazePredictorConfig {
        match self {
            Preset::Paper => GazePredictorConfig::paper(),
            Preset::Sim => GazePredictorConfig::sim(),
            Preset::Tiny => GazePredictorConfig::tiny(),
        }
    }

    /// A foveated-image classifier of `n_classes` at this preset (ATC, NSC, case classifier).
    pub fn classifier_config(self, n_classes: usize) -> ConvClassifierConfig {
        match self {
            Preset::Paper => ConvClassifierConfig::paper(n_classes),
            Preset::Sim => ConvClassifierConfig::sim(n_classes),
            Preset::Tiny => ConvClassifierConfig::tiny(n_classes),
        }
    }
}

/// The networks of one subtask's policy (Table I) under a method at a preset, with their
/// configurations before training adapts image sizes and learning rates: what `gcda train` builds
/// and what an untrained policy ([`crate::deploy::TrainedPolicy::fresh`]) runs, from one place.
#[derive(Debug, Clone, PartialEq)]
pub struct NetworkPlan {
    /// The gaze predictor (every subtask).
    pub gaze: GazePredictorConfig,
    /// The global-action network, unless the subtask is hand-crafted.
    pub global: Option<GlobalActionConfig>,
    /// The local-action network of Global->Local and Local->Global subtasks (one per
    /// hard-to-reach case where the data has several).
    pub local: Option<LocalNetConfig>,
    /// The action-type classifier, where Table I says "ATC".
    pub atc: Option<ConvClassifierConfig>,
    /// The next-step classifier, where Table I says "NSC".
    pub nsc: Option<ConvClassifierConfig>,
    /// The hard-to-reach case classifier (three cases), for subtasks that have the cases; it is
    /// trained only where the data holds more than one.
    pub case: Option<ConvClassifierConfig>,
}

impl NetworkPlan {
    /// The plan of `subtask` under `method` at `preset`; `force_torque` gives the local-action
    /// network the right wrist's force/torque (Table I's Peel* rows, or a departure asked for).
    pub fn new(subtask: SubtaskId, method: Method, preset: Preset, force_torque: bool) -> Self {
        let spec = subtask.spec();
        Self {
            gaze: preset.gaze_config(),
            global: spec.has_global().then(|| method.global_config(preset)),
            local: spec
                .has_local()
                .then(|| method.local_config(preset, force_torque)),
            atc: spec.needs_atc.then(|| preset.classifier_config(2)),
            nsc: spec.needs_nsc.then(|| preset.classifier_config(2)),
            case: spec.has_hard_to_reach_cases.then(|| preset.classifier_config(3)),
        }
    }
}

impl Method {
    /// All methods, in table order.
    pub const ALL: [Method; 8] = [
        Method::GcDa,
        Method::NogcGlobal,
        Method::NogcLocal,
        Method::NogcBoth,
        Method::Reactive,
        Method::ReactiveNogc,
        Method::Traj,
        Method::DualResolution,
    ];

    /// The kebab-case name (`gc-da`, `nogc-global`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Method::GcDa => "gc-da",
            Method::NogcGlobal => "nogc-global",
            Method::NogcLocal => "nogc-local",
            Method::NogcBoth => "nogc-both",
            Method::Reactive => "reactive",
            Method::ReactiveNogc => "reactive-nogc",
            Method::Traj => "traj",
            Method::DualResolution => "dual-resolution",
        }
    }

    /// The paper's label, e.g. `(b) NoGC (Global)`.
    pub fn paper_label(self) -> &'static str {
        match self {
            Method::GcDa => "(a) GC-DA",
            Method::NogcGlobal => "(b) NoGC (Global)",
            Method::NogcLocal => "(c) NoGC (Local)",
            Method::NogcBoth => "(d) NoGC (Both)",
            Method::Reactive => "(e) Reactive",
            Method::ReactiveNogc => "(f) Reactive-NoGC",
            Method::Traj => "(g) Traj",
            Method::DualResolution => "(h) Dual-resolution",
        }
    }

    /// The method's row of the ablation table.
    pub fn switches(self) -> Switches {
        use ActionKind::{Reactive as R, Trajectory as T};
        let row = |local_kind, lgc, global_kind, ggc, global_vision| Switches {
            local_kind,
            local_goal_conditioned: lgc,
            global_kind,
            global_goal_conditioned: ggc,
            global_vision,
        };
        match self {
            Method::GcDa => row(R, true, T, true, VisionKind::Foveated),
            Method::NogcGlobal => row(R, true, T, false, VisionKind::Foveated),
            Method::NogcLocal => row(R, false, T, true, VisionKind::Foveated),
            Method::NogcBoth => row(R, false, T, false, VisionKind::Foveated),
            Method::Reactive => row(R, true, R, true, VisionKind::Foveated),
            Method::ReactiveNogc => row(R, false, R, false, VisionKind::Foveated),
            Method::Traj => row(T, true, T, true, VisionKind::Foveated),
            Method::DualResolution => row(R, true, T, true, VisionKind::Global),
        }
    }

    /// The global-action network config of this method at `preset`.
    pub fn global_config(self, preset: Preset) -> GlobalActionConfig {
        let s = self.switches();
        let mut cfg = match preset {
            Preset::Paper => GlobalActionConfig::paper(),
            Preset::Sim => GlobalActionConfig::sim(),
            Preset::Tiny => GlobalActionConfig::tiny(),
        };
        cfg.goal_conditioned = s.global_goal_conditioned;
        cfg.output = match s.global_kind {
            ActionKind::Trajectory => GlobalOutputKind::Trajectory,
            ActionKind::Reactive => GlobalOutputKind::Reactive,
        };
        if s.global_vision == VisionKind::Global {
            // The global image is 128x72 at both real presets; 5 conv + SpatialSoftmax as the gaze
            // predictor's, with 32 feature points (paper) / 16 (sim).
            cfg = match preset {
                Preset::Paper => cfg.with_global_vision([128, 72], 32, 32),
                Preset::Sim => cfg.with_global_vision([128, 72], 16, 16),
                Preset::Tiny => cfg.with_global_vision([32, 18], 4, 4),
            };
        }
        cfg
    }

    /// The local-action network config of this method at `preset`; `force_torque` for Peel*.
    pub fn local_config(self, preset: Preset, force_torque: bool) -> LocalNetConfig {
        let s = self.switches();
        match s.local_kind {
            ActionKind::Reactive => {
                let cfg = match preset {
                    Preset::Paper => LocalActionConfig::paper(),
                    Preset::Sim => LocalActionConfig::sim(),
                    Preset::Tiny => LocalActionConfig::tiny(),
                };
                LocalNetConfig::Reactive(
                    cfg.with_goal_conditioning(s.local_goal_conditioned)
                        .with_force_torque(force_torque),
                )
            }
            ActionKind::Trajectory => {
                let mut cfg = Method::GcDa.global_config(preset);
                cfg.use_state = false;
                cfg.use_gaze = false;
                cfg.goal_conditioned = s.local_goal_conditioned;
                cfg.mlp = MlpWidth { ..cfg.mlp };
                LocalNetConfig::Trajectory(cfg)
            }
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Method {
    type Err = PolicyError;

    fn from_str(s: &str) -> Result<Self> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| PolicyError::UnknownMethod {
                name: s.to_string(),
                expected: Method::ALL.map(|m| m.name()).join(", "),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_match_serde() {
        for m in Method::ALL {
            assert_eq!(m.name().parse::<Method>().unwrap(), m);
            assert_eq!(serde_json::to_string(&m).unwrap(), format!("\"{}\"", m.name()));
        }
        let err = "gcda".parse::<Method>().unwrap_err().to_string();
        assert!(err.contains("gc-da") && err.contains("dual-resolution"), "{err}");
    }

    #[test]
    fn the_plan_follows_table_one() {
        let grasp = NetworkPlan::new(SubtaskId::GraspNeck, Method::GcDa, Preset::Tiny, false);
        assert_eq!(grasp.gaze, GazePredictorConfig::tiny());
        assert_eq!(grasp.atc, Some(ConvClassifierConfig::tiny(2)));
        assert!(grasp.global.is_some() && grasp.local.is_some());
        assert!(grasp.nsc.is_none() && grasp.case.is_none());
        let reach = NetworkPlan::new(SubtaskId::ReachRight, Method::GcDa, Preset::Sim, false);
        assert_eq!(reach.nsc, Some(ConvClassifierConfig::sim(2)));
        assert_eq!(reach.case, Some(ConvClassifierConfig::sim(3)));
        let banana = NetworkPlan::new(SubtaskId::GraspBanana, Method::GcDa, Preset::Sim, false);
        assert!(banana.local.is_none() && banana.atc.is_none() && banana.global.is_some());
        let push = NetworkPlan::new(SubtaskId::Push, Method::GcDa, Preset::Sim, false);
        assert!(push.global.is_none() && push.local.is_none());
        match NetworkPlan::new(SubtaskId::PeelNeck, Method::GcDa, Preset::Sim, true).local {
            Some(LocalNetConfig::Reactive(c)) => assert!(c.force_torque),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn switches_follow_the_table() {
        assert!(!Method::NogcGlobal.global_config(Preset::Sim).goal_conditioned);
        assert!(Method::NogcGlobal.switches().local_goal_conditioned);
        assert_eq!(
            Method::Reactive.global_config(Preset::Sim).output,
            GlobalOutputKind::Reactive
        );
        assert!(matches!(
            Method::DualResolution.global_config(Preset::Paper).vision,
            crate::common::VisionConfig::Global(_)
        ));
        match Method::Traj.local_config(Preset::Sim, false) {
            LocalNetConfig::Trajectory(c) => assert!(!c.use_state && !c.use_gaze && c.goal_conditioned),
            other => panic!("{other:?}"),
        }
        match Method::ReactiveNogc.local_config(Preset::Sim, true) {
            LocalNetConfig::Reactive(c) => assert!(!c.goal_conditioned && c.force_torque),
            other => panic!("{other:?}"),
        }
    }
}
