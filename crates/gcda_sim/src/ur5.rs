//! UR5 kinematics: standard Denavit-Hartenberg forward kinematics and the closed-form inverse.
//!
//! Parameters are Universal Robots' published DH table for the UR5 (CB3/e-series share it):
//! `d1 = 0.089159, a2 = -0.425, a3 = -0.39225, d4 = 0.10915, d5 = 0.09465, d6 = 0.0823` (m),
//! `alpha = [pi/2, 0, 0, pi/2, -pi/2, 0]`, `T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`.
//! The inverse follows the classic analytic solution (Hawkins 2013; Andersen 2018): up to eight
//! solutions from the shoulder (2) x wrist (2) x elbow (2) branches; each is checked through the
//! forward kinematics, shifted by multiples of `2 pi` to the representative nearest the current
//! joints inside the limits, and the nearest one is returned. No target is ever clipped: a pose
//! out of reach is reported as [`SimError::Unreachable`].
//!
//! All poses here are `base_from_flange` in the arm's base frame, `f64`.

use crate::error::SimError;
use gcda_types::ArmSide;
use rapier3d::glamx::glam::{DMat3, DMat4, DVec3};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Number of joints of a UR5.
pub const NUM_JOINTS: usize = 6;

/// Joint angles, radians: base, shoulder, elbow, wrist 1, wrist 2, wrist 3.
pub type Joints = [f64; NUM_JOINTS];

/// UR5 DH link offsets `d_i`, metres.
pub const UR5_D_M: [f64; 6] = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823];
/// UR5 DH link lengths `a_i`, metres.
pub const UR5_A_M: [f64; 6] = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0];
/// UR5 DH twists `alpha_i`, radians.
pub const UR5_ALPHA_RAD: [f64; 6] = [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0];

/// Joint limits of one arm, radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower limits per joint.
    pub min_rad: Joints,
    /// Upper limits per joint.
    pub max_rad: Joints,
    /// Largest speed per joint, radians per second.
    pub max_speed_rad_s: Joints,
}

impl JointLimits {
    /// The UR5's limits: +-2 pi on every joint, except the elbow at +-pi (as `ur_description`'s
    /// "limited" model, which keeps the forearm out of the upper arm); 180 deg/s on every joint
    /// (Universal Robots' UR5 datasheet), 0.63 rad per 5 Hz tick.
    pub const UR5: JointLimits = JointLimits {
        min_rad: [-TAU, -TAU, -PI, -TAU, -TAU, -TAU],
        max_rad: [TAU, TAU, PI, TAU, TAU, TAU],
        max_speed_rad_s: [PI; NUM_JOINTS],
    };

    /// Checks every joint; the first one out of its range is an error.
    pub fn check(&self, q: &Joints) -> Result<(), SimError> {
        for (joint, &position_rad) in q.iter().enumerate() {
            let (min_rad, max_rad) = (self.min_rad[joint], self.max_rad[joint]);
            if !(min_rad..=max_rad).contains(&position_rad) {
                return Err(SimError::JointOutOfLimit {
                    joint,
                    position_rad,
                    min_rad,
                    max_rad,
                });
            }
        }
        Ok(())
    }
}

/// A UR5 arm: DH kinematics plus joint limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ur5 {
    /// Joint limits used by the inverse kinematics.
    pub limits: JointLimits,
}

impl Default for Ur5 {
    fn default() -> Self {
        Self {
            limits: JointLimits::UR5,
        }
    }
}

fn dh(i: usize, q: f64) -> DMat4 {
    let (st, ct) = q.sin_cos();
    let (sa, ca) = UR5_ALPHA_RAD[i].sin_cos();
    let (a, d) = (UR5_A_M[i], UR5_D_M[i]);
    // Column-major: Rz(q) Tz(d) Tx(a) Rx(alpha).
    DMat4::from_cols_array(&[
        ct,
        st,
        0.0,
        0.0, //
        -st * ca,
        ct * ca,
        sa,
        0.0, //
        st * sa,
        -ct * sa,
        ca,
        0.0, //
        a * ct,
        a * st,
        d,
        1.0,
    ])
}

fn translation(m: &DMat4) -> DVec3 {
    m.w_axis.truncate()
}

fn rotation(m: &DMat4) -> DMat3 {
    DMat3::from_mat4(*m)
}

/// Wraps to `(-pi, pi]`.
fn wrap(x: f64) -> f64 {
    let y = (x + PI).rem_euclid(TAU) - PI;
    if y <= -PI { y + TAU } else { y }
}

impl Ur5 {
    /// `base_from_flange` for joint angles `q`.
    pub fn forward(&self, q: &Joints) -> DMat4 {
        let mut m = DMat4::IDENTITY;
        for (i, &qi) in q.iter().enumerate() {
            m *= dh(i, qi);
        }
        m
    }

    /// The seven frames `base_from_frame_i` for `i = 0..=6` (frame 0 is the base, 6 the flange),
    /// used to draw the links.
    pub fn frames(&self, q: &Joints) -> [DMat4; 7] {
        let mut out = [DMat4::IDENTITY; 7];
        for i in 0..NUM_JOINTS {
            out[i + 1] = out[i] * dh(i, q[i]);
        }
        out
    }

    /// Every analytic solution for `base_from_flange` (wrapped to `(-pi, pi]`, not yet limit-checked),
    /// each verified through [`Ur5::forward`]. `q6_hint` is used for wrist 3 at the wrist
    /// singularity (`sin q5 = 0`), where it is free.
    pub fn inverse_all(&self, target: &DMat4, q6_hint: f64) -> Result<Vec<Joints>, String> {
        let (d4, d6) = (UR5_D_M[3], UR5_D_M[5]);
        let (a2, a3) = (UR5_A_M[1], UR5_A_M[2]);
        let r = rotation(target);
        let p06 = translation(target);
        let z6 = r.z_axis;
        let p05 = p06 - d6 * z6;
        let rho = (p05.x * p05.x + p05.y * p05.y).sqrt();
        if rho < d4 {
            return Err(format!(
                "wrist centre {rho:.3} m from the base axis, inside the {d4:.3} m shoulder cylinder"
            ));
        }
        let psi = p05.y.atan2(p05.x);
        let phi = (d4 / rho).clamp(-1.0, 1.0).acos();
        let mut sols = Vec::with_capacity(8);
        let mut reason = String::from("no branch closes");
        for s1 in [1.0, -1.0] {
            let q1 = psi + s1 * phi + FRAC_PI_2;
            let (sn1, c1) = q1.sin_cos();
            let c5 = (p06.x * sn1 - p06.y * c1 - d4) / d6;
            if c5.abs() > 1.0 + 1e-9 {
                reason = format!("wrist orientation infeasible (cos q5 = {c5:.3})");
                continue;
            }
            let q5a = c5.clamp(-1.0, 1.0).acos();
            for q5 in [q5a, -q5a] {
                let s5 = q5.sin();
                let q6 = if s5.abs() < 1e-9 {
                    q6_hint
                } else {
                    // X60, Y60: the base x and y axes seen from the flange (rows of R06).
                    let (x60x, x60y) = (r.x_axis.x, r.y_axis.x);
                    let (y60x, y60y) = (r.x_axis.y, r.y_axis.y);
                    ((-x60y * sn1 + y60y * c1) / s5).atan2((x60x * sn1 - y60x * c1) / s5)
                };
                // Frame 1 to frame 4: the planar 3R chain of joints 2-4.
                let t01 = dh(0, q1);
                let t45 = dh(4, q5);
                let t56 = dh(5, q6);
                let t14 = t01.inverse() * *target * (t45 * t56).inverse();
                let p14 = translation(&t14);
                let (px, py) = (p14.x, p14.y);
                let c3 = (px * px + py * py - a2 * a2 - a3 * a3) / (2.0 * a2 * a3);
                if c3.abs() > 1.0 + 1e-9 {
                    reason = format!(
                        "out of reach: wrist {:.3} m from the shoulder, arm spans {:.3} m",
                        (px * px + py * py).sqrt(),
                        -(a2 + a3)
                    );
                    continue;
                }
                let q3a = c3.clamp(-1.0, 1.0).acos();
                for q3 in [q3a, -q3a] {
                    let (s3, c3) = q3.sin_cos();
                    let q2 = py.atan2(px) - (a3 * s3).atan2(a2 + a3 * c3);
                    let r14 = rotation(&t14);
                    let phi234 = r14.x_axis.y.atan2(r14.x_axis.x);
                    let q4 = phi234 - q2 - q3;
                    let q = [wrap(q1), wrap(q2), wrap(q3), wrap(q4), wrap(q5), wrap(q6)];
                    if pose_error(&self.forward(&q), target) < 1e-6 {
                        sols.push(q);
                    }
                }
            }
        }
        if sols.is_empty() { Err(reason) } else { Ok(sols) }
    }

    /// The solution nearest `current` (joint-space distance, each joint shifted by multiples of
    /// `2 pi` to its representative nearest `current` inside the limits).
    pub fn inverse(&self, arm: ArmSide, target: &DMat4, current: &Joints) -> Result<Joints, SimError> {
        let sols = self
            .inverse_all(target, current[5])
            .map_err(|reason| SimError::Unreachable { arm, reason })?;
        let mut best: Option<(f64, Joints)> = None;
        for sol in sols {
            let Some(q) = self.nearest_representative(&sol, current) else {
                continue;
            };
            // Weight the big joints more: they sweep the arm through the scene.
            let w = [2.0, 2.0, 1.5, 1.0, 1.0, 0.5];
            let dist: f64 = (0..NUM_JOINTS).map(|i| w[i] * (q[i] - current[i]).powi(2)).sum();
            if best.as_ref().is_none_or(|(d, _)| dist < *d) {
                best = Some((dist, q));
            }
        }
        best.map(|(_, q)| q).ok_or_else(|| SimError::Unreachable {
            arm,
            reason: "every inverse-kinematics solution violates a joint limit".to_string(),
        })
    }

    fn nearest_representative(&self, sol: &Joints, current: &Joints) -> Option<Joints> {
        let mut q = *sol;
        for i in 0..NUM_JOINTS {
            let (lo, hi) = (self.limits.min_rad[i], self.limits.max_rad[i]);
            let k = ((current[i] - sol[i]) / TAU).round();
            let mut best: Option<f64> = None;
            for dk in [-1.0, 0.0, 1.0] {
                let cand = sol[i] + (k + dk) * TAU;
                if (lo..=hi).contains(&cand)
                    && best.is_none_or(|b| (cand - current[i]).abs() < (b - current[i]).abs())
                {
                    best = Some(cand);
                }
            }
            q[i] = best?;
        }
        Some(q)
    }
}

/// Position error (m) plus orientation error (Frobenius norm of the rotation difference) of two
/// poses; zero when equal.
pub fn pose_error(a: &DMat4, b: &DMat4) -> f64 {
    let dp = (translation(a) - translation(b)).length();
    let dr = rotation(a) - rotation(b);
    let fro = (dr.x_axis.length_squared() + dr.y_axis.length_squared() + dr.z_axis.length_squared()).sqrt();
    dp + fro
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn joints() -> impl Strategy<Value = Joints> {
        // Stay away from the elbow's +-pi limit so nearest-representative shifting cannot fail.
        [
            -3.0f64..3.0,
            -3.0f64..3.0,
            -2.9f64..2.9,
            -3.0f64..3.0,
            -3.0f64..3.0,
            -3.0f64..3.0,
        ]
    }

    #[test]
    fn zero_pose_matches_ur_dh() {
        // At q = 0 the UR5 lies stretched along -x: flange at x = a2 + a3, y = -(d4 + d6), z = d1 - d5.
        let m = Ur5::default().forward(&[0.0; 6]);
        let p = translation(&m);
        assert!((p.x - (-0.81725)).abs() < 1e-9, "{p:?}");
        assert!((p.y - (-0.19145)).abs() < 1e-9, "{p:?}");
        assert!((p.z - (0.089159 - 0.09465)).abs() < 1e-9, "{p:?}");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        #[test]
        fn fk_of_ik_is_the_pose(q in joints()) {
            let ur = Ur5::default();
            let target = ur.forward(&q);
            let sols = ur.inverse_all(&target, q[5]).map_err(TestCaseError::fail)?;
            prop_assert!(!sols.is_empty());
            for s in &sols {
                prop_assert!(pose_error(&ur.forward(s), &target) < 1e-6);
            }
            // The nearest solution to the generating joints is (up to 2 pi) those joints.
            let near = ur.inverse(ArmSide::Right, &target, &q).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert!(pose_error(&ur.forward(&near), &target) < 1e-6);
            let d: f64 = near.iter().zip(&q).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            prop_assert!(d < 1e-4, "nearest {near:?} vs generating {q:?}");
        }
    }

    #[test]
    fn poses_at_and_near_the_wrist_singularity_are_solved() {
        // A held arm asks for its own FK pose; near sin q5 = 0 wrist 3 is (nearly) free and must
        // not make every branch fail the FK check.
        let ur = Ur5::default();
        for q5 in [0.0, 1e-10, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4, -1e-7, PI - 1e-7] {
            let q = [0.4, -1.3, 1.4, -1.6, q5, 0.7];
            let target = ur.forward(&q);
            let near = ur
                .inverse(ArmSide::Right, &target, &q)
                .unwrap_or_else(|e| panic!("q5 = {q5}: {e}"));
            let err = pose_error(&ur.forward(&near), &target);
            assert!(err < 1e-5, "q5 = {q5}: pose error {err}");
        }
    }

    #[test]
    fn far_target_is_unreachable() {
        let ur = Ur5::default();
        let mut m = ur.forward(&[0.3, -1.2, 1.0, -1.4, -1.57, 0.0]);
        m.w_axis.x = 1.5;
        let err = ur.inverse(ArmSide::Left, &m, &[0.0; 6]).unwrap_err();
        assert!(
            matches!(
                err,
                SimError::Unreachable {
                    arm: ArmSide::Left,
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().contains("reach"), "{err}");
    }

    #[test]
    fn limits_are_checked() {
        let lim = JointLimits::UR5;
        assert!(lim.check(&[0.0, 0.0, 3.5, 0.0, 0.0, 0.0]).is_err());
        assert!(lim.check(&[6.0, -6.0, 3.0, 0.0, 0.0, 0.0]).is_ok());
    }
}
