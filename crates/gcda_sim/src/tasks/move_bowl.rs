//! MoveBowl's Move: both hands, pressed against the bowl's walls as SupportRight and SupportLeft
//! leave them, carry the bowl to the tray and set it down (a global action, Table "PickCoin and
//! MoveBowl": Move (G)).
//!
//! # Start state (SupportLeft's end, built directly)
//! A bowl (outer radius 6-8 cm, walls 5-7 cm high, random colour) standing on the table as in
//! SupportRight/SupportLeft; both hands closed into paddles (tool down, closing axis tangent to
//! the wall) with their pads on the bowl's outer wall at 35-55 % of its height, left and right;
//! the tray (a fixed board 20-24 x 14-18 cm, 8 mm thick, yaw +-0.3 rad, the bowl's colour
//! inverted) lies to its left or right, its near edge 4-7 cm clear of the bowl, up to 4 cm
//! further from or nearer to the camera; a random
//! cloth from the configured backdrop; 0-2 distractors kept off the carry path. The arms' links
//! pass through the bowl (the fingers, the table and objects touch it; see `setup_move`).
//!
//! # The expert (global)
//! Both hands move as one: squeeze 4.5-7.5 mm into the walls (from 0.5 mm clear; the contacts'
//! softness turns it into a few newtons, enough to hold a bowl of ~0.1 kg by friction), lift 4-7 cm over 3-4
//! ticks, a minimum-jerk carry (7-11 ticks, bowed up to 3 cm) to above the tray's centre
//! (+-2 cm), lower over 3-4 ticks until the bowl's bottom is 3 mm above the tray, then release:
//! each hand 2.5 cm out from the wall over two ticks. The operator looks at the bowl, then at the
//! tray while lowering.
//!
//! # Score (no appendix entry; the paper counts the bowl moved to the tray)
//! 1 if the bowl stands upright (axis within 14 deg of vertical) on the tray (its centre at least
//! 1 cm inside the tray's edges, its bottom within 1 cm of the tray's top) and neither hand
//! touches it; else 0.

use super::motion::{hold, min_jerk, pose_of, tool_down};
use super::support::{bowl, bowl_middle};
use super::{Expert, ExpertCommand, Subtask, TaskConfig, TaskSetup, settle, start_world, touching};
use crate::error::SimError;
use crate::groups;
use crate::objects;
use crate::seeds::Salt;
use crate::world::{ArmTarget, World};
use gcda_types::{ArmSide, ArmState, Bimanual};
use rand::Rng;
use rapier3d::prelude::*;

/// Move in the table of subtasks.
pub(crate) struct Move;

impl Subtask for Move {
    fn setup(&self, seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
        setup_move(seed, cfg)
    }

    /// The bowl's middle (the expert looks at the bowl, then at the tray while lowering).
    fn look_point(&self, world: &World) -> Option<Vector> {
        bowl_middle(world)
    }

    /// See the module doc.
    fn score(&self, world: &World) -> f32 {
        let (Some(bowl), Some(tray)) = (world.scene.bowl.as_ref(), world.scene.tray) else {
            return 0.0;
        };
        let Some(body) = world.physics.bodies.get(bowl.body) else {
            return 0.0;
        };
        let upright = (body.rotation() * Vector::Z).z > 0.97;
        let p = body.translation();
        let on_tray = tray.covers(p, 0.01) && (p.z - tray.top_centre_m.z).abs() < 0.01;
        let released = ArmSide::BOTH.iter().all(|&s| {
            world
                .finger_colliders(s)
                .iter()
                .all(|&f| bowl.colliders.iter().all(|&c| !touching(world, f, c)))
        });
        if upright && on_tray && released { 1.0 } else { 0.0 }
    }
}

/// A leg of the carry: both hands follow the same minimum-jerk translation.
#[derive(Debug, Clone, Copy)]
struct Leg {
    ticks: usize,
    to: Vector,
    via: Vector,
}

struct MoveExpert {
    /// The hands' start poses.
    start: Bimanual<Pose>,
    /// Unit vectors from the bowl's axis out to each hand (horizontal).
    out: Bimanual<Vector>,
    squeeze_m: f32,
    /// Offsets of the hands (common translation) at the end of each leg, with its duration.
    legs: Vec<Leg>,
    release_ticks: usize,
    tray_look: Vector,
    k: usize,
    last: Bimanual<ArmTarget>,
}

impl MoveExpert {
    /// The common translation after `k` ticks, and whether the carry is over.
    fn offset(&self, k: usize) -> (Vector, bool) {
        let mut from = Vector::ZERO;
        let mut t0 = 0;
        for leg in &self.legs {
            if k < t0 + leg.ticks {
                let tau = ((k - t0 + 1) as f32 / leg.ticks as f32).clamp(0.0, 1.0);
                let s = min_jerk(tau);
                return (
                    from.lerp(leg.to, s) + leg.via * (std::f32::consts::PI * tau).sin(),
                    false,
                );
            }
            t0 += leg.ticks;
            from = leg.to;
        }
        (from, true)
    }

    fn carry_ticks(&self) -> usize {
        self.legs.iter().map(|l| l.ticks).sum()
    }
}

impl Expert for MoveExpert {
    fn step(&mut self, world: &World) -> ExpertCommand {
        let (c, _, h) = bowl(world);
        let k = self.k;
        self.k += 1;
        let carry = self.carry_ticks();
        let look = if k + 4 >= carry {
            self.tray_look
        } else {
            c + Vector::Z * (0.5 * h)
        };
        if k >= carry + self.release_ticks {
            return ExpertCommand {
                targets: self.last,
                look_at_m: look,
                done: true,
            };
        }
        let (offset, _) = self.offset(k.min(carry.saturating_sub(1)));
        let release = if k >= carry {
            0.025 * ((k - carry + 1) as f32 / self.release_ticks as f32)
        } else {
            0.0
        };
        let target = |side: ArmSide| {
            let s = self.start.get(side);
            let out = *self.out.get(side);
            let squeeze = if k >= carry { 0.0 } else { self.squeeze_m };
            let p = s.translation + offset - out * squeeze + out * release;
            ArmTarget {
                pose: pose_of(p, s.rotation),
                gripper: 1.0,
            }
        };
        self.last = Bimanual::new(target(ArmSide::Left), target(ArmSide::Right));
        ExpertCommand {
            targets: self.last,
            look_at_m: look,
            done: false,
        }
    }
}

fn setup_move(seed: u64, cfg: &TaskConfig) -> Result<TaskSetup, SimError> {
    let mut rng = Salt::MoveScene.rng(seed);
    let table = objects::random_table_in(cfg.backdrop, &mut rng);
    let radius = rng.random_range(0.06..0.08);
    let height = rng.random_range(0.05..0.07);
    let height_frac = rng.random_range(0.35..0.55);
    // The tray to the side (left or right) of the bowl, nearer or further by a few centimetres,
    // its near edge 4-7 cm clear of the bowl (even turned by its largest yaw); the bowl stands
    // on the other side of the centre line, so that neither hand reaches far across: carried
    // 25 cm to the left from the middle, the right arm's nearest IK branch flipped by pi within
    // one tick near the end of the carry and flung the bowl (4 of 50 episodes).
    let side_sign: f32 = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let xy = [
        -side_sign * rng.random_range(0.02..0.10),
        rng.random_range(0.04..0.16),
    ];
    let tray_yaw: f32 = rng.random_range(-0.3..0.3);
    let tray_half = [rng.random_range(0.10..0.12), rng.random_range(0.07..0.09), 0.004];
    let reach = tray_half[0] * tray_yaw.cos() + tray_half[1] * tray_yaw.sin().abs();
    let tray_xy = [
        xy[0] + side_sign * (radius + reach + rng.random_range(0.04..0.07)),
        xy[1] + rng.random_range(-0.04..0.04),
    ];
    let paddle_yaw = std::f32::consts::FRAC_PI_2;
    // Closed fingers form a paddle whose face towards the wall is the fingers' width (half
    // extent y) from the TCP; start 0.5 mm clear of the wall (the squeeze then presses in).
    let face = cfg.world.gripper.left.finger_half_extents_m[1];
    let at_wall = |s: f32| ArmState {
        pose: tool_down(
            [xy[0] + s * (radius + face + 0.0005), xy[1], height_frac * height],
            paddle_yaw,
        ),
        gripper: 1.0,
    };
    let init = Bimanual::new(at_wall(-1.0), at_wall(1.0));
    let mut world = start_world(cfg, seed, Salt::MoveWorld, &init, table)?;
    // Rapier's default contact softness here, unlike the banana worlds' stiff grip contacts
    // (`super::GRIP_CONTACT_HZ`): the paddles hold the bowl by a position squeeze, and softer
    // contacts widen the squeeze that holds it without popping it out (measured over 50
    // episodes of seeds 7007/8008/9009: 0.98/1.00/0.98 at the default and 4.5-7.5 mm, against
    // 0.96/0.98/0.92 with the stiff contacts at their best squeeze, 3-5 mm).
    let bowl_rgb = [
        rng.random_range(40..220),
        rng.random_range(40..220),
        rng.random_range(40..220),
    ];
    // The tray's colour: the bowl's complement, so that the two never look alike.
    let tray_rgb = bowl_rgb.map(|c| 255 - c);
    let bowl_obj = objects::add_bowl(&mut world.physics, xy, radius, height, bowl_rgb);
    // The arms' links pass through the bowl here (the fingers, the table and objects touch it):
    // with both paddles at the walls' mid-height, the capsules standing in for the right arm's
    // links (radius 30-55 mm along the DH segments, coarser than the UR5's shell) overlap the
    // bowl's near wall in some start states and kicked it 3.6-4.7 cm away before the first tick
    // (measured: 4 of 6 episodes; with this, 6 of 6 carried).
    let g = InteractionGroups::new(
        groups::OBJECT,
        groups::TABLE | groups::OBJECT | groups::FINGERS_LEFT | groups::FINGERS_RIGHT,
        InteractionTestMode::And,
    );
    for &c in &bowl_obj.colliders {
        if let Some(col) = world.physics.colliders.get_mut(c) {
            col.set_collision_groups(g);
        }
    }
    world.scene.bowl = Some(bowl_obj);
    world.scene.tray = Some(objects::add_tray(
        &mut world.physics,
        tray_xy,
        tray_yaw,
        tray_half,
        tray_rgb,
    ));
    let n_d = rng.random_range(cfg.distractors[0].min(2)..=cfg.distractors[1].min(2));
    let mid = [0.5 * (xy[0] + tray_xy[0]), 0.5 * (xy[1] + tray_xy[1])];
    let avoid = [xy, tray_xy, mid, [-0.32, -0.05], [0.32, -0.05]];
    world.scene.distractors = objects::add_distractors(&mut world.physics, n_d, &avoid, 0.13, &mut rng);
    settle(&mut world, &init)?;
    let start = Bimanual::from_fn(|s| world.tool_iso(s));
    let out = Bimanual::new(-Vector::X, Vector::X);
    let lift = rng.random_range(0.04..0.07);
    let (c, _, _) = bowl(&world);
    let tray_top = world.scene.tray.map_or(Vector::ZERO, |t| t.top_centre_m);
    let aim = Vector::new(
        tray_top.x + rng.random_range(-0.02..0.02),
        tray_top.y + rng.random_range(-0.02..0.02),
        0.0,
    );
    // The bowl's bottom sits at the table (z ~ 0); over the tray it must come down to 3 mm above
    // the tray's top.
    let shift = Vector::new(aim.x - c.x, aim.y - c.y, 0.0);
    let down_to = tray_top.z + 0.003;
    let legs = vec![
        Leg {
            ticks: rng.random_range(3..=4),
            to: Vector::Z * lift,
            via: Vector::ZERO,
        },
        Leg {
            ticks: rng.random_range(7..=11),
            to: shift + Vector::Z * lift,
            via: Vector::Z * rng.random_range(0.0..0.03),
        },
        Leg {
            ticks: rng.random_range(3..=4),
            to: shift + Vector::Z * down_to,
            via: Vector::ZERO,
        },
    ];
    let expert = MoveExpert {
        start,
        out,
        squeeze_m: rng.random_range(0.0045..0.0075),
        legs,
        release_ticks: 2,
        tray_look: tray_top,
        k: 0,
        last: Bimanual::from_fn(|s| hold(&world, s)),
    };
    Ok(TaskSetup::new(world, expert, ArmSide::Right, c))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn legs_end_where_they_say() {
        let e = MoveExpert {
            start: Bimanual::new(Pose::IDENTITY, Pose::IDENTITY),
            out: Bimanual::new(-Vector::X, Vector::X),
            squeeze_m: 0.002,
            legs: vec![
                Leg {
                    ticks: 2,
                    to: Vector::Z,
                    via: Vector::ZERO,
                },
                Leg {
                    ticks: 3,
                    to: Vector::X,
                    via: Vector::Y,
                },
            ],
            release_ticks: 2,
            tray_look: Vector::ZERO,
            k: 0,
            last: Bimanual::new(
                ArmTarget::from(ArmState::default()),
                ArmTarget::from(ArmState::default()),
            ),
        };
        assert!((e.offset(1).0 - Vector::Z).length() < 1e-6);
        assert!((e.offset(4).0 - Vector::X).length() < 1e-5);
        assert!(e.offset(5).1);
        assert_eq!(e.carry_ticks(), 5);
    }
}
