//! The state of the banana's peel strips and of PeelNeck's neck, with the checks after every
//! physics substep that tear their joints: [`StripId`], [`TearStrength`], [`StripSegment`],
//! [`PeelStrip`], [`NeckSpec`], [`NeckHinge`]. The task objects ([`crate::objects::Scene`],
//! [`crate::objects::Banana`]) hold them; [`crate::peel`] builds them on a banana and describes
//! the model.

use rand::Rng;
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

/// Which peel strip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum StripId {
    /// The strip under the neck (PeelNeck peels it).
    Neck,
    /// The right peel (ReachRight/PeelRight).
    Right,
    /// The left peel (ReachLeft/PeelLeft).
    Left,
}

/// Tear thresholds of one strip, newtons.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TearStrength {
    /// A base joint (segment to pulp) tears above this linear force.
    pub peel_n: f32,
    /// A link joint (segment to segment) tears above this linear force in any direction.
    pub tension_n: f32,
    /// A link joint tears above this force across the strip (sideways).
    pub shear_n: f32,
}

impl TearStrength {
    /// Per-episode thresholds: peel 1.8-2.6 N, tension 3.5-4.5 x peel, shear 0.5-0.65 x peel.
    pub fn random(rng: &mut impl Rng) -> Self {
        let peel_n = rng.random_range(1.8..2.6);
        Self {
            peel_n,
            tension_n: peel_n * rng.random_range(3.5..4.5),
            shear_n: peel_n * rng.random_range(0.5..0.65),
        }
    }
}

/// One segment of a strip.
#[derive(Debug, Clone, PartialEq)]
pub struct StripSegment {
    /// Its body.
    pub body: RigidBodyHandle,
    /// Its collider.
    pub collider: ColliderHandle,
    /// The pulp patch under it (on the banana body).
    pub pulp: ColliderHandle,
    /// Joint to the banana body; `None` once peeled off (or for an opened flap).
    pub base: Option<ImpulseJointHandle>,
    /// Joint to the next segment down; `None` once torn (and for the last segment).
    pub link: Option<ImpulseJointHandle>,
    /// Largest base-joint force seen, newtons.
    pub max_base_n: f32,
    /// Largest sideways link force seen, newtons.
    pub max_link_shear_n: f32,
}

/// A peel strip: segments from the top (0, next to the neck) to the bottom.
#[derive(Debug, Clone, PartialEq)]
pub struct PeelStrip {
    /// Which strip.
    pub id: StripId,
    /// Its azimuth around the banana axis ([`crate::peel::StripSpec::azimuth_rad`]), radians.
    pub azimuth_rad: f32,
    /// Its segments, top first (empty when the strip was peeled before the episode).
    pub segments: Vec<StripSegment>,
    /// Segment half extents: across, thickness, along the banana, metres.
    pub half_extents_m: [f32; 3],
    /// Tear thresholds.
    pub strength: TearStrength,
    /// Base joints intact when the episode started.
    pub initially_attached: usize,
    /// The banana body.
    pub banana_body: RigidBodyHandle,
    /// Segment poses relative to the banana body at creation (flap included).
    pub rest_local: Vec<Pose>,
}

impl PeelStrip {
    /// Base joints still intact.
    pub fn attached_count(&self) -> usize {
        self.segments.iter().filter(|s| s.base.is_some()).count()
    }

    /// Fraction of the segments still stuck to the pulp (0 when the strip has none).
    pub fn attached_fraction(&self) -> f32 {
        if self.segments.is_empty() {
            return 0.0;
        }
        self.attached_count() as f32 / self.segments.len() as f32
    }

    /// Whether the bottom segment is still stuck to the pulp.
    pub fn bottom_attached(&self) -> bool {
        self.segments.last().is_some_and(|s| s.base.is_some())
    }

    /// Whether every segment has come off the pulp.
    pub fn entirely_torn(&self) -> bool {
        !self.segments.is_empty() && self.attached_count() == 0
    }

    /// Whether the peel itself has torn (a link joint broke).
    pub fn links_torn(&self) -> usize {
        let n = self.segments.len().saturating_sub(1);
        n - self.segments[..n].iter().filter(|s| s.link.is_some()).count()
    }

    /// Whether anything happened to the strip since the start (a segment peeled or the strip tore).
    pub fn changed(&self) -> bool {
        self.attached_count() < self.initially_attached || self.links_torn() > 0
    }

    /// The world pose of segment `k`.
    pub fn segment_pose(&self, physics: &PhysicsWorld, k: usize) -> Option<Pose> {
        let seg = self.segments.get(k)?;
        physics.bodies.get(seg.body).map(|b| *b.position())
    }

    /// The border between peel and pulp: the centre of the top segment's inner face at its top
    /// edge, with the segment's world pose (x across, y away from the pulp, z along the segment
    /// towards its top edge).
    pub fn border_in_world(&self, physics: &PhysicsWorld) -> Option<(Vector, Pose)> {
        let pose = self.segment_pose(physics, 0)?;
        let [_, ht, hl] = self.half_extents_m;
        Some((pose.transform_point(Vector::new(0.0, -ht, hl)), pose))
    }

    /// Where segment 0 rests on the banana (flap pose included), in the world.
    pub fn rest_pose_in_world(&self, physics: &PhysicsWorld, k: usize) -> Option<Pose> {
        let b = physics.bodies.get(self.banana_body)?;
        self.rest_local.get(k).map(|l| *b.position() * *l)
    }

    /// Checks every joint's force after a physics substep of `dt` seconds and removes the joints
    /// over their thresholds (base: peel force; link: shear across the strip or tension).
    pub fn after_substep(&mut self, physics: &mut PhysicsWorld, dt: f32) {
        let st = self.strength;
        for k in 0..self.segments.len() {
            if let Some(h) = self.segments[k].base {
                let f = physics
                    .impulse_joints
                    .get(h)
                    .map(|j| Vector::new(j.impulses[0], j.impulses[1], j.impulses[2]).length() / dt)
                    .unwrap_or(0.0);
                let seg = &mut self.segments[k];
                seg.max_base_n = seg.max_base_n.max(f);
                if f > st.peel_n {
                    physics.remove_impulse_joint(h);
                    seg.base = None;
                }
            }
            if let Some(h) = self.segments[k].link {
                let f = physics
                    .impulse_joints
                    .get(h)
                    .map(|j| Vector::new(j.impulses[0], j.impulses[1], j.impulses[2]) / dt)
                    .unwrap_or(Vector::ZERO);
                let seg = &mut self.segments[k];
                seg.max_link_shear_n = seg.max_link_shear_n.max(f.x.abs());
                if f.x.abs() > st.shear_n || f.length() > st.tension_n {
                    physics.remove_impulse_joint(h);
                    seg.link = None;
                }
            }
        }
    }
}

/// The neck's bending stiffness and where it snaps (per episode).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NeckSpec {
    /// Bend off the rest pose at which the neck's core snaps (the neck opens), radians.
    pub open_angle_rad: f32,
    /// Spring stiffness of each angular axis of the neck joint (force-based motor), N m/rad.
    pub stiffness_nm_per_rad: f32,
    /// Damping of those springs, N m s/rad.
    pub damping_nms_per_rad: f32,
}

impl NeckSpec {
    /// Per-episode values: snaps at 0.30-0.40 rad, stiffness 0.08-0.12 N m/rad.
    pub fn random(rng: &mut impl Rng) -> Self {
        Self {
            open_angle_rad: rng.random_range(0.30..0.40),
            stiffness_nm_per_rad: rng.random_range(0.08..0.12),
            damping_nms_per_rad: 0.002,
        }
    }
}

/// The bendable, breakable neck of PeelNeck (see the [`crate::peel`] module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct NeckHinge {
    /// The neck body (at rest its frame is the banana body's frame).
    pub body: RigidBodyHandle,
    /// The spring joint to the banana body; `None` once the neck has opened.
    pub joint: Option<ImpulseJointHandle>,
    /// The neck's bending and snapping.
    pub spec: NeckSpec,
    /// Whether the neck has opened (its core snapped).
    pub opened: bool,
    /// The fixed link from the neck to the neck strip's top segment (after opening, until torn).
    pub link: Option<ImpulseJointHandle>,
    /// Whether the neck link has torn.
    pub link_torn: bool,
    /// Current bend of the neck off its rest pose, radians (frozen once opened).
    pub bend_rad: f32,
    /// Largest bend seen, radians.
    pub max_bend_rad: f32,
    /// Largest force across the strip the neck link carried, newtons.
    pub max_link_shear_n: f32,
}

impl NeckHinge {
    /// The neck's bend off its rest pose relative to the banana body, radians.
    pub fn bend_in(&self, physics: &PhysicsWorld, banana_body: RigidBodyHandle) -> f32 {
        match (physics.bodies.get(self.body), physics.bodies.get(banana_body)) {
            (Some(n), Some(b)) => b.rotation().angle_between(*n.rotation()),
            _ => 0.0,
        }
    }

    /// Checks the neck after a physics substep of `dt` seconds: opens it (removes the spring
    /// joint and links the neck to `neck_strip`'s top segment) once bent past the open angle, and
    /// tears the link over the strip's shear or tension force.
    pub fn after_substep(
        &mut self,
        physics: &mut PhysicsWorld,
        banana_body: RigidBodyHandle,
        neck_strip: Option<&PeelStrip>,
        dt: f32,
    ) {
        if let Some(h) = self.joint {
            let bend = self.bend_in(physics, banana_body);
            self.bend_rad = bend;
            self.max_bend_rad = self.max_bend_rad.max(bend);
            if bend > self.spec.open_angle_rad {
                physics.remove_impulse_joint(h);
                self.joint = None;
                self.opened = true;
                self.link = neck_strip.and_then(|s| self.insert_link(physics, s));
            }
        }
        if let (Some(h), Some(strip)) = (self.link, neck_strip) {
            let f = physics
                .impulse_joints
                .get(h)
                .map(|j| Vector::new(j.impulses[0], j.impulses[1], j.impulses[2]) / dt)
                .unwrap_or(Vector::ZERO);
            self.max_link_shear_n = self.max_link_shear_n.max(f.x.abs());
            let st = strip.strength;
            if f.x.abs() > st.shear_n || f.length() > st.tension_n {
                physics.remove_impulse_joint(h);
                self.link = None;
                self.link_torn = true;
            }
        }
    }

    /// The neck link: a fixed joint at the top edge of the strip's segment 0 with its axes (x
    /// across the strip), at the bodies' current poses.
    fn insert_link(&self, physics: &mut PhysicsWorld, strip: &PeelStrip) -> Option<ImpulseJointHandle> {
        let seg = strip.segments.first()?;
        let pn = *physics.bodies.get(self.body)?.position();
        let ps = *physics.bodies.get(seg.body)?.position();
        let frame = Pose::from_parts(
            ps.transform_point(Vector::new(0.0, 0.0, strip.half_extents_m[2])),
            ps.rotation,
        );
        let joint = FixedJointBuilder::new()
            .local_frame1(pn.inverse() * frame)
            .local_frame2(ps.inverse() * frame)
            .contacts_enabled(false);
        Some(physics.insert_impulse_joint(self.body, seg.body, joint))
    }
}
