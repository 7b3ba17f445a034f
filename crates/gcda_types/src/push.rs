//! The geometry of the hand-crafted Push* (paper: "a pre-defined behavior that pushes the banana's
//! neck 30 mm to the left between GraspNeck and PeelNeck"), shared by the runtime's Push* and the
//! simulator's scripted one so that both move the hand alike.
//!
//! The right hand holds the neck and the left hand holds the banana, so pushing the neck turns the
//! banana in the left grip: the neck moves on an arc about the left grip point. [`push_pose`]
//! moves the right hand along that arc — the rigid turn about the grip point that carries the
//! hand's point `|offset|` along `offset`'s direction — turning the hand with the neck, so the neck
//! turns with the fingers instead of twisting in them (a straight 30 mm shift of a hand whose
//! orientation stays put levers the fingers against the neck: in the simulator's consecutive run
//! that crushed the pulp under the fingers in 11 of 42 pushes). Being a turn, the arc also moves
//! the point a few millimetres across `offset` (towards or away from the pivot's line).

use crate::state::ArmPose;

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn add(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn scale(a: [f32; 3], s: f32) -> [f32; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

fn norm(a: [f32; 3]) -> f32 {
    dot(a, a).sqrt()
}

/// Rotation matrix (row-major) of `angle` about the unit `axis` (Rodrigues).
fn axis_angle(axis: [f32; 3], angle: f32) -> [[f32; 3]; 3] {
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    let [x, y, z] = axis;
    [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
    ]
}

fn mat_vec(m: &[[f32; 3]; 3], v: [f32; 3]) -> [f32; 3] {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

fn mat_mat(a: &[[f32; 3]; 3], b: &[[f32; 3]; 3]) -> [[f32; 3]; 3] {
    let col = |j: usize| [b[0][j], b[1][j], b[2][j]];
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = dot(a[i], col(j));
        }
    }
    out
}

/// The turn about `pivot` that moves `point` by `|offset|` along `offset`'s direction: the unit
/// axis `r x offset` (`r = point - pivot`) and the angle (a few Newton steps from the small-angle
/// guess). `None` when `point` lies on the line through `pivot` along `offset` or `offset` is
/// zero (no turn about `pivot` moves it that way).
pub fn turn_moving(pivot: [f32; 3], point: [f32; 3], offset: [f32; 3]) -> Option<([f32; 3], f32)> {
    let r = sub(point, pivot);
    let len = norm(offset);
    let axis = cross(r, offset);
    if len < 1e-9 || norm(axis) < 1e-9 {
        return None;
    }
    let axis = scale(axis, 1.0 / norm(axis));
    let dir = scale(offset, 1.0 / len);
    let mut angle = (len / norm(cross(r, dir)).max(1e-3)).clamp(-1.0, 1.0);
    for _ in 0..8 {
        let rr = mat_vec(&axis_angle(axis, angle), r);
        let f = dot(sub(rr, r), dir) - len;
        let df = dot(cross(axis, rr), dir);
        if df.abs() < 1e-9 {
            break;
        }
        angle = (angle - f / df).clamp(-1.0, 1.0);
    }
    Some((axis, angle))
}

/// `pose` turned by `angle` about the unit `axis` through `pivot` (position and orientation).
pub fn turn_about(pose: &ArmPose, pivot: [f32; 3], axis: [f32; 3], angle: f32) -> ArmPose {
    let m = axis_angle(axis, angle);
    let p = add(pivot, mat_vec(&m, sub(pose.position_m, pivot)));
    ArmPose::from_rotation_matrix(p, &mat_mat(&m, &pose.rotation_matrix()))
}

/// The left hand's grip point: `depth_m` inside the pads from the tool centre point, along the
/// tool's `z` axis (the approach direction).
pub fn grip_point(left: &ArmPose, depth_m: f32) -> [f32; 3] {
    let m = left.rotation_matrix();
    let z = [m[0][2], m[1][2], m[2][2]];
    sub(left.position_m, scale(z, depth_m))
}

/// One step of Push*: the right hand at `right` moved along the arc about `pivot` that carries
/// its point by `step_m` (see the module doc); a plain translation by `step_m` when no turn about
/// `pivot` does.
pub fn push_pose(right: &ArmPose, pivot: [f32; 3], step_m: [f32; 3]) -> ArmPose {
    match turn_moving(pivot, right.position_m, step_m) {
        Some((axis, angle)) => turn_about(right, pivot, axis, angle),
        None => ArmPose {
            position_m: add(right.position_m, step_m),
            ..*right
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_arc_carries_the_hand_along_the_offset_and_turns_it_with_the_banana() {
        let pivot = [-0.07, 0.05, 0.12];
        for (dx, dy, dz) in [
            (0.0, 0.0, 0.15),
            (0.04, -0.02, 0.12),
            (-0.03, 0.03, 0.18),
            (0.06, 0.0, 0.1),
        ] {
            let hand = ArmPose {
                position_m: [pivot[0] + dx, pivot[1] + dy, pivot[2] + dz],
                euler_rad: [0.3, -0.2, 1.1],
            };
            let to = push_pose(&hand, pivot, [-0.01, 0.0, 0.0]);
            let d = sub(to.position_m, hand.position_m);
            assert!((d[0] + 0.01).abs() < 1e-5, "{d:?}");
            assert!(d[1].abs() < 0.002 && d[2].abs() < 0.006, "{d:?}");
            // The hand keeps its pose relative to the turning banana: its distance from the pivot
            // and the angle between its axes and the lever arm are unchanged.
            let (r0, r1) = (sub(hand.position_m, pivot), sub(to.position_m, pivot));
            assert!((norm(r0) - norm(r1)).abs() < 1e-5);
            let (m0, m1) = (hand.rotation_matrix(), to.rotation_matrix());
            for j in 0..3 {
                let (a0, a1) = ([m0[0][j], m0[1][j], m0[2][j]], [m1[0][j], m1[1][j], m1[2][j]]);
                assert!((dot(a0, r0) - dot(a1, r1)).abs() < 1e-5);
            }
            assert!(m0 != m1, "the hand turned");
        }
    }

    #[test]
    fn a_hand_on_the_offset_line_is_translated() {
        let hand = ArmPose {
            position_m: [0.2, 0.0, 0.1],
            euler_rad: [0.0, 0.0, 0.0],
        };
        let to = push_pose(&hand, [0.3, 0.0, 0.1], [-0.01, 0.0, 0.0]);
        assert_eq!(to.euler_rad, hand.euler_rad);
        assert!((to.position_m[0] - 0.19).abs() < 1e-6);
        let grip = grip_point(
            &ArmPose {
                position_m: [0.0, 0.0, 0.2],
                euler_rad: [std::f32::consts::PI, 0.0, 0.0],
            },
            0.015,
        );
        assert!(
            (grip[2] - 0.215).abs() < 1e-6,
            "tool z points down: the grip is above the TCP"
        );
    }
}
