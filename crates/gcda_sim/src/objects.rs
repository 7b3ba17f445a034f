//! Task objects and their per-episode variation: thin objects (coin, memory card), the banana with
//! its neck, distractors and the table cloth.
//!
//! Thin objects spawn with a 0.5 mm gap above the table (spawned touching, rapier lets them sink
//! through). The banana is a chain of capsules along a circular arc (length, curvature,
//! thickness, colour and sugar spots vary), with a neck capsule at its top end. It is held by the
//! left hand through a fixed joint (the state after PickUp). The neck breaks when the right
//! fingers squeeze it harder than its crush force for 10 ms; the pulp (the banana body) breaks
//! when a right finger presses it harder than its crush force for 10 ms (only where a task sets
//! that force: the peeling subtasks). Peel strips on the banana are in [`crate::peel`].
//!
//! In PeelNeck the neck is a body of its own on a bending joint that snaps open
//! ([`Banana::neck_hinge`], [`crate::peel::hinge_neck`]); every other subtask keeps the neck a
//! collider of the banana body (`neck_hinge` is `None` and nothing below changes for them).

use crate::groups;
use crate::peel_state::{NeckHinge, PeelStrip, StripId};
use crate::render::{Material, Pattern};
use gcda_types::{ArmSide, Bimanual};
use rand::Rng;
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

/// Which thin object PickCoin uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ThinKind {
    /// A coin (radius 10-13 mm, 1.8-2.4 mm thick).
    Coin,
    /// A novel object: an SD memory card (32 x 24 x 2.1 mm).
    MemoryCard,
}

/// A thin object lying on the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThinObject {
    /// Its kind.
    pub kind: ThinKind,
    /// Its body.
    pub body: RigidBodyHandle,
    /// Its collider.
    pub collider: ColliderHandle,
    /// Half thickness, metres.
    pub half_thickness_m: f32,
    /// Yaw on the table, radians (the card's long side; irrelevant for a coin).
    pub yaw_rad: f32,
}

/// The banana.
#[derive(Debug, Clone, PartialEq)]
pub struct Banana {
    /// Its shape (the body frame of [`BananaShape::axis_at`] is the body's frame).
    pub shape: BananaShape,
    /// The banana body (all capsules and the neck are its colliders).
    pub body: RigidBodyHandle,
    /// The neck collider.
    pub neck: ColliderHandle,
    /// Neck tip in the banana frame, metres.
    pub neck_tip_local: Vector,
    /// Unit neck axis in the banana frame, pointing out of the tip.
    pub neck_axis_local: Vector,
    /// Neck radius, metres.
    pub neck_radius_m: f32,
    /// Neck length, metres.
    pub neck_length_m: f32,
    /// Squeezing force above which the neck breaks, newtons.
    pub crush_force_n: f32,
    /// Whether the neck has broken.
    pub neck_broken: bool,
    /// Consecutive substeps squeezed above the crush force.
    squeeze_substeps: u32,
    /// Largest squeeze seen, newtons.
    pub max_squeeze_n: f32,
    /// The body's capsule colliders (the pulp under the peel).
    pub body_colliders: Vec<ColliderHandle>,
    /// A right finger pressing the pulp harder than this for 10 ms breaks it, newtons (infinite:
    /// never; GraspNeck keeps it so).
    pub pulp_crush_force_n: f32,
    /// Whether the pulp has broken.
    pub pulp_broken: bool,
    /// Consecutive substeps pressed above the pulp crush force.
    pulp_substeps: u32,
    /// Largest finger force on the pulp seen, newtons.
    pub max_pulp_force_n: f32,
    /// The neck and its strip were peeled off before the episode (the neck collider is removed).
    pub neck_peeled: bool,
    /// PeelNeck: the neck as its own body on a bending, breakable joint (`None`: the neck is a
    /// collider of the banana body).
    pub neck_hinge: Option<NeckHinge>,
}

impl Banana {
    /// The middle of the neck in the world frame (where GraspNeck's operator looks).
    pub fn neck_centre_in_world(&self, physics: &PhysicsWorld) -> Option<Vector> {
        let (tip, axis) = self.neck_in_world(physics)?;
        Some(tip - axis * (0.5 * self.neck_length_m))
    }

    /// The point on the banana's axis halfway along its length, world frame (where PickUp's
    /// operator looks).
    pub fn middle_in_world(&self, physics: &PhysicsWorld) -> Option<Vector> {
        let body = physics.bodies.get(self.body)?;
        Some(
            body.position()
                .transform_point(self.shape.axis_at(0.5 * self.shape.length_m).0),
        )
    }

    /// Neck tip and axis in the world frame (PeelNeck: of the neck body, bent as it is).
    pub fn neck_in_world(&self, physics: &PhysicsWorld) -> Option<(Vector, Vector)> {
        let body = self.neck_hinge.as_ref().map_or(self.body, |h| h.body);
        let b = physics.bodies.get(body)?;
        let p = b.position();
        Some((
            p.transform_point(self.neck_tip_local),
            p.rotation * self.neck_axis_local,
        ))
    }

    /// The neck's base (where its capsule starts, on the banana's axis) in the banana frame.
    pub fn neck_base_local(&self) -> Vector {
        self.neck_tip_local - self.neck_axis_local * self.neck_length_m
    }

    /// Whether the neck has been opened (PeelNeck: its core snapped; false without a hinge).
    pub fn neck_opened(&self) -> bool {
        self.neck_hinge.as_ref().is_some_and(|h| h.opened)
    }
}

/// The objects of the current task.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scene {
    /// PickCoin's coin or memory card.
    pub thin: Option<ThinObject>,
    /// The banana.
    pub banana: Option<Banana>,
    /// Distractor bodies.
    pub distractors: Vec<RigidBodyHandle>,
    /// MoveBowl's bowl.
    pub bowl: Option<Bowl>,
    /// MoveBowl's tray (Move puts the bowl on it).
    pub tray: Option<Tray>,
    /// Peel strips on the banana (empty unless a peeling subtask added them).
    pub strips: Vec<PeelStrip>,
    /// The table top's collider (set by [`crate::World::new`]).
    pub table: Option<ColliderHandle>,
    /// Hardest press of any finger of each arm on the table top since the episode began,
    /// newtons (GraspBanana's "collides with the table").
    pub table_press_n: Bimanual<f32>,
}

impl Scene {
    /// The strip `id`, if the banana has it.
    pub fn strip(&self, id: StripId) -> Option<&PeelStrip> {
        self.strips.iter().find(|s| s.id == id)
    }
}

/// A bowl: a flat bottom and a ring of wall segments (a polygonal cylinder, open at the top).
#[derive(Debug, Clone, PartialEq)]
pub struct Bowl {
    /// Its body.
    pub body: RigidBodyHandle,
    /// All its colliders.
    pub colliders: Vec<ColliderHandle>,
    /// Outer radius, metres.
    pub radius_m: f32,
    /// Wall height, metres.
    pub height_m: f32,
}

/// A tray: a flat board lying on the table (fixed: the bowl is far lighter).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tray {
    /// Its collider (on the ground body).
    pub collider: ColliderHandle,
    /// Centre of its top face, world frame.
    pub top_centre_m: Vector,
    /// Half extents of the board (x, y, thickness / 2), metres.
    pub half_extents_m: [f32; 3],
    /// Yaw on the table, radians.
    pub yaw_rad: f32,
}

impl Tray {
    /// Whether the world point `p` lies over the tray's top face, at least `margin_m` inside its
    /// edges.
    pub fn covers(&self, p: Vector, margin_m: f32) -> bool {
        let d = Rotation::from_rotation_z(-self.yaw_rad) * (p - self.top_centre_m);
        d.x.abs() <= self.half_extents_m[0] - margin_m && d.y.abs() <= self.half_extents_m[1] - margin_m
    }
}

/// Adds a tray (fixed board, `half_extents_m`) lying on the table at `xy_m`, turned by `yaw_rad`.
pub fn add_tray(
    physics: &mut PhysicsWorld,
    xy_m: [f32; 2],
    yaw_rad: f32,
    half_extents_m: [f32; 3],
    rgb: [u8; 3],
) -> Tray {
    let ground = physics.insert_body(RigidBodyBuilder::fixed());
    let [hx, hy, hz] = half_extents_m;
    let collider = physics.insert_collider(
        ColliderBuilder::cuboid(hx, hy, hz)
            .translation(Vector::new(xy_m[0], xy_m[1], hz))
            .rotation(Vector::new(0.0, 0.0, yaw_rad))
            .friction(0.8)
            .collision_groups(object_groups())
            .user_data(Material::plain(rgb).to_user_data()),
        Some(ground),
    );
    Tray {
        collider,
        top_centre_m: Vector::new(xy_m[0], xy_m[1], 2.0 * hz),
        half_extents_m,
        yaw_rad,
    }
}

/// Adds a bowl standing on the table at `xy_m`.
pub fn add_bowl(
    physics: &mut PhysicsWorld,
    xy_m: [f32; 2],
    radius_m: f32,
    height_m: f32,
    rgb: [u8; 3],
) -> Bowl {
    let body = physics.insert_body(
        RigidBodyBuilder::dynamic()
            .translation(Vector::new(xy_m[0], xy_m[1], 0.0005))
            .linear_damping(0.5)
            .angular_damping(1.0),
    );
    let mat = Material::plain(rgb).to_user_data();
    let wall_t = 0.004;
    let mut colliders = vec![
        physics.insert_collider(
            ColliderBuilder::cylinder(0.003, radius_m - wall_t)
                .rotation(Vector::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0))
                .translation(Vector::new(0.0, 0.0, 0.003))
                .density(600.0)
                .friction(0.8)
                .collision_groups(object_groups())
                .user_data(mat),
            Some(body),
        ),
    ];
    let n = 16;
    let half_len = radius_m * (std::f32::consts::PI / n as f32).tan() + 0.001;
    for k in 0..n {
        let a = std::f32::consts::TAU * k as f32 / n as f32;
        let c = Vector::new(
            (radius_m - 0.5 * wall_t) * a.cos(),
            (radius_m - 0.5 * wall_t) * a.sin(),
            0.5 * height_m,
        );
        colliders.push(
            physics.insert_collider(
                ColliderBuilder::cuboid(0.5 * wall_t, half_len, 0.5 * height_m)
                    .translation(c)
                    .rotation(Vector::new(0.0, 0.0, a))
                    .density(600.0)
                    .friction(0.8)
                    .collision_groups(object_groups())
                    .user_data(mat),
                Some(body),
            ),
        );
    }
    Bowl {
        body,
        colliders,
        radius_m,
        height_m,
    }
}

/// Squeeze above the crush force must last this many substeps to break the neck.
const CRUSH_SUBSTEPS: u32 = 5;

impl Scene {
    /// Called after every physics substep: breakable parts check their forces.
    pub fn after_substep(
        &mut self,
        physics: &mut PhysicsWorld,
        fingers: &Bimanual<[ColliderHandle; 2]>,
        dt: f32,
    ) {
        if let Some(banana) = self.banana.as_mut() {
            let fr = fingers.get(ArmSide::Right);
            if !banana.neck_broken && !banana.neck_peeled {
                let push = |f: ColliderHandle| -> f32 {
                    physics
                        .contact_pair(f, banana.neck)
                        .map(|p| p.total_impulse_magnitude() / dt)
                        .unwrap_or(0.0)
                };
                let squeeze = push(fr[0]).min(push(fr[1]));
                banana.max_squeeze_n = banana.max_squeeze_n.max(squeeze);
                if squeeze > banana.crush_force_n {
                    banana.squeeze_substeps += 1;
                } else {
                    banana.squeeze_substeps = 0;
                }
                if banana.squeeze_substeps >= CRUSH_SUBSTEPS {
                    banana.neck_broken = true;
                    if let Some(c) = physics.colliders.get_mut(banana.neck) {
                        c.user_data = Material::plain([70, 45, 20]).to_user_data();
                        // A crushed neck is soft: it no longer resists the fingers.
                        c.set_collision_groups(InteractionGroups::new(
                            groups::HELD_LEFT,
                            Group::NONE,
                            InteractionTestMode::And,
                        ));
                    }
                }
            }
            if banana.pulp_crush_force_n.is_finite() && !banana.pulp_broken {
                // The hardest press of one finger of either hand on the pulp (all body capsules
                // together; the left fingers touch it only when the banana is not in a rigid
                // grip, GraspBanana and PickUp).
                let press = fr
                    .iter()
                    .chain(fingers.get(ArmSide::Left).iter())
                    .map(|&f| {
                        banana
                            .body_colliders
                            .iter()
                            .filter_map(|&c| physics.contact_pair(f, c))
                            .map(|p| p.total_impulse_magnitude() / dt)
                            .sum::<f32>()
                    })
                    .fold(0.0f32, f32::max);
                banana.max_pulp_force_n = banana.max_pulp_force_n.max(press);
                if press > banana.pulp_crush_force_n {
                    banana.pulp_substeps += 1;
                } else {
                    banana.pulp_substeps = 0;
                }
                if banana.pulp_substeps >= CRUSH_SUBSTEPS {
                    banana.pulp_broken = true;
                }
            }
        }
        if let Some(banana) = self.banana.as_mut() {
            let body = banana.body;
            if let Some(hinge) = banana.neck_hinge.as_mut() {
                let neck_strip = self.strips.iter().find(|s| s.id == StripId::Neck);
                hinge.after_substep(physics, body, neck_strip, dt);
            }
        }
        for strip in &mut self.strips {
            strip.after_substep(physics, dt);
        }
        if let Some(table) = self.table {
            for side in ArmSide::BOTH {
                let press = fingers
                    .get(side)
                    .iter()
                    .filter_map(|&f| physics.contact_pair(f, table))
                    .map(|p| p.total_impulse_magnitude() / dt)
                    .fold(0.0f32, f32::max);
                let m = self.table_press_n.get_mut(side);
                *m = m.max(press);
            }
        }
    }
}

/// Which set of table cloths a scene draws from: the paper's robustness experiment trains on
/// known backgrounds and tests on novel ones as well.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Backdrop {
    /// The cloths demonstrations are recorded on: six muted colours (+-15 per channel), plain or
    /// checkered (30-80 mm cells).
    #[default]
    Known,
    /// Cloths no demonstration shows: six saturated or extreme colours (red, teal, purple,
    /// orange, off-white, near-black; +-15 per channel), plain or striped (15-50 mm diagonal
    /// stripes, a pattern no known cloth has).
    Novel,
}

/// A table cloth from `backdrop`'s set.
pub fn random_table_in(backdrop: Backdrop, rng: &mut impl Rng) -> Material {
    match backdrop {
        Backdrop::Known => random_table(rng),
        Backdrop::Novel => {
            // Each at least 155 (L1) from every known colour, so that with both jitters no
            // novel cloth comes within 65 of a known one (`tests/backdrop.rs`).
            let palette = [
                [200, 40, 40],
                [10, 170, 160],
                [130, 30, 190],
                [230, 140, 20],
                [235, 235, 225],
                [30, 30, 35],
            ];
            let rgb = jittered(palette[rng.random_range(0..palette.len())], rng);
            let pattern = if rng.random_bool(0.5) {
                Pattern::Stripes {
                    width_mm: rng.random_range(15..=50),
                }
            } else {
                Pattern::Plain
            };
            Material { rgb, pattern }
        }
    }
}

fn jittered(rgb: [u8; 3], rng: &mut impl Rng) -> [u8; 3] {
    let jitter = |c: u8, j: i32| (c as i32 + j).clamp(0, 255) as u8;
    [
        jitter(rgb[0], rng.random_range(-15..=15)),
        jitter(rgb[1], rng.random_range(-15..=15)),
        jitter(rgb[2], rng.random_range(-15..=15)),
    ]
}

/// A table cloth of the known set ([`Backdrop::Known`]): a random colour, plain or checkered.
pub fn random_table(rng: &mut impl Rng) -> Material {
    let palette = [
        [150, 120, 90],
        [120, 125, 130],
        [90, 110, 140],
        [130, 150, 110],
        [170, 160, 150],
        [100, 80, 70],
    ];
    let rgb = jittered(palette[rng.random_range(0..palette.len())], rng);
    let pattern = if rng.random_bool(0.5) {
        Pattern::Checker {
            cell_mm: rng.random_range(30..=80),
        }
    } else {
        Pattern::Plain
    };
    Material { rgb, pattern }
}

fn object_groups() -> InteractionGroups {
    InteractionGroups::new(groups::OBJECT, Group::ALL, InteractionTestMode::And)
}

/// Adds a thin object at `(x, y)` on the table.
pub fn add_thin(
    physics: &mut PhysicsWorld,
    kind: ThinKind,
    xy_m: [f32; 2],
    yaw_rad: f32,
    rng: &mut impl Rng,
) -> ThinObject {
    let (collider, half_t, density, material) = match kind {
        ThinKind::Coin => {
            let r = rng.random_range(0.010..0.013);
            let ht = rng.random_range(0.0009..0.0012);
            let shades = [[205, 160, 60], [190, 190, 195], [180, 110, 70]];
            let rgb = shades[rng.random_range(0..shades.len())];
            // A 24-sided prism rather than a cylinder: a flat finger pad then touches a facet over
            // an area (several contact points), which gives the pinch torsional friction; a
            // single-point rim contact lets the coin pivot out of the fingers.
            let pts: Vec<Vector> = (0..48)
                .map(|i| {
                    let a = std::f32::consts::TAU * (i / 2) as f32 / 24.0;
                    Vector::new(r * a.cos(), r * a.sin(), if i % 2 == 0 { ht } else { -ht })
                })
                .collect();
            let shape = ColliderBuilder::convex_hull(&pts).unwrap_or_else(|| {
                ColliderBuilder::cylinder(ht, r).rotation(Vector::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0))
            });
            (shape, ht, 8000.0, Material::plain(rgb))
        }
        ThinKind::MemoryCard => (
            ColliderBuilder::cuboid(0.016, 0.012, 0.00105),
            0.00105,
            2000.0,
            Material {
                rgb: [35, 60, 150],
                pattern: Pattern::Stripes { width_mm: 6 },
            },
        ),
    };
    let body = physics.insert_body(
        RigidBodyBuilder::dynamic()
            .translation(Vector::new(xy_m[0], xy_m[1], half_t + 0.0005))
            .rotation(Vector::new(0.0, 0.0, yaw_rad)),
    );
    let collider = physics.insert_collider(
        collider
            .density(density)
            .friction(1.0)
            .collision_groups(object_groups())
            .user_data(material.to_user_data()),
        Some(body),
    );
    ThinObject {
        kind,
        body,
        collider,
        half_thickness_m: half_t,
        yaw_rad,
    }
}

/// Most placement draws per distractor, so that 7 distractors (the paper's robustness
/// experiments) place reliably: rejection sampling on the 0.7 x 0.4 m area with 9-12 cm clearance
/// fills well under half of it at 7 objects plus the avoided points. 30 draws place 7 in every
/// scene of `tests/distractors.rs`; the bound is a margin, and a scene whose distractors each fit
/// within 30 draws is the same under any bound of 30 or more.
const PLACEMENT_TRIES: usize = 2000;

/// Adds `n` distractor objects on the table, kept at least `clear_m` from each point in `avoid`
/// and from each other. A distractor that finds no free spot in `PLACEMENT_TRIES` (2,000) draws is left
/// out (not seen with up to 7 in any simulated subtask: `tests/distractors.rs`).
pub fn add_distractors(
    physics: &mut PhysicsWorld,
    n: usize,
    avoid: &[[f32; 2]],
    clear_m: f32,
    rng: &mut impl Rng,
) -> Vec<RigidBodyHandle> {
    let mut out = Vec::with_capacity(n);
    let mut placed: Vec<[f32; 2]> = avoid.to_vec();
    for _ in 0..n {
        let mut xy = [0.0f32; 2];
        let mut ok = false;
        for _ in 0..PLACEMENT_TRIES {
            xy = [rng.random_range(-0.35..0.35), rng.random_range(-0.05..0.35)];
            if placed
                .iter()
                .all(|p| ((p[0] - xy[0]).powi(2) + (p[1] - xy[1]).powi(2)).sqrt() > clear_m)
            {
                ok = true;
                break;
            }
        }
        if !ok {
            continue;
        }
        placed.push(xy);
        let rgb = [
            rng.random_range(30..230),
            rng.random_range(30..230),
            rng.random_range(30..230),
        ];
        let pattern = if rng.random_bool(0.3) {
            Pattern::Stripes {
                width_mm: rng.random_range(4..12),
            }
        } else {
            Pattern::Plain
        };
        let (shape, hz) = match rng.random_range(0..3) {
            0 => {
                let h = rng.random_range(0.01..0.03);
                (
                    ColliderBuilder::cuboid(rng.random_range(0.01..0.03), rng.random_range(0.01..0.03), h),
                    h,
                )
            }
            1 => {
                let h = rng.random_range(0.01..0.04);
                (
                    ColliderBuilder::cylinder(h, rng.random_range(0.01..0.025)).rotation(Vector::new(
                        std::f32::consts::FRAC_PI_2,
                        0.0,
                        0.0,
                    )),
                    h,
                )
            }
            _ => {
                let r = rng.random_range(0.012..0.025);
                (ColliderBuilder::ball(r), r)
            }
        };
        let body = physics.insert_body(
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(xy[0], xy[1], hz + 0.001))
                .rotation(Vector::new(0.0, 0.0, rng.random_range(-3.0..3.0)))
                .linear_damping(0.5)
                .angular_damping(2.0),
        );
        physics.insert_collider(
            shape
                .density(400.0)
                .friction(0.8)
                .collision_groups(object_groups())
                .user_data(Material { rgb, pattern }.to_user_data()),
            Some(body),
        );
        out.push(body);
    }
    out
}

/// Shape parameters of one banana.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BananaShape {
    /// Arc length of the body, metres.
    pub length_m: f32,
    /// Radius of curvature of the body's axis, metres.
    pub curvature_radius_m: f32,
    /// Largest body radius, metres.
    pub thickness_m: f32,
    /// Peel colour.
    pub rgb: [u8; 3],
    /// Percentage of 8 mm cells with a sugar spot.
    pub spots_pct: u8,
    /// Spot pattern seed.
    pub spot_seed: u32,
    /// Neck length, metres.
    pub neck_length_m: f32,
    /// Neck radius, metres.
    pub neck_radius_m: f32,
    /// Squeezing force that breaks the neck, newtons.
    pub crush_force_n: f32,
}

impl BananaShape {
    /// A random banana.
    pub fn random(rng: &mut impl Rng) -> Self {
        let ripeness: f32 = rng.random_range(0.0..1.0);
        let rgb = [
            (200.0 + 45.0 * ripeness) as u8,
            (215.0 - 15.0 * ripeness) as u8,
            (70.0 - 30.0 * ripeness) as u8,
        ];
        Self {
            length_m: rng.random_range(0.16..0.22),
            curvature_radius_m: rng.random_range(0.18..0.32),
            thickness_m: rng.random_range(0.015..0.019),
            rgb,
            spots_pct: (ripeness * 30.0) as u8,
            spot_seed: rng.random(),
            neck_length_m: rng.random_range(0.025..0.035),
            neck_radius_m: rng.random_range(0.0055..0.007),
            crush_force_n: rng.random_range(8.0..10.0),
        }
    }

    /// Radius of the body capsule that covers arc length `s` (the body is six capsules, thickest
    /// in the middle), metres.
    pub fn radius_at(&self, s: f32) -> f32 {
        const N: f32 = 6.0;
        let k = (s / self.length_m * N).floor().clamp(0.0, N - 1.0);
        let mid = (k + 0.5) / N;
        self.thickness_m * (0.55 + 0.45 * (std::f32::consts::PI * mid).sin())
    }

    /// Point and unit tangent of the body axis at arc length `s` (banana frame: the bottom end at
    /// the origin, growing along `+z`, bending towards `+x`).
    pub fn axis_at(&self, s: f32) -> (Vector, Vector) {
        let r = self.curvature_radius_m;
        let th = s / r;
        (
            Vector::new(r * (1.0 - th.cos()), 0.0, r * th.sin()),
            Vector::new(th.sin(), 0.0, th.cos()),
        )
    }
}

/// Adds a banana whose body frame is `pose` (see [`BananaShape::axis_at`]) as a dynamic body.
pub fn add_banana(physics: &mut PhysicsWorld, shape: &BananaShape, pose: Pose) -> Banana {
    let body = physics.insert_body(
        RigidBodyBuilder::dynamic()
            .pose(pose)
            .angular_damping(2.0)
            .linear_damping(1.0),
    );
    let held = groups::HELD_BANANA;
    let peel = Material {
        rgb: shape.rgb,
        pattern: Pattern::Spots {
            seed: shape.spot_seed,
            density_pct: shape.spots_pct,
        },
    };
    let n = 6;
    let mut body_colliders = Vec::with_capacity(n);
    for k in 0..n {
        let s0 = shape.length_m * k as f32 / n as f32;
        let s1 = shape.length_m * (k + 1) as f32 / n as f32;
        let (a, _) = shape.axis_at(s0);
        let (b, _) = shape.axis_at(s1);
        let radius = shape.radius_at(0.5 * (s0 + s1));
        body_colliders.push(
            physics.insert_collider(
                ColliderBuilder::capsule_from_endpoints(a, b, radius)
                    .density(950.0)
                    .friction(1.0)
                    .collision_groups(held)
                    .user_data(peel.to_user_data()),
                Some(body),
            ),
        );
    }
    let (top, tangent) = shape.axis_at(shape.length_m);
    let tip = top + tangent * (shape.neck_length_m + shape.thickness_m * 0.3);
    let neck_start = top + tangent * (shape.thickness_m * 0.3);
    let neck_rgb = [
        (shape.rgb[0] as f32 * 0.55) as u8,
        (shape.rgb[1] as f32 * 0.6) as u8,
        (shape.rgb[2] as f32 * 0.5 + 20.0) as u8,
    ];
    let neck = physics.insert_collider(
        ColliderBuilder::capsule_from_endpoints(
            neck_start,
            tip - tangent * shape.neck_radius_m,
            shape.neck_radius_m,
        )
        .density(950.0)
        .friction(1.2)
        .collision_groups(held)
        .user_data(Material::plain(neck_rgb).to_user_data()),
        Some(body),
    );
    Banana {
        shape: *shape,
        body,
        neck,
        neck_tip_local: tip,
        neck_axis_local: tangent,
        neck_radius_m: shape.neck_radius_m,
        neck_length_m: shape.neck_length_m,
        crush_force_n: shape.crush_force_n,
        neck_broken: false,
        squeeze_substeps: 0,
        max_squeeze_n: 0.0,
        body_colliders,
        pulp_crush_force_n: f32::INFINITY,
        pulp_broken: false,
        pulp_substeps: 0,
        max_pulp_force_n: 0.0,
        neck_peeled: false,
        neck_hinge: None,
    }
}
