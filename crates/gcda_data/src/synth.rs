//! Synthetic episodes for tests, benchmarks and demos: smooth trajectories and images that look
//! like rendered scenes (shaded background, a lit table, shaded objects with hard edges), so PNG
//! sizes and decode times are representative (neither noise nor flat colour).

use crate::frame::{Episode, EpisodeMeta, Frame};
use gcda_types::{
    Action, ActionTypeLabel, AnnotationProvenance, ArmPose, ArmState, BimanualState, ForceTorque, Gaze,
    HardToReachCase, Resolution, RgbImage, StereoImage, SubtaskId,
};

fn hash(mut x: u64) -> u64 {
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51afd7ed558ccd);
    x ^= x >> 33;
    x = x.wrapping_mul(0xc4ceb9fe1a85ec53);
    x ^ (x >> 33)
}

fn unit(seed: u64, k: u64) -> f32 {
    (hash(seed.wrapping_mul(1_000_003).wrapping_add(k)) % 10_000) as f32 / 10_000.0
}

/// A rendered-looking RGB image: `t` in `[0, 1]` moves the objects, `eye` shifts them a little
/// (stereo), `seed` changes colours and layout.
pub fn scene(res: Resolution, seed: u64, t: f32, eye: u32) -> RgbImage {
    let (w, h) = (res.width as f32, res.height as f32);
    let horizon = h * (0.42 + 0.08 * unit(seed, 1));
    let tint = [
        0.6 + 0.4 * unit(seed, 2),
        0.6 + 0.4 * unit(seed, 3),
        0.6 + 0.4 * unit(seed, 4),
    ];
    let shift = if eye == 0 { 0.0 } else { -0.03 * w };
    // Objects: (cx, cy, rx, ry, colour).
    let objs: Vec<(f32, f32, f32, f32, [f32; 3])> = (0..3)
        .map(|k| {
            let base = 0.2 + 0.3 * k as f32 + 0.1 * unit(seed, 10 + k);
            let cx = w * (base + 0.08 * (t * 3.0 + k as f32).sin()) + shift;
            let cy = horizon + h * (0.15 + 0.12 * unit(seed, 20 + k) + 0.05 * t);
            let rx = w * (0.07 + 0.05 * unit(seed, 30 + k));
            let ry = rx * (0.45 + 0.4 * unit(seed, 40 + k));
            let c = [
                unit(seed, 50 + k),
                unit(seed, 60 + k),
                0.2 + 0.6 * unit(seed, 70 + k),
            ];
            (cx, cy, rx, ry, c)
        })
        .collect();
    let mut data = Vec::with_capacity(res.pixels() * 3);
    for y in 0..res.height {
        for x in 0..res.width {
            let (xf, yf) = (x as f32 + 0.5, y as f32 + 0.5);
            let mut c = if yf < horizon {
                let g = 0.55 + 0.35 * (yf / horizon);
                [g * 0.8 * tint[0], g * 0.85 * tint[1], g * tint[2]]
            } else {
                // Table: lit from the top left, wood-like stripes.
                let d = ((xf - 0.2 * w).powi(2) + (yf - horizon).powi(2)).sqrt() / w;
                let light = (1.0 - 0.7 * d).clamp(0.25, 1.0);
                let stripe = 0.92 + 0.08 * ((xf * 0.35 + yf * 0.05).sin());
                [0.62 * light * stripe, 0.45 * light * stripe, 0.3 * light * stripe]
            };
            for &(cx, cy, rx, ry, col) in &objs {
                // Shadow, then the object shaded as an ellipsoid lit from the top left.
                let (sx, sy) = ((xf - cx - 0.3 * rx) / rx, (yf - cy - 0.5 * ry) / (0.6 * ry));
                if sx * sx + sy * sy < 1.0 {
                    c = [c[0] * 0.55, c[1] * 0.55, c[2] * 0.55];
                }
                let (u, v) = ((xf - cx) / rx, (yf - cy) / ry);
                let r2 = u * u + v * v;
                if r2 < 1.0 {
                    let nz = (1.0 - r2).sqrt();
                    let lambert = (0.35 + 0.65 * (-0.5 * u - 0.6 * v + 0.62 * nz)).clamp(0.1, 1.0);
                    let spec = (-0.5 * u - 0.6 * v + 0.62 * nz).max(0.0).powi(24) * 0.6;
                    c = [
                        col[0] * lambert + spec,
                        col[1] * lambert + spec,
                        col[2] * lambert + spec,
                    ];
                }
            }
            data.extend(c.iter().map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8));
        }
    }
    RgbImage {
        width: res.width,
        height: res.height,
        data,
    }
}

/// Configuration of [`episode`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SynthConfig {
    /// Size of the left/right images.
    pub image: Resolution,
    /// Size of the fovea crops (`None`: no fovea).
    pub fovea: Option<Resolution>,
    /// Raw resolution the gaze is expressed in.
    pub raw: Resolution,
}

impl Default for SynthConfig {
    fn default() -> Self {
        let p = gcda_types::VisionPreset::SIM;
        Self {
            image: p.global,
            fovea: Some(p.fovea),
            raw: p.raw,
        }
    }
}

/// A synthetic episode of `len` frames: smooth arm trajectories, `action = s_{t+1} - s_t` (zero on
/// the last step), gaze following an object, global labels for the first half and local after.
pub fn episode(seed: u64, len: usize, cfg: &SynthConfig) -> Episode {
    let subtasks = [SubtaskId::GraspNeck, SubtaskId::ReachRight, SubtaskId::PeelRight];
    let state_at = |t: f32| -> BimanualState {
        let arm = |k: f32| ArmState {
            pose: ArmPose {
                position_m: [
                    0.3 + 0.1 * (t + k).sin(),
                    -0.2 + k * 0.4 + 0.05 * t,
                    0.2 + 0.02 * (2.0 * t).cos(),
                ],
                euler_rad: [
                    0.1 * t - 0.05 * k,
                    0.3 * (t + k).cos(),
                    gcda_types::wrap_angle_rad(2.5 + 1.5 * t + k),
                ],
            },
            gripper: (0.5 + 0.5 * (t * 2.0 + k).sin()).clamp(0.0, 1.0),
        };
        BimanualState::new(arm(0.0), arm(1.0))
    };
    let phase = unit(seed, 99) * 6.0;
    let states: Vec<BimanualState> = (0..len).map(|f| state_at(phase + f as f32 * 0.05)).collect();
    let frames = (0..len)
        .map(|f| {
            let t = f as f32 / len.max(1) as f32;
            let action = if f + 1 < len {
                Action::between(&states[f], &states[f + 1])
            } else {
                Action::default()
            };
            let gx = cfg.raw.width as f32 * (0.3 + 0.4 * t);
            let gy = cfg.raw.height as f32 * (0.55 + 0.1 * (t * 6.0).sin());
            Frame {
                images: StereoImage::new(scene(cfg.image, seed, t, 0), scene(cfg.image, seed, t, 1)),
                fovea: cfg.fovea.map(|fr| {
                    StereoImage::new(
                        scene(fr, seed ^ 0xF0, t * 2.0, 0),
                        scene(fr, seed ^ 0xF0, t * 2.0, 1),
                    )
                }),
                state: states[f],
                action,
                gaze: Gaze {
                    left_px: [gx, gy],
                    right_px: [gx - 10.0, gy],
                },
                force_torque: ForceTorque {
                    force_n: [0.5 * t, -1.0 + unit(seed, f as u64), 9.0 * t],
                    torque_nm: [0.01 * f as f32, 0.0, -0.02],
                },
                action_type: if f < len / 2 {
                    ActionTypeLabel::Global
                } else {
                    ActionTypeLabel::Local
                },
            }
        })
        .collect();
    Episode {
        meta: EpisodeMeta {
            task: gcda_types::TaskId::Banana.spec().description.to_string(),
            subtask: subtasks[(seed % 3) as usize],
            goal_frame: len.saturating_sub(1),
            annotation: AnnotationProvenance::Geometric,
            case: HardToReachCase::ALL[(seed % 3) as usize],
            seed: Some(seed),
        },
        frames,
    }
}
