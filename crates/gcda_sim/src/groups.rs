//! Collision groups of the bench: which colliders touch which (the table, free objects, each
//! arm's links and fingers, the banana held in the left hand). The bench (`world`), the objects
//! (`objects`, `peel`) and the subtasks' start states (`tasks`) set them on their colliders.

use rapier3d::prelude::Group;
/// The table and floor.
pub const TABLE: Group = Group::GROUP_1;
/// Free objects (coin, bowl, distractors).
pub const OBJECT: Group = Group::GROUP_2;
/// Left arm links and hand.
pub const LINKS_LEFT: Group = Group::GROUP_3;
/// Right arm links and hand.
pub const LINKS_RIGHT: Group = Group::GROUP_4;
/// Left fingers.
pub const FINGERS_LEFT: Group = Group::GROUP_5;
/// Right fingers.
pub const FINGERS_RIGHT: Group = Group::GROUP_6;
/// An object held by the left hand (the banana): ignores the left arm.
pub const HELD_LEFT: Group = Group::GROUP_7;

/// The collision groups of the banana (and its peel strips) held in the left hand: touched by
/// the table, free objects, the right arm and the right fingers, not by the left arm or
/// fingers (the grip joint holds it).
pub const HELD_BANANA: rapier3d::prelude::InteractionGroups = rapier3d::prelude::InteractionGroups::new(
    HELD_LEFT,
    TABLE.union(OBJECT).union(LINKS_RIGHT).union(FINGERS_RIGHT),
    rapier3d::prelude::InteractionTestMode::And,
);
