//! Robot state `s_t` (20-d) and action `a_t` (14-d) as the paper encodes them.
//!
//! Per arm, the state is `[x, y, z (m), cos roll, sin roll, cos pitch, sin pitch, cos yaw, sin yaw,
//! gripper]`; left arm first. The paper says "six dimensions for the cosine and sine of the Euler
//! angle" without fixing an order: we keep each angle's (cos, sin) pair adjacent, which makes the
//! decoding `atan2(sin, cos)` local to two columns.
//!
//! Euler convention (the paper is silent): roll-pitch-yaw about the fixed world axes, i.e.
//! `R = Rz(yaw) * Ry(pitch) * Rx(roll)`, the ROS/URDF `rpy` convention, angles in radians.
//!
//! The action of an arm is the difference of adjacent states: `[dx, dy, dz, droll, dpitch, dyaw,
//! dgripper]`, with each Euler difference wrapped to `(-pi, pi]` so that a step across the `±pi`
//! seam is a small action, not a jump of `2*pi`. Hence `state(t).apply(action(t)) == state(t+1)`.
//!
//! Gripper: a normalised opening command in `[0, 1]`, 0 = fully open, 1 = fully closed (the paper
//! records the "gripper angle"; normalising makes the left concave gripper and the right parallel
//! gripper share one scale).

use crate::arm::{ArmSide, Bimanual};
use crate::error::TypesError;
use serde::{Deserialize, Serialize};
use std::f32::consts::PI;

/// Wraps an angle to `(-pi, pi]`.
pub fn wrap_angle_rad(angle_rad: f32) -> f32 {
    let two_pi = 2.0 * PI;
    let mut a = (angle_rad + PI).rem_euclid(two_pi) - PI; // [-pi, pi)
    if a <= -PI {
        a += two_pi;
    }
    a
}

/// A 6-DoF end-effector pose in the robot base (world) frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ArmPose {
    /// Tool-centre-point position in the world frame, metres.
    pub position_m: [f32; 3],
    /// Roll, pitch, yaw about the fixed world axes, radians (`R = Rz(yaw) Ry(pitch) Rx(roll)`).
    pub euler_rad: [f32; 3],
}

impl ArmPose {
    /// Rotation matrix (row-major) of the pose's orientation, `world_from_tool`.
    pub fn rotation_matrix(&self) -> [[f32; 3]; 3] {
        let [r, p, y] = self.euler_rad;
        let (sr, cr) = r.sin_cos();
        let (sp, cp) = p.sin_cos();
        let (sy, cy) = y.sin_cos();
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    }

    /// Pose from a position and a row-major rotation matrix (inverse of [`ArmPose::rotation_matrix`]).
    pub fn from_rotation_matrix(position_m: [f32; 3], rot: &[[f32; 3]; 3]) -> Self {
        let pitch = (-rot[2][0]).clamp(-1.0, 1.0).asin();
        let (roll, yaw) = if rot[2][0].abs() < 1.0 - 1e-6 {
            (rot[2][1].atan2(rot[2][2]), rot[1][0].atan2(rot[0][0]))
        } else {
            // Gimbal lock: yaw and roll are coupled; put everything in yaw.
            (0.0, (-rot[0][1]).atan2(rot[1][1]))
        };
        Self {
            position_m,
            euler_rad: [roll, pitch, yaw],
        }
    }
}

/// The state of one arm: pose and gripper.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ArmState {
    /// End-effector pose.
    pub pose: ArmPose,
    /// Gripper closing in `[0, 1]` (0 open, 1 closed).
    pub gripper: f32,
}

impl ArmState {
    /// Length of one arm's encoded state.
    pub const DIM: usize = 10;

    /// The 10-d encoding `[x, y, z, cos r, sin r, cos p, sin p, cos y, sin y, gripper]`.
    pub fn encode(&self) -> [f32; 10] {
        let [x, y, z] = self.pose.position_m;
        let [r, p, w] = self.pose.euler_rad;
        [
            x,
            y,
            z,
            r.cos(),
            r.sin(),
            p.cos(),
            p.sin(),
            w.cos(),
            w.sin(),
            self.gripper,
        ]
    }

    /// Decodes a 10-d encoding. Angles come from `atan2(sin, cos)`, so a network output whose
    /// (cos, sin) pairs are off the unit circle still decodes to the nearest angle. Rejects
    /// non-finite values and degenerate (zero) pairs.
    pub fn decode(xs: &[f32]) -> Result<Self, TypesError> {
        check_len("arm state", xs, Self::DIM)?;
        check_finite("arm state", xs)?;
        let mut euler_rad = [0.0; 3];
        for (k, e) in euler_rad.iter_mut().enumerate() {
            let (c, s) = (xs[3 + 2 * k], xs[4 + 2 * k]);
            let norm = (c * c + s * s).sqrt();
            if norm < 1e-3 {
                return Err(TypesError::NotOnUnitCircle {
                    what: "arm state",
                    pair: k,
                    norm,
                });
            }
            *e = s.atan2(c);
        }
        Ok(Self {
            pose: ArmPose {
                position_m: [xs[0], xs[1], xs[2]],
                euler_rad,
            },
            gripper: xs[9],
        })
    }

    /// The state reached by applying `action` (Euler angles re-wrapped to `(-pi, pi]`).
    pub fn apply(&self, action: &ArmAction) -> Self {
        let mut next = *self;
        for k in 0..3 {
            next.pose.position_m[k] += action.delta_position_m[k];
            next.pose.euler_rad[k] = wrap_angle_rad(self.pose.euler_rad[k] + action.delta_euler_rad[k]);
        }
        next.gripper += action.delta_gripper;
        next
    }
}

/// The action of one arm: the difference between adjacent states.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ArmAction {
    /// Translation of the end-effector, metres.
    pub delta_position_m: [f32; 3],
    /// Change of roll, pitch, yaw, each wrapped to `(-pi, pi]`, radians.
    pub delta_euler_rad: [f32; 3],
    /// Change of the gripper command.
    pub delta_gripper: f32,
}

impl ArmAction {
    /// Length of one arm's encoded action.
    pub const DIM: usize = 7;

    /// The action that takes `from` to `to`.
    pub fn between(from: &ArmState, to: &ArmState) -> Self {
        let mut a = Self::default();
        for k in 0..3 {
            a.delta_position_m[k] = to.pose.position_m[k] - from.pose.position_m[k];
            a.delta_euler_rad[k] = wrap_angle_rad(to.pose.euler_rad[k] - from.pose.euler_rad[k]);
        }
        a.delta_gripper = to.gripper - from.gripper;
        a
    }

    /// The 7-d encoding `[dx, dy, dz, droll, dpitch, dyaw, dgripper]`.
    pub fn encode(&self) -> [f32; 7] {
        let [dx, dy, dz] = self.delta_position_m;
        let [dr, dp, dw] = self.delta_euler_rad;
        [dx, dy, dz, dr, dp, dw, self.delta_gripper]
    }

    /// Decodes a 7-d encoding; rejects non-finite values.
    pub fn decode(xs: &[f32]) -> Result<Self, TypesError> {
        check_len("arm action", xs, Self::DIM)?;
        check_finite("arm action", xs)?;
        Ok(Self {
            delta_position_m: [xs[0], xs[1], xs[2]],
            delta_euler_rad: [xs[3], xs[4], xs[5]],
            delta_gripper: xs[6],
        })
    }

    /// Euclidean norm of the translation, metres.
    pub fn translation_norm_m(&self) -> f32 {
        self.delta_position_m.iter().map(|d| d * d).sum::<f32>().sqrt()
    }
}

/// The robot state `s_t` of both arms (20-d when encoded).
pub type BimanualState = Bimanual<ArmState>;
/// The action `a_t` of both arms (14-d when encoded).
pub type Action = Bimanual<ArmAction>;

const ARM_STATE_FIELDS: [&str; 10] = [
    "x",
    "y",
    "z",
    "cos_roll",
    "sin_roll",
    "cos_pitch",
    "sin_pitch",
    "cos_yaw",
    "sin_yaw",
    "gripper",
];
const ARM_ACTION_FIELDS: [&str; 7] = ["dx", "dy", "dz", "droll", "dpitch", "dyaw", "dgripper"];

impl Bimanual<ArmState> {
    /// Length of the encoded bimanual state.
    pub const DIM: usize = 20;

    /// The 20-d encoding, left arm first.
    pub fn encode(&self) -> [f32; 20] {
        let mut out = [0.0; 20];
        out[..10].copy_from_slice(&self.left.encode());
        out[10..].copy_from_slice(&self.right.encode());
        out
    }

    /// Decodes a 20-d encoding (see [`ArmState::decode`]).
    pub fn decode(xs: &[f32]) -> Result<Self, TypesError> {
        check_len("observation.state", xs, Self::DIM)?;
        Ok(Self {
            left: ArmState::decode(&xs[..10])?,
            right: ArmState::decode(&xs[10..])?,
        })
    }

    /// Applies a bimanual action.
    pub fn apply(&self, action: &Action) -> Self {
        Self {
            left: self.left.apply(&action.left),
            right: self.right.apply(&action.right),
        }
    }

    /// Column names of the encoding (`left_x`, ..., `right_gripper`).
    pub fn names() -> Vec<String> {
        names_for(&ARM_STATE_FIELDS)
    }
}

impl Bimanual<ArmAction> {
    /// Length of the encoded bimanual action.
    pub const DIM: usize = 14;

    /// The action taking `from` to `to`, per arm.
    pub fn between(from: &BimanualState, to: &BimanualState) -> Self {
        Self {
            left: ArmAction::between(&from.left, &to.left),
            right: ArmAction::between(&from.right, &to.right),
        }
    }

    /// The 14-d encoding, left arm first.
    pub fn encode(&self) -> [f32; 14] {
        let mut out = [0.0; 14];
        out[..7].copy_from_slice(&self.left.encode());
        out[7..].copy_from_slice(&self.right.encode());
        out
    }

    /// Decodes a 14-d encoding.
    pub fn decode(xs: &[f32]) -> Result<Self, TypesError> {
        check_len("action", xs, Self::DIM)?;
        Ok(Self {
            left: ArmAction::decode(&xs[..7])?,
            right: ArmAction::decode(&xs[7..])?,
        })
    }

    /// Column names of the encoding (`left_dx`, ..., `right_dgripper`).
    pub fn names() -> Vec<String> {
        names_for(&ARM_ACTION_FIELDS)
    }
}

fn names_for(fields: &[&str]) -> Vec<String> {
    ArmSide::BOTH
        .iter()
        .flat_map(|side| fields.iter().map(move |f| format!("{}_{f}", side.name())))
        .collect()
}

pub(crate) fn check_len(what: &'static str, xs: &[f32], expected: usize) -> Result<(), TypesError> {
    if xs.len() == expected {
        Ok(())
    } else {
        Err(TypesError::WrongLength {
            what,
            expected,
            got: xs.len(),
        })
    }
}

pub(crate) fn check_finite(what: &'static str, xs: &[f32]) -> Result<(), TypesError> {
    match xs.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(TypesError::NotFinite {
            what,
            index,
            value: xs[index],
        }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn angle() -> impl Strategy<Value = f32> {
        -PI..=PI
    }

    fn arm_state() -> impl Strategy<Value = ArmState> {
        (
            prop::array::uniform3(-1.0f32..1.0),
            prop::array::uniform3(angle()),
            0.0f32..1.0,
        )
            .prop_map(|(p, e, g)| ArmState {
                pose: ArmPose {
                    position_m: p,
                    euler_rad: e.map(wrap_angle_rad),
                },
                gripper: g,
            })
    }

    /// Two encodings agree to `tol` (compare the encoding, since angles are only defined mod 2*pi).
    fn close(a: &[f32], b: &[f32], tol: f32) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn wrap_is_in_half_open_interval() {
        assert_eq!(wrap_angle_rad(PI), PI);
        assert_eq!(wrap_angle_rad(-PI), PI);
        assert!((wrap_angle_rad(3.0 * PI) - PI).abs() < 1e-5);
        assert!((wrap_angle_rad(0.1 - 2.0 * PI) - 0.1).abs() < 1e-5);
    }

    #[test]
    fn step_across_the_seam_is_small() {
        let a = ArmState {
            pose: ArmPose {
                euler_rad: [PI - 0.05, 0.0, 0.0],
                ..Default::default()
            },
            gripper: 0.0,
        };
        let b = ArmState {
            pose: ArmPose {
                euler_rad: [-PI + 0.05, 0.0, 0.0],
                ..Default::default()
            },
            gripper: 0.0,
        };
        let act = ArmAction::between(&a, &b);
        assert!((act.delta_euler_rad[0] - 0.1).abs() < 1e-5, "{act:?}");
        assert!(close(&a.apply(&act).encode(), &b.encode(), 1e-5));
    }

    #[test]
    fn names_match_dims() {
        assert_eq!(BimanualState::names().len(), BimanualState::DIM);
        assert_eq!(Action::names().len(), Action::DIM);
        assert_eq!(BimanualState::names()[10], "right_x");
    }

    #[test]
    fn decode_rejects_bad_input() {
        assert!(matches!(
            BimanualState::decode(&[0.0; 19]),
            Err(TypesError::WrongLength { .. })
        ));
        let mut xs = BimanualState::default().encode();
        xs[3] = 1.0; // cos roll of the default is 1 already; make sin NaN
        xs[4] = f32::NAN;
        assert!(matches!(
            BimanualState::decode(&xs),
            Err(TypesError::NotFinite { index: 4, .. })
        ));
        let zero_pair = [0.0f32; 10];
        assert!(matches!(
            ArmState::decode(&zero_pair),
            Err(TypesError::NotOnUnitCircle { .. })
        ));
    }

    proptest! {
        #[test]
        fn state_plus_action_is_next_state(a in arm_state(), b in arm_state(), c in arm_state(), d in arm_state()) {
            let s0 = BimanualState::new(a, b);
            let s1 = BimanualState::new(c, d);
            let act = Action::between(&s0, &s1);
            for v in act.encode()[3..6].iter().chain(&act.encode()[10..13]) {
                prop_assert!(*v > -PI - 1e-6 && *v <= PI + 1e-6);
            }
            prop_assert!(close(&s0.apply(&act).encode(), &s1.encode(), 1e-5));
        }

        #[test]
        fn encoding_stays_on_unit_circle_and_roundtrips(a in arm_state(), b in arm_state()) {
            let s = BimanualState::new(a, b);
            let xs = s.encode();
            for arm in 0..2 {
                for k in 0..3 {
                    let (c, sn) = (xs[arm * 10 + 3 + 2 * k], xs[arm * 10 + 4 + 2 * k]);
                    prop_assert!(((c * c + sn * sn) - 1.0).abs() < 1e-5);
                }
            }
            let back = BimanualState::decode(&xs).unwrap();
            prop_assert!(close(&back.encode(), &xs, 1e-6));
        }

        #[test]
        fn rotation_matrix_roundtrips(r in -3.0f32..3.0, p in -1.5f32..1.5, y in -3.0f32..3.0) {
            let pose = ArmPose { position_m: [0.0; 3], euler_rad: [r, p, y] };
            let back = ArmPose::from_rotation_matrix(pose.position_m, &pose.rotation_matrix());
            let m1 = pose.rotation_matrix();
            let m2 = back.rotation_matrix();
            for i in 0..3 { for j in 0..3 { prop_assert!((m1[i][j] - m2[i][j]).abs() < 1e-4); } }
        }
    }
}
