//! Subtask and task specifications, exactly as the paper's Table I and its text define them.
//!
//! Table I gives, per banana-peeling subtask, the network type and whether an action-type
//! classifier (ATC) and a next-step classifier (NSC) are needed. The text gives the global/local
//! boundary ("Global/local action separation") and how each subtask hands over to the next
//! ("Transition between subtasks"). PickCoin and MoveBowl come from "Applicability of GC-DA";
//! where the paper is silent about them, the choice is written on the variant.

use crate::arm::ArmSide;
use crate::error::TypesError;
use serde::{Deserialize, Serialize};

/// How a subtask combines global (trajectory) and local (reactive) actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NetworkType {
    /// Global action only (a trajectory to the goal).
    Global,
    /// Global action first, then local action ("Global -> Local").
    GlobalToLocal,
    /// Local action first, then global action ("Local -> Global").
    LocalToGlobal,
    /// A pre-defined behaviour, no network (Push*).
    HandCrafted,
}

/// The criterion that separates global from local steps in a demonstration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundaryCriterion {
    /// No boundary: every step is global.
    None,
    /// Local while the effective end-effector is inside the foveated image (GraspNeck/Reach*).
    EndEffectorInFovea,
    /// Local until the banana's neck is opened (PeelNeck).
    NeckOpened,
    /// Local until the gripper is closed on the peel (PeelRight/PeelLeft).
    GripperClosed,
}

/// How the executor decides that a subtask is over and the next one starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndCondition {
    /// The subtask ends when the predicted trajectory has been executed (Global, Peel*).
    TrajectoryEnd,
    /// The subtask ends when the effective gripper is closed (GraspNeck -> PeelNeck).
    GripperClosed,
    /// The effective gripper has closed and the hand has since risen by the controller's
    /// `lifted_m` with it still closed (PickCoin: a pick is a grasp and a lift; ending at the
    /// closure, as GraspNeck does, would score every trial before the lift the demonstrations show).
    GripperClosedAndLifted,
    /// The next-step classifier says the next subtask's images are showing (Reach* -> Peel*).
    NextStepClassifier,
    /// The hand-crafted behaviour has finished (Push*).
    HandCrafted,
}

/// The global/local label of one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionType {
    /// Trajectory-based global action.
    Global,
    /// Reactive local action.
    Local,
}

/// A step's action-type label as stored in a dataset (`action_type` column: 0, 1, or -1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionTypeLabel {
    /// Labelled global (stored as 0).
    Global,
    /// Labelled local (stored as 1).
    Local,
    /// Not annotated yet (stored as -1).
    Unlabelled,
}

impl ActionTypeLabel {
    /// The integer stored in the `action_type` column.
    pub fn to_i64(self) -> i64 {
        match self {
            ActionTypeLabel::Global => 0,
            ActionTypeLabel::Local => 1,
            ActionTypeLabel::Unlabelled => -1,
        }
    }

    /// Parses the integer of the `action_type` column.
    pub fn from_i64(v: i64) -> Option<Self> {
        match v {
            0 => Some(ActionTypeLabel::Global),
            1 => Some(ActionTypeLabel::Local),
            -1 => Some(ActionTypeLabel::Unlabelled),
            _ => None,
        }
    }

    /// The label as an [`ActionType`], if labelled.
    pub fn action_type(self) -> Option<ActionType> {
        match self {
            ActionTypeLabel::Global => Some(ActionType::Global),
            ActionTypeLabel::Local => Some(ActionType::Local),
            ActionTypeLabel::Unlabelled => None,
        }
    }
}

impl From<ActionType> for ActionTypeLabel {
    fn from(t: ActionType) -> Self {
        match t {
            ActionType::Global => ActionTypeLabel::Global,
            ActionType::Local => ActionTypeLabel::Local,
        }
    }
}

/// Who produced an episode's global/local labels (Appendix "Annotation method").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AnnotationProvenance {
    /// Annotated by a person.
    Human,
    /// Annotated by the trained annotation classifier.
    Classifier,
    /// Computed from simulator ground truth by the paper's criteria.
    Geometric,
    /// No labels.
    None,
}

/// The hard-to-reach cases of ReachRight/ReachLeft ("Modifications for consecutive banana peeling").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HardToReachCase {
    /// A normal demonstration.
    Normal,
    /// The end-effector starts on the left of the target peel and must come back.
    FromLeft,
    /// The end-effector starts on the right of the target peel and must come back.
    FromRight,
}

impl HardToReachCase {
    /// All cases, in class-index order (normal = 0, FromLeft = 1, FromRight = 2).
    pub const ALL: [HardToReachCase; 3] = [
        HardToReachCase::Normal,
        HardToReachCase::FromLeft,
        HardToReachCase::FromRight,
    ];

    /// Class index for the case classifier.
    pub fn index(self) -> usize {
        match self {
            HardToReachCase::Normal => 0,
            HardToReachCase::FromLeft => 1,
            HardToReachCase::FromRight => 2,
        }
    }
}

macro_rules! subtasks {
    ($( $(#[$doc:meta])* $id:ident = $name:literal ),* $(,)?) => {
        /// Every subtask gcda knows, across all tasks.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
        #[serde(rename_all = "kebab-case")]
        pub enum SubtaskId { $( $(#[$doc])* $id ),* }

        impl SubtaskId {
            /// Every subtask, in declaration order.
            pub const ALL: &'static [SubtaskId] = &[$(SubtaskId::$id),*];

            /// The kebab-case name used on the command line and in datasets (`reach-right`).
            pub fn name(self) -> &'static str {
                match self { $(SubtaskId::$id => $name),* }
            }
        }
    };
}

subtasks! {
    /// 1. Grasp the banana with the left hand.
    GraspBanana = "grasp-banana",
    /// 2. Pick the banana up.
    PickUp = "pick-up",
    /// 3. Move the right hand to the banana's neck and grasp it.
    GraspNeck = "grasp-neck",
    /// 4. Hand-crafted: push the neck 30 mm to the left.
    Push = "push",
    /// 5. Peel the neck.
    PeelNeck = "peel-neck",
    /// 6. Reach the border of the right peel with the upper end-effector.
    ReachRight = "reach-right",
    /// 7. Peel the right peel.
    PeelRight = "peel-right",
    /// 8. Rotate the banana so the right hand can reach the left peel.
    Reposition = "reposition",
    /// 9. Reach the border of the left peel with the lower end-effector.
    ReachLeft = "reach-left",
    /// 10. Peel the left peel.
    PeelLeft = "peel-left",
    /// PickCoin: pick a thin coin from the table.
    PickCoin = "pick-coin",
    /// MoveBowl 1: right end-effector to the right side of the bowl.
    SupportRight = "support-right",
    /// MoveBowl 2: left end-effector to the left side of the bowl.
    SupportLeft = "support-left",
    /// MoveBowl 3: carry the bowl to the tray with both arms.
    Move = "move",
}

impl std::fmt::Display for SubtaskId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for SubtaskId {
    type Err = TypesError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        SubtaskId::ALL
            .iter()
            .copied()
            .find(|id| id.name() == s)
            .ok_or_else(|| TypesError::UnknownName {
                what: "subtask",
                name: s.to_string(),
                expected: SubtaskId::ALL
                    .iter()
                    .map(|id| id.name())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }
}

/// Everything the system needs to know about a subtask to train and run it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct SubtaskSpec {
    /// Which subtask.
    pub id: SubtaskId,
    /// Index in Table I (1-based), or position in its task for PickCoin/MoveBowl.
    pub table_index: u8,
    /// Global, Global->Local, Local->Global, or hand-crafted.
    pub network_type: NetworkType,
    /// Needs an action-type classifier (Table I "ATC").
    pub needs_atc: bool,
    /// Needs a next-step classifier (Table I "NSC").
    pub needs_nsc: bool,
    /// How global and local steps are told apart.
    pub boundary: BoundaryCriterion,
    /// How the subtask hands over to the next.
    pub end: EndCondition,
    /// The arm whose end-effector does the precise work (`None` when both move together).
    pub effective_arm: Option<ArmSide>,
    /// Non-destructive: demonstrations repeated 10-20 times per object.
    pub repeatable: bool,
    /// Has the FromLeft/FromRight hard-to-reach demonstrations and their case classifier.
    pub has_hard_to_reach_cases: bool,
    /// The right-wrist F/T enters the local network's Goal Transformer (Peel* subtasks).
    pub uses_force_torque: bool,
}

impl SubtaskSpec {
    /// Whether any step of this subtask uses a local-action network.
    pub fn has_local(&self) -> bool {
        matches!(
            self.network_type,
            NetworkType::GlobalToLocal | NetworkType::LocalToGlobal
        )
    }

    /// Whether the subtask is a pre-defined behaviour, not learned (Push*): no networks, no score.
    pub fn is_hand_crafted(&self) -> bool {
        self.network_type == NetworkType::HandCrafted
    }

    /// Whether any step of this subtask uses a global-action network.
    pub fn has_global(&self) -> bool {
        !matches!(self.network_type, NetworkType::HandCrafted)
    }

    /// The action type the subtask starts with.
    pub fn first_action_type(&self) -> ActionType {
        match self.network_type {
            NetworkType::LocalToGlobal => ActionType::Local,
            _ => ActionType::Global,
        }
    }
}

impl SubtaskId {
    /// The specification of this subtask (Table I and the text).
    pub fn spec(self) -> SubtaskSpec {
        use BoundaryCriterion as B;
        use EndCondition as E;
        use NetworkType as N;
        // One row per subtask: (Table I index, network type, ATC, NSC, boundary, end, effective arm,
        // repeatable, hard-to-reach cases, F/T into the local network).
        #[rustfmt::skip]
        let (table_index, network_type, needs_atc, needs_nsc, boundary, end, arm, repeatable, htr, ft) =
            match self {
                SubtaskId::GraspBanana => (1, N::Global, false, false, B::None, E::TrajectoryEnd, Some(ArmSide::Left), true, false, false),
                SubtaskId::PickUp => (2, N::Global, false, false, B::None, E::TrajectoryEnd, Some(ArmSide::Left), true, false, false),
                SubtaskId::GraspNeck => (3, N::GlobalToLocal, true, false, B::EndEffectorInFovea, E::GripperClosed, Some(ArmSide::Right), true, false, false),
                SubtaskId::Push => (4, N::HandCrafted, false, false, B::None, E::HandCrafted, Some(ArmSide::Right), false, false, false),
                SubtaskId::PeelNeck => (5, N::LocalToGlobal, true, false, B::NeckOpened, E::TrajectoryEnd, Some(ArmSide::Right), false, false, true),
                SubtaskId::ReachRight => (6, N::GlobalToLocal, true, true, B::EndEffectorInFovea, E::NextStepClassifier, Some(ArmSide::Right), true, true, false),
                SubtaskId::PeelRight => (7, N::LocalToGlobal, true, false, B::GripperClosed, E::TrajectoryEnd, Some(ArmSide::Right), false, false, true),
                SubtaskId::Reposition => (8, N::Global, false, false, B::None, E::TrajectoryEnd, Some(ArmSide::Left), true, false, false),
                SubtaskId::ReachLeft => (9, N::GlobalToLocal, true, true, B::EndEffectorInFovea, E::NextStepClassifier, Some(ArmSide::Right), true, true, false),
                SubtaskId::PeelLeft => (10, N::LocalToGlobal, true, false, B::GripperClosed, E::TrajectoryEnd, Some(ArmSide::Right), false, false, true),
                // PickCoin (G->L): the paper gives no transition rule; it is the whole task. The
                // demonstrations close the gripper and lift, so it ends once the gripper is closed
                // and the hand has risen with it (the scorer then checks that the coin came along).
                // Boundary: end-effector in the fovea, as GraspNeck.
                SubtaskId::PickCoin => (1, N::GlobalToLocal, true, false, B::EndEffectorInFovea, E::GripperClosedAndLifted, Some(ArmSide::Right), true, false, false),
                // SupportRight/SupportLeft (G->L) end on a local action without closing a gripper,
                // so, like Reach*, an NSC detects the hand-over (paper: "the transition ... requires
                // additional classifiers" when a subtask ends with a reactive action).
                SubtaskId::SupportRight => (1, N::GlobalToLocal, true, true, B::EndEffectorInFovea, E::NextStepClassifier, Some(ArmSide::Right), true, false, false),
                SubtaskId::SupportLeft => (2, N::GlobalToLocal, true, true, B::EndEffectorInFovea, E::NextStepClassifier, Some(ArmSide::Left), true, false, false),
                SubtaskId::Move => (3, N::Global, false, false, B::None, E::TrajectoryEnd, None, true, false, false),
            };
        SubtaskSpec {
            id: self,
            table_index,
            network_type,
            needs_atc,
            needs_nsc,
            boundary,
            end,
            effective_arm: arm,
            repeatable,
            has_hard_to_reach_cases: htr,
            uses_force_torque: ft,
        }
    }
}

/// A task: an ordered sequence of subtasks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskId {
    /// Consecutive banana peeling (10 subtasks incl. the hand-crafted Push*).
    Banana,
    /// Pick a thin coin (or, as a novel object, a memory card) from the table.
    PickCoin,
    /// Support a bowl with both arms and carry it to a tray.
    MoveBowl,
}

/// A task's specification.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct TaskSpec {
    /// Which task.
    pub id: TaskId,
    /// Natural-language description (stored as the LeRobot task string).
    pub description: &'static str,
    /// Its subtasks, in execution order.
    pub subtasks: &'static [SubtaskId],
}

impl TaskId {
    /// Every task.
    pub const ALL: [TaskId; 3] = [TaskId::Banana, TaskId::PickCoin, TaskId::MoveBowl];

    /// The kebab-case name (`banana`, `pick-coin`, `move-bowl`).
    pub fn name(self) -> &'static str {
        match self {
            TaskId::Banana => "banana",
            TaskId::PickCoin => "pick-coin",
            TaskId::MoveBowl => "move-bowl",
        }
    }

    /// The task's specification.
    pub fn spec(self) -> TaskSpec {
        use SubtaskId::*;
        match self {
            TaskId::Banana => TaskSpec {
                id: self,
                description: "peel a banana with two arms",
                subtasks: &[
                    GraspBanana,
                    PickUp,
                    GraspNeck,
                    Push,
                    PeelNeck,
                    ReachRight,
                    PeelRight,
                    Reposition,
                    ReachLeft,
                    PeelLeft,
                ],
            },
            TaskId::PickCoin => TaskSpec {
                id: self,
                description: "pick up a thin coin from the table",
                subtasks: &[PickCoin],
            },
            TaskId::MoveBowl => TaskSpec {
                id: self,
                description: "support a bowl with both arms and move it to the tray",
                subtasks: &[SupportRight, SupportLeft, Move],
            },
        }
    }

    /// Whether `subtask` belongs to this task.
    pub fn contains(self, subtask: SubtaskId) -> bool {
        self.spec().subtasks.contains(&subtask)
    }
}

impl std::fmt::Display for TaskId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for TaskId {
    type Err = TypesError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        TaskId::ALL
            .iter()
            .copied()
            .find(|id| id.name() == s)
            .ok_or_else(|| TypesError::UnknownName {
                what: "task",
                name: s.to_string(),
                expected: TaskId::ALL
                    .iter()
                    .map(|id| id.name())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Table I, row by row: (subtask, network type, ATC, NSC).
    #[test]
    fn table_one() {
        use NetworkType::*;
        use SubtaskId::*;
        let rows = [
            (GraspBanana, Global, false, false),
            (PickUp, Global, false, false),
            (GraspNeck, GlobalToLocal, true, false),
            (Push, HandCrafted, false, false),
            (PeelNeck, LocalToGlobal, true, false),
            (ReachRight, GlobalToLocal, true, true),
            (PeelRight, LocalToGlobal, true, false),
            (Reposition, Global, false, false),
            (ReachLeft, GlobalToLocal, true, true),
            (PeelLeft, LocalToGlobal, true, false),
        ];
        let banana = TaskId::Banana.spec();
        assert_eq!(banana.subtasks.len(), 10);
        for (i, (id, nt, atc, nsc)) in rows.into_iter().enumerate() {
            let s = id.spec();
            assert_eq!(banana.subtasks[i], id);
            assert_eq!(s.table_index as usize, i + 1);
            assert_eq!((s.network_type, s.needs_atc, s.needs_nsc), (nt, atc, nsc), "{id}");
            // ATC exactly where the action type switches.
            assert_eq!(s.needs_atc, matches!(nt, GlobalToLocal | LocalToGlobal), "{id}");
        }
    }

    #[test]
    fn names_roundtrip() {
        for id in SubtaskId::ALL {
            assert_eq!(id.name().parse::<SubtaskId>().unwrap(), *id);
        }
        for t in TaskId::ALL {
            assert_eq!(t.name().parse::<TaskId>().unwrap(), t);
            for s in t.spec().subtasks {
                assert!(t.contains(*s));
            }
        }
        let err = "reach-middle".parse::<SubtaskId>().unwrap_err().to_string();
        assert!(err.contains("reach-right"), "{err}");
    }

    #[test]
    fn boundaries_follow_the_text() {
        assert_eq!(SubtaskId::PeelNeck.spec().boundary, BoundaryCriterion::NeckOpened);
        assert_eq!(
            SubtaskId::PeelLeft.spec().boundary,
            BoundaryCriterion::GripperClosed
        );
        assert_eq!(
            SubtaskId::ReachLeft.spec().boundary,
            BoundaryCriterion::EndEffectorInFovea
        );
        assert!(SubtaskId::PeelRight.spec().uses_force_torque);
        assert!(SubtaskId::ReachRight.spec().has_hard_to_reach_cases);
        assert_eq!(SubtaskId::GraspNeck.spec().end, EndCondition::GripperClosed);
        let label = ActionTypeLabel::from(ActionType::Local);
        assert_eq!(ActionTypeLabel::from_i64(label.to_i64()), Some(label));
    }
}
