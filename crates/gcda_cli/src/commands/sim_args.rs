//! Options of the simulated bench that several commands share (`gcda sim`, `gcda sim
//! consecutive`, `gcda run --sim`, `gcda eval`, `gcda serve`): the camera preset and the scene
//! options.

use anyhow::bail;
use clap::ValueEnum;
use gcda_sim::CollectConfig;
use gcda_types::{TaskId, VisionPreset};

/// A camera preset name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PresetArg {
    /// Raw 512x288, global 128x72, fovea 128x72 per eye (CPU-friendly, same fields of view).
    Sim,
    /// The paper's raw 1280x720, global 128x72, fovea 320x180 per eye.
    Paper,
}

impl PresetArg {
    /// The vision preset.
    pub fn preset(self) -> VisionPreset {
        match self {
            PresetArg::Sim => VisionPreset::SIM,
            PresetArg::Paper => VisionPreset::PAPER,
        }
    }
}

/// The most distractor objects `task`'s scenes place: 7 (the paper's robustness experiments);
/// MoveBowl 2 (they must stay off the carry path).
pub fn max_distractors(task: TaskId) -> usize {
    if task == TaskId::MoveBowl { 2 } else { 7 }
}

/// Scene options shared by `gcda sim collect` and `gcda run --sim` (evaluate on the scenes you
/// mean: the same gripper as the demonstrations, known or novel objects and backgrounds for the
/// paper's robustness experiment).
#[derive(Debug, Clone, Copy, Default, clap::Args)]
pub struct SceneArgs {
    /// Table cloths: `known` (the demonstrations') or `novel` (colours and a pattern no known
    /// cloth has).
    #[arg(long, value_enum, default_value_t = BackdropArg::Known)]
    pub backdrop: BackdropArg,
    /// PickCoin's object: `coin` or the novel `memory-card`.
    #[arg(long, value_enum, default_value_t = ObjectArg::Coin)]
    pub object: ObjectArg,
    /// Give the left hand the paper's concave pads (grooved, for a steadier banana grip; see
    /// `gcda_sim::world::GripperConfig::concave_left`).
    #[arg(long)]
    pub concave_left: bool,
}

impl SceneArgs {
    /// Refuses an option that `task`'s scenes do not read, so that no run believes it used a
    /// memory card or concave pads it never had.
    pub fn check(&self, task: TaskId) -> anyhow::Result<()> {
        if self.object != ObjectArg::Coin && task != TaskId::PickCoin {
            bail!(
                "--object {}: only `pick-coin` has an object to choose; `{task}` does not read it",
                self.object.name()
            );
        }
        if self.concave_left && task == TaskId::PickCoin {
            bail!("--concave-left: `pick-coin` uses the right hand alone; the left hand's pads play no part");
        }
        Ok(())
    }

    /// Writes the options into a collection config.
    pub fn apply(&self, cfg: &mut CollectConfig) {
        cfg.task.backdrop = match self.backdrop {
            BackdropArg::Known => gcda_sim::objects::Backdrop::Known,
            BackdropArg::Novel => gcda_sim::objects::Backdrop::Novel,
        };
        cfg.task.thin = match self.object {
            ObjectArg::Coin => gcda_sim::objects::ThinKind::Coin,
            ObjectArg::MemoryCard => gcda_sim::objects::ThinKind::MemoryCard,
        };
        if self.concave_left {
            cfg.task.world.gripper.left = gcda_sim::world::GripperConfig::concave_left();
        }
    }
}

/// Table cloth set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ValueEnum)]
pub enum BackdropArg {
    /// The demonstrations' cloths.
    #[default]
    Known,
    /// Unseen cloths.
    Novel,
}

/// PickCoin's object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ValueEnum)]
pub enum ObjectArg {
    /// A coin.
    #[default]
    Coin,
    /// An SD memory card (novel).
    MemoryCard,
}

impl ObjectArg {
    fn name(self) -> &'static str {
        match self {
            ObjectArg::Coin => "coin",
            ObjectArg::MemoryCard => "memory-card",
        }
    }
}
