//! Arms are named, never indexed: [`ArmSide`] and the pair container [`Bimanual`].

use serde::{Deserialize, Serialize};

/// One of the two UR5 arms. The encodings of the paper always list the left arm first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArmSide {
    /// The left arm (holds the banana).
    Left,
    /// The right arm (peels; carries the wrist force/torque sensor).
    Right,
}

impl ArmSide {
    /// Both sides in encoding order (left first).
    pub const BOTH: [ArmSide; 2] = [ArmSide::Left, ArmSide::Right];

    /// The lower-case name, used in column names (`left_x`, `right_gripper`).
    pub fn name(self) -> &'static str {
        match self {
            ArmSide::Left => "left",
            ArmSide::Right => "right",
        }
    }

    /// The other arm.
    pub fn other(self) -> ArmSide {
        match self {
            ArmSide::Left => ArmSide::Right,
            ArmSide::Right => ArmSide::Left,
        }
    }
}

/// A value per arm, left and right.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Bimanual<T> {
    /// The left arm's value.
    pub left: T,
    /// The right arm's value.
    pub right: T,
}

impl<T> Bimanual<T> {
    /// Builds a pair from its two values.
    pub fn new(left: T, right: T) -> Self {
        Self { left, right }
    }

    /// The value of one arm.
    pub fn get(&self, side: ArmSide) -> &T {
        match side {
            ArmSide::Left => &self.left,
            ArmSide::Right => &self.right,
        }
    }

    /// The value of one arm, mutably.
    pub fn get_mut(&mut self, side: ArmSide) -> &mut T {
        match side {
            ArmSide::Left => &mut self.left,
            ArmSide::Right => &mut self.right,
        }
    }

    /// Applies `f` to both values (left first).
    pub fn map<U>(self, mut f: impl FnMut(ArmSide, T) -> U) -> Bimanual<U> {
        Bimanual {
            left: f(ArmSide::Left, self.left),
            right: f(ArmSide::Right, self.right),
        }
    }

    /// Builds a pair by calling `f` for each side (left first).
    pub fn from_fn(mut f: impl FnMut(ArmSide) -> T) -> Self {
        Bimanual {
            left: f(ArmSide::Left),
            right: f(ArmSide::Right),
        }
    }

    /// Iterates `(side, value)` left first.
    pub fn iter(&self) -> impl Iterator<Item = (ArmSide, &T)> {
        [(ArmSide::Left, &self.left), (ArmSide::Right, &self.right)].into_iter()
    }
}
