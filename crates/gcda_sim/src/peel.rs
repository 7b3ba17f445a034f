//! Peel strips on the banana and how they tear.
//!
//! # The model
//! A strip (neck, right or left) is a chain of a few thin rigid boxes lying on the banana's
//! surface along its length, from just below the neck (segment 0, the top) down to 40 % of the
//! banana's length (the last segment, the strip's *bottom*). Each segment is a dynamic
//! body held by two kinds of fixed joints:
//!
//! - a **base** joint to the banana body (the peel's adhesion to the pulp), which tears when the
//!   magnitude of its linear force exceeds the strip's *peel force*;
//! - a **link** joint to the next segment down (the peel itself), which tears when the load
//!   *across* the strip (the joint frame's x axis: sideways, tangent to the banana's surface)
//!   exceeds the strip's *shear force*, or when the total load exceeds its *tension force*.
//!
//! The paper is silent on the mechanics; these choices make the appendix's outcomes physical:
//! a pull roughly along the banana axis (downwards, away from the neck, in the plane of the
//! strip's length and the surface normal) loads the links along the strip, which they carry
//! (`tension = 3.5-4.5 x peel`, peel 1.8-2.6 N), so the base joints give one after another and the strip peels
//! off segment after segment ("entirely torn"); a sideways pull loads the first link across the
//! strip, and since `shear = 0.5-0.65 x peel` it breaks before the next base joint peels: the
//! strip tears half-way and its bottom stays attached. Forces are read after every physics
//! substep from the joints' solver impulses (`ImpulseJoint::impulses`, linear part in the joint's
//! first frame) divided by the step; a joint over its threshold is removed at once. Segments and
//! joints are visited in a fixed order, so tearing is deterministic. Thresholds vary per episode.
//!
//! Strips do not collide with the banana body or with each other (they share the banana's
//! collision group), so a peeled strip can swing through the pulp; the right fingers, the right
//! arm, the table and free objects do collide with them. Segments are denser than real peel
//! (6 g/cm^3) so the finger:segment mass ratio stays within what rapier's solver handles well.
//!
//! # Opened strips and the peel/pulp border
//! After PeelNeck the neck strip is gone and the top segments of the right and left strips have
//! come loose: an *opened* strip's segment 0 is a flap without a base joint, bent outwards about
//! its lower edge by 55-62 degrees, so a finger fits between it and the pulp. The *border between
//! peel and pulp* ([`PeelStrip::border_in_world`]) is the centre of the flap's inner face at its
//! top edge, where the paper's effective finger must go.
//!
//! # Exposed pulp
//! Under every segment sits a thin pale-cream patch on the banana body (no collisions, no mass):
//! it is hidden by the segment above it and shows where the peel has come off.
//!
//! # The neck and PeelNeck ([`NeckHinge`], [`hinge_neck`])
//! In PeelNeck's world the neck is its own dynamic body (its capsule, moved off the banana body)
//! held to the banana at the neck's base by a *spherical* joint whose three angular motors are
//! springs towards the rest pose (force-based, [`NeckSpec::stiffness_nm_per_rad`]
//! 0.08-0.12 N m/rad): the stem bends when the hand bends it and the wrist F/T feels the
//! resisting moment grow with the bend. The paper is silent on the mechanics; ours are:
//!
//! - **Opening**: when the neck's bend off its rest pose (relative to the banana body) exceeds
//!   [`NeckSpec::open_angle_rad`] (0.30-0.40 rad, per episode) its core snaps: the spherical
//!   joint is removed and the neck is *opened* (PeelNeck's `NeckOpened` boundary, the
//!   appendix's +0.5). The resisting moment then drops at once, which is what a person (and the
//!   expert, through the F/T and the joint state) feels.
//! - **The skin hinge**: at that moment a fixed *neck link* joins the neck body to the neck
//!   strip's top segment (anchored at the segment's top edge, the segment's axes, like the
//!   strip's own links). Physically the neck's skin is continuous with the strip; created only at
//!   the snap so that before it the stiff core alone carries the bend (with both present the
//!   solver splits the load between the rigid link and the spring in no controlled way). The link
//!   tears like a strip link: above the neck strip's shear force across the strip or above its
//!   tension force ([`TearStrength`]).
//! - **Peeling**: pulling the opened neck out and down along the banana on the strip's side
//!   loads the link along the strip, so the strip's base joints give one after another (the
//!   strip's top first) and the whole neck strip comes off ("entirely peeled": 1). A sideways
//!   pull (across the strip) loads the links across (shear 0.5-0.65 x peel): the strip tears (in
//!   `tests/neck.rs` two of its own links, after two segments peeled) with its bottom still on
//!   the pulp, so the neck is opened but not entirely peeled (0.5).
//! - **Crushing**: as in the other subtasks, the neck collider breaks when both right fingers
//!   squeeze it harder than its crush force (8-10 N) for 10 ms (see [`crate::objects`]); a
//!   crushed neck does not collide with the fingers, so the hand loses it.
//!
//! The neck body has the strips' density (6 g/cm^3) for the same solver reason as the
//! segments; it collides with what the banana collides with (not the banana or the strips).
//! The Reach*/Peel* start states ("after PeelNeck") remove the neck and start from opened
//! flaps: they are built, not the outcome of a simulated PeelNeck.

use crate::groups;
use crate::objects::{Banana, BananaShape};
pub use crate::peel_state::StripId;
use crate::peel_state::{NeckHinge, NeckSpec, PeelStrip, StripSegment, TearStrength};
use crate::render::Material;
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

/// Where a strip lies and in which state it starts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StripSpec {
    /// Which strip.
    pub id: StripId,
    /// Azimuth around the banana axis, radians: 0 is the arc's inner normal (towards the centre of
    /// curvature), `pi / 2` the banana frame's `+y`.
    pub azimuth_rad: f32,
    /// Strip width, metres.
    pub width_m: f32,
    /// Number of segments.
    pub segments: usize,
    /// Whether the top segment is an opened flap (the state after PeelNeck).
    pub opened: bool,
    /// Flap angle away from the pulp, radians (used when `opened`).
    pub flap_angle_rad: f32,
    /// Whether the strip is still on the banana (false: already peeled, only its pulp shows).
    pub present: bool,
    /// Tear thresholds.
    pub strength: TearStrength,
}

impl StripSpec {
    /// A strip of four segments on the banana, not opened (PeelNeck's start state and the
    /// consecutive run's peel model).
    pub fn closed(id: StripId, azimuth_rad: f32, width_m: f32, strength: TearStrength) -> Self {
        Self {
            id,
            azimuth_rad,
            width_m,
            segments: 4,
            opened: false,
            flap_angle_rad: 0.0,
            present: true,
            strength,
        }
    }
}

/// Colour of the exposed pulp.
pub const PULP_RGB: [u8; 3] = [238, 228, 190];
/// Density of strip segments, kg/m^3 (see the module doc).
const SEGMENT_DENSITY: f32 = 6000.0;
/// Top of the strips, as a fraction of the banana length.
const STRIP_TOP_FRAC: f32 = 0.985;
/// Bottom of the strips (above the left hand's grip at 25 % of the length).
const STRIP_BOTTOM_FRAC: f32 = 0.4;
/// Half thickness of a strip segment, metres.
const STRIP_HALF_THICKNESS_M: f32 = 0.0025;

/// Radius of the banana body at arc length `s` (the capsule covering it; see `add_banana`).
pub fn body_radius_at(shape: &BananaShape, s: f32) -> f32 {
    let n = 6;
    let k = ((s / shape.length_m) * n as f32)
        .floor()
        .clamp(0.0, (n - 1) as f32);
    let mid = (k + 0.5) / n as f32;
    shape.thickness_m * (0.55 + 0.45 * (std::f32::consts::PI * mid).sin())
}

/// Unit outward normal at azimuth `phi` around the axis at arc length `s` (banana frame).
pub fn surface_normal(shape: &BananaShape, s: f32, phi: f32) -> Vector {
    let th = s / shape.curvature_radius_m;
    let inner = Vector::new(th.cos(), 0.0, -th.sin());
    inner * phi.cos() + Vector::Y * phi.sin()
}

/// Adds a strip to a banana whose body is `banana_body` (already at its pose) and whose shape is
/// `shape`. A strip that is not `present` adds only its exposed pulp.
pub fn add_strip(
    physics: &mut PhysicsWorld,
    banana_body: RigidBodyHandle,
    shape: &BananaShape,
    spec: &StripSpec,
) -> PeelStrip {
    let banana_pose = physics
        .bodies
        .get(banana_body)
        .map(|b| *b.position())
        .unwrap_or(Pose::IDENTITY);
    let n = spec.segments.max(1);
    let s_top = STRIP_TOP_FRAC * shape.length_m;
    let s_bot = STRIP_BOTTOM_FRAC * shape.length_m;
    let seg_len = (s_top - s_bot) / n as f32;
    let half = [0.5 * spec.width_m, STRIP_HALF_THICKNESS_M, 0.5 * seg_len];
    let groups_strip = groups::HELD_BANANA;
    let peel = Material {
        rgb: shape.rgb,
        pattern: crate::render::Pattern::Spots {
            seed: shape.spot_seed ^ spec.id as u32,
            density_pct: shape.spots_pct,
        },
    };
    let mut segments = Vec::with_capacity(n);
    let mut rest_local = Vec::with_capacity(n);
    for k in 0..n {
        let sb = s_top - seg_len * (k + 1) as f32;
        let sa = s_top - seg_len * k as f32;
        let sm = 0.5 * (sa + sb);
        let r = (0..=4)
            .map(|i| body_radius_at(shape, sb + (sa - sb) * i as f32 / 4.0))
            .fold(0.0f32, f32::max);
        let (c_axis, t) = shape.axis_at(sm);
        let y = surface_normal(shape, sm, spec.azimuth_rad);
        let x = y.cross(t);
        let rot = Rotation::from_mat3(&Matrix::from_cols(x, y, t)).normalize();
        // Pulp patch: flush with the body surface under the segment.
        let pulp_pose = Pose::from_parts(c_axis + y * (r - 0.0004), rot);
        let pulp = physics.insert_collider(
            ColliderBuilder::cuboid(half[0] * 0.95, 0.0004, half[2])
                .position(pulp_pose)
                .density(0.0)
                .collision_groups(InteractionGroups::new(
                    Group::NONE,
                    Group::NONE,
                    InteractionTestMode::And,
                ))
                .user_data(Material::plain(PULP_RGB).to_user_data()),
            Some(banana_body),
        );
        if !spec.present {
            continue;
        }
        let mut local = Pose::from_parts(c_axis + y * (r + half[1] + 0.0003), rot);
        if k == 0 && spec.opened {
            // Bend the flap outwards about its inner lower edge.
            let hinge = local.transform_point(Vector::new(0.0, -half[1], -half[2]));
            let frot = rot * Rotation::from_rotation_x(-spec.flap_angle_rad);
            let centre = hinge + frot * Vector::new(0.0, half[1], half[2]);
            local = Pose::from_parts(centre, frot);
        }
        let world_pose = banana_pose * local;
        let body = physics.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(world_pose)
                .linear_damping(1.0)
                .angular_damping(2.0),
        );
        let collider = physics.insert_collider(
            ColliderBuilder::cuboid(half[0], half[1], half[2])
                .density(SEGMENT_DENSITY)
                .friction(1.2)
                .collision_groups(groups_strip)
                .user_data(peel.to_user_data()),
            Some(body),
        );
        let base = if k == 0 && spec.opened {
            None
        } else {
            Some(
                physics.insert_impulse_joint(
                    banana_body,
                    body,
                    FixedJointBuilder::new()
                        .local_frame1(local)
                        .local_frame2(Pose::IDENTITY)
                        .contacts_enabled(false),
                ),
            )
        };
        rest_local.push(local);
        segments.push(StripSegment {
            body,
            collider,
            pulp,
            base,
            link: None,
            max_base_n: 0.0,
            max_link_shear_n: 0.0,
        });
    }
    // Links: segment k to k + 1, the frame at k + 1's top edge with k + 1's axes.
    for k in 0..segments.len().saturating_sub(1) {
        let (pk, pn) = (banana_pose * rest_local[k], banana_pose * rest_local[k + 1]);
        let frame = Pose::from_parts(pn.transform_point(Vector::new(0.0, 0.0, half[2])), pn.rotation);
        let joint = FixedJointBuilder::new()
            .local_frame1(pk.inverse() * frame)
            .local_frame2(pn.inverse() * frame)
            .contacts_enabled(false);
        let (b1, b2) = (segments[k].body, segments[k + 1].body);
        segments[k].link = Some(physics.insert_impulse_joint(b1, b2, joint));
    }
    let initially_attached = segments.iter().filter(|s| s.base.is_some()).count();
    PeelStrip {
        id: spec.id,
        azimuth_rad: spec.azimuth_rad,
        segments,
        half_extents_m: half,
        strength: spec.strength,
        initially_attached,
        banana_body,
        rest_local,
    }
}

/// Opens the top segment of `strip` into a flap in place (the consecutive run's state change
/// after PeelNeck, [`crate::tasks::consecutive`]): the segment's base joint goes, the segment is
/// bent outwards about its inner lower edge by `flap_angle_rad` (the geometry [`add_strip`] gives
/// an opened strip) and its link to the next segment is made again at the bent pose. Does nothing
/// (returns false) if the top segment has already come off, its link is torn, or the strip has
/// fewer than two segments.
pub fn open_flap(physics: &mut PhysicsWorld, strip: &mut PeelStrip, flap_angle_rad: f32) -> bool {
    if strip.segments.len() < 2 || strip.segments[0].base.is_none() || strip.segments[0].link.is_none() {
        return false;
    }
    let Some(banana_pose) = physics.bodies.get(strip.banana_body).map(|b| *b.position()) else {
        return false;
    };
    let half = strip.half_extents_m;
    let rest = strip.rest_local[0];
    let hinge = rest.transform_point(Vector::new(0.0, -half[1], -half[2]));
    let frot = rest.rotation * Rotation::from_rotation_x(-flap_angle_rad);
    let local = Pose::from_parts(hinge + frot * Vector::new(0.0, half[1], half[2]), frot);
    for h in [strip.segments[0].base.take(), strip.segments[0].link.take()]
        .into_iter()
        .flatten()
    {
        physics.remove_impulse_joint(h);
    }
    if let Some(b) = physics.bodies.get_mut(strip.segments[0].body) {
        b.set_position(banana_pose * local, true);
        b.set_linvel(Vector::ZERO, true);
        b.set_angvel(Vector::ZERO, true);
    }
    strip.rest_local[0] = local;
    let (pk, pn) = (banana_pose * local, banana_pose * strip.rest_local[1]);
    let frame = Pose::from_parts(pn.transform_point(Vector::new(0.0, 0.0, half[2])), pn.rotation);
    let joint = FixedJointBuilder::new()
        .local_frame1(pk.inverse() * frame)
        .local_frame2(pn.inverse() * frame)
        .contacts_enabled(false);
    let (b1, b2) = (strip.segments[0].body, strip.segments[1].body);
    strip.segments[0].link = Some(physics.insert_impulse_joint(b1, b2, joint));
    strip.initially_attached = strip.initially_attached.saturating_sub(1);
    true
}

/// Makes the banana's neck a body of its own on a bending, breakable joint (PeelNeck; see the
/// module doc): the neck collider moves from the banana body to a new body at the banana's pose
/// (same shape, material and collision groups, strip density), held at the neck's base by a
/// spherical joint with spring motors. Updates `banana.neck` and sets `banana.neck_hinge`.
/// Does nothing if the neck collider is gone.
pub fn hinge_neck(physics: &mut PhysicsWorld, banana: &mut Banana, spec: NeckSpec) {
    let Some((shape, rel, groups, user_data, friction)) = physics.colliders.get(banana.neck).map(|c| {
        (
            c.shared_shape().clone(),
            c.position_wrt_parent().copied().unwrap_or(Pose::IDENTITY),
            c.collision_groups(),
            c.user_data,
            c.friction(),
        )
    }) else {
        return;
    };
    let Some(pose) = physics.bodies.get(banana.body).map(|b| *b.position()) else {
        return;
    };
    physics.remove_collider(banana.neck);
    let body = physics.insert_body(
        RigidBodyBuilder::dynamic()
            .pose(pose)
            .linear_damping(1.0)
            .angular_damping(2.0),
    );
    banana.neck = physics.insert_collider(
        ColliderBuilder::new(shape)
            .position(rel)
            .density(SEGMENT_DENSITY)
            .friction(friction)
            .collision_groups(groups)
            .user_data(user_data),
        Some(body),
    );
    // The neck's base: where its capsule starts, on the banana's axis.
    let base = banana.neck_base_local();
    let mut joint = SphericalJointBuilder::new()
        .local_anchor1(base)
        .local_anchor2(base)
        .contacts_enabled(false);
    for axis in [JointAxis::AngX, JointAxis::AngY, JointAxis::AngZ] {
        joint = joint.motor_model(axis, MotorModel::ForceBased).motor_position(
            axis,
            0.0,
            spec.stiffness_nm_per_rad,
            spec.damping_nms_per_rad,
        );
    }
    let joint = physics.insert_impulse_joint(banana.body, body, joint);
    banana.neck_hinge = Some(NeckHinge {
        body,
        joint: Some(joint),
        spec,
        opened: false,
        link: None,
        link_torn: false,
        bend_rad: 0.0,
        max_bend_rad: 0.0,
        max_link_shear_n: 0.0,
    });
}
