//! The stereo camera: a pinhole pair on the pan-tilt mount (paper: ZED mini, pan 0, tilt -0.9 rad).
//!
//! World frame of the bench: `x` to the right as seen from the robot, `y` forward (away from the
//! robot, across the table), `z` up; the table top is `z = 0`. Camera frames follow OpenCV: `x`
//! right, `y` down, `z` along the optical axis. Pixel `(u, v)` has its origin at the top-left
//! corner of the image; pixel `(i, j)` covers `[i, i + 1) x [j, j + 1)`.
//!
//! Intrinsics are those of the raw image of a [`VisionPreset`]: `fx = fy = 0.547 * width` (about
//! 700 px at 1280 px, an 85 degree horizontal field of view like the ZED mini at HD720), principal
//! point at the image centre.

use gcda_types::{Bimanual, Gaze, Resolution, VisionPreset};
use rapier3d::prelude::{Pose, Ray, Rotation, Vector};
use serde::{Deserialize, Serialize};

/// Focal length as a fraction of the raw image width.
pub const FOCAL_PER_WIDTH: f32 = 0.547;

/// Where the camera sits and how it is aimed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraMount {
    /// Midpoint between the two eyes in the world frame, metres.
    pub center_m: [f32; 3],
    /// Pan about the world `z` axis, radians (0 looks along `+y`).
    pub pan_rad: f32,
    /// Tilt about the camera's horizontal axis, radians (negative looks down).
    pub tilt_rad: f32,
    /// Distance between the two eyes, metres.
    pub baseline_m: f32,
}

impl CameraMount {
    /// The paper's mount: pan 0, tilt -0.9 rad, ZED-mini baseline 6.3 cm; centred between the
    /// arm bases, slightly behind them and 0.78 m above the table.
    pub const PAPER: CameraMount = CameraMount {
        center_m: [0.0, -0.50, 0.78],
        pan_rad: 0.0,
        tilt_rad: -0.9,
        baseline_m: 0.063,
    };
}

/// One pinhole eye.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeCamera {
    /// `world_from_camera` (OpenCV camera frame).
    pub world_from_camera: Pose,
    /// Focal lengths, pixels.
    pub focal_px: [f32; 2],
    /// Principal point, pixels.
    pub principal_px: [f32; 2],
    /// Image size, pixels.
    pub resolution: Resolution,
}

impl PinholeCamera {
    /// Projects a world point to pixel coordinates; `None` behind the camera.
    pub fn project(&self, point_world: Vector) -> Option<[f32; 2]> {
        let p = self.world_from_camera.inverse_transform_point(point_world);
        if p.z <= 1e-4 {
            return None;
        }
        Some([
            self.focal_px[0] * p.x / p.z + self.principal_px[0],
            self.focal_px[1] * p.y / p.z + self.principal_px[1],
        ])
    }

    /// The ray through pixel coordinates `(u, v)` (unit direction).
    pub fn ray(&self, uv_px: [f32; 2]) -> Ray {
        let d = Vector::new(
            (uv_px[0] - self.principal_px[0]) / self.focal_px[0],
            (uv_px[1] - self.principal_px[1]) / self.focal_px[1],
            1.0,
        )
        .normalize();
        Ray::new(
            self.world_from_camera.translation,
            self.world_from_camera.rotation * d,
        )
    }

    /// Whether pixel coordinates fall inside the image.
    pub fn contains(&self, uv_px: [f32; 2]) -> bool {
        uv_px[0] >= 0.0
            && uv_px[1] >= 0.0
            && uv_px[0] < self.resolution.width as f32
            && uv_px[1] < self.resolution.height as f32
    }
}

/// The stereo pair: the left eye in `left`, the right eye in `right`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoRig {
    /// The two eyes.
    pub eyes: Bimanual<PinholeCamera>,
}

impl StereoRig {
    /// Builds the rig of `mount` at the raw resolution of `preset`.
    pub fn new(mount: &CameraMount, preset: &VisionPreset) -> Self {
        let forward = Vector::new(
            mount.tilt_rad.cos() * -mount.pan_rad.sin(),
            mount.tilt_rad.cos() * mount.pan_rad.cos(),
            mount.tilt_rad.sin(),
        );
        let right = Vector::new(mount.pan_rad.cos(), mount.pan_rad.sin(), 0.0);
        let down = forward.cross(right);
        let rot = Rotation::from_mat3(&rapier3d::prelude::Matrix::from_cols(right, down, forward));
        let center = Vector::from(mount.center_m);
        let res = preset.raw;
        let f = FOCAL_PER_WIDTH * res.width as f32;
        let eye = |sign: f32| PinholeCamera {
            world_from_camera: Pose::from_parts(center + right * (sign * 0.5 * mount.baseline_m), rot),
            focal_px: [f, f],
            principal_px: [0.5 * res.width as f32, 0.5 * res.height as f32],
            resolution: res,
        };
        Self {
            eyes: Bimanual::new(eye(-1.0), eye(1.0)),
        }
    }

    /// Projects a world point into both eyes: the gaze of someone looking exactly at it.
    pub fn project_gaze(&self, point_world: Vector) -> Option<Gaze> {
        let l = self.eyes.left.project(point_world)?;
        let r = self.eyes.right.project(point_world)?;
        Some(Gaze {
            left_px: l,
            right_px: r,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn optical_axis_is_tilted_down() {
        let rig = StereoRig::new(&CameraMount::PAPER, &VisionPreset::SIM);
        let c = rig.eyes.left;
        let ray = c.ray([256.0, 144.0]);
        assert!((ray.dir.z - (-0.9f32).sin()).abs() < 1e-5, "{:?}", ray.dir);
        // A point on the axis projects to the principal point; the eyes are a baseline apart.
        let p = ray.point_at(0.5);
        let uv = c.project(p).unwrap();
        assert!(
            (uv[0] - 256.0).abs() < 1e-3 && (uv[1] - 144.0).abs() < 1e-3,
            "{uv:?}"
        );
        let d = rig.eyes.right.world_from_camera.translation - rig.eyes.left.world_from_camera.translation;
        assert!((d.length() - 0.063).abs() < 1e-6 && d.x > 0.0);
    }

    #[test]
    fn disparity_puts_the_right_eye_left() {
        let rig = StereoRig::new(&CameraMount::PAPER, &VisionPreset::PAPER);
        let g = rig.project_gaze(Vector::new(0.05, 0.1, 0.0)).unwrap();
        // A point in front of both eyes appears further left in the right image.
        assert!(g.right_px[0] < g.left_px[0], "{g:?}");
        assert!((g.right_px[1] - g.left_px[1]).abs() < 1e-3);
        // A point above the table spot appears higher in the image (v grows downwards).
        let up = rig.project_gaze(Vector::new(0.05, 0.1, 0.2)).unwrap();
        assert!(up.left_px[1] < g.left_px[1]);
    }
}
