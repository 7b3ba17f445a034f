//! Ray-cast renderer: one ray per pixel against the rapier scene, Lambert shading with a key light.
//!
//! A pixel's colour comes from the collider it hits: [`Material`] is packed into the collider's
//! `user_data` (RGB, a procedural pattern such as banana spots or a checker cloth, and its seed).
//! The global image a dataset records ([`render_global_as_runtime`]) is bit-identical to the
//! runtime's bilinear resize of the raw camera image, rendering only the raw pixels that resize
//! reads; [`render_global`] (one ray per global pixel, optionally `n x n`) is a cheaper picture.
//! The foveated window is a sub-window of the raw camera at raw resolution, placed by
//! [`VisionPreset::fovea_origin_px`] (bit-identical to cropping a raw render). Rows are rendered in parallel with
//! rayon; output is deterministic regardless of the thread count.

use crate::camera::{PinholeCamera, StereoRig};
use crate::error::SimError;
use gcda_types::{Bimanual, Gaze, Resolution, RgbImage, StereoImage, VisionPreset, linear_taps};
use rapier3d::prelude::{PhysicsWorld, Ray, Vector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// A procedural surface pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Pattern {
    /// Uniform colour.
    Plain,
    /// Brown sugar spots (banana peel); the seed places them.
    Spots {
        /// Pattern seed.
        seed: u32,
        /// Percentage of 8 mm cells that carry a spot.
        density_pct: u8,
    },
    /// A checker cloth of `cell_mm` squares in the collider's local x-y plane.
    Checker {
        /// Cell size, millimetres.
        cell_mm: u8,
    },
    /// Diagonal stripes (distractor texture).
    Stripes {
        /// Stripe width, millimetres.
        width_mm: u8,
    },
}

/// The look of a collider.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Material {
    /// Base colour.
    pub rgb: [u8; 3],
    /// Surface pattern.
    pub pattern: Pattern,
}

impl Material {
    /// A plain material.
    pub const fn plain(rgb: [u8; 3]) -> Self {
        Self {
            rgb,
            pattern: Pattern::Plain,
        }
    }

    /// Packs the material into a collider's `user_data`.
    pub fn to_user_data(self) -> u128 {
        let rgb = ((self.rgb[0] as u128) << 16) | ((self.rgb[1] as u128) << 8) | self.rgb[2] as u128;
        let (kind, a, b): (u128, u128, u128) = match self.pattern {
            Pattern::Plain => (0, 0, 0),
            Pattern::Spots { seed, density_pct } => (1, seed as u128, density_pct as u128),
            Pattern::Checker { cell_mm } => (2, cell_mm as u128, 0),
            Pattern::Stripes { width_mm } => (3, width_mm as u128, 0),
        };
        rgb | (kind << 24) | (a << 32) | (b << 64)
    }

    /// Unpacks a material from `user_data` (unknown kinds render plain).
    pub fn from_user_data(ud: u128) -> Self {
        let rgb = [
            ((ud >> 16) & 255) as u8,
            ((ud >> 8) & 255) as u8,
            (ud & 255) as u8,
        ];
        let a = ((ud >> 32) & 0xffff_ffff) as u32;
        let b = ((ud >> 64) & 255) as u8;
        let pattern = match (ud >> 24) & 255 {
            1 => Pattern::Spots {
                seed: a,
                density_pct: b,
            },
            2 => Pattern::Checker { cell_mm: a as u8 },
            3 => Pattern::Stripes { width_mm: a as u8 },
            _ => Pattern::Plain,
        };
        Self { rgb, pattern }
    }

    /// Colour at a point given in the collider's local frame, metres.
    fn albedo(&self, p_local: Vector) -> [f32; 3] {
        let base = [self.rgb[0] as f32, self.rgb[1] as f32, self.rgb[2] as f32];
        let k = match self.pattern {
            Pattern::Plain => return base,
            Pattern::Spots { seed, density_pct } => {
                let cell = 0.008;
                let c = (p_local / cell).floor();
                let h = hash3(c.x as i32, c.y as i32, c.z as i32, seed);
                if (h % 100) as u8 >= density_pct {
                    return base;
                }
                let jitter = Vector::new(
                    ((h >> 8) & 255) as f32 / 255.0,
                    ((h >> 16) & 255) as f32 / 255.0,
                    ((h >> 24) & 255) as f32 / 255.0,
                );
                let centre = (c + Vector::splat(0.25) + jitter * 0.5) * cell;
                let r = 0.0015 + 0.0015 * ((h >> 4) & 15) as f32 / 15.0;
                if (p_local - centre).length() < r {
                    return [base[0] * 0.35, base[1] * 0.25, base[2] * 0.15];
                }
                return base;
            }
            Pattern::Checker { cell_mm } => {
                let cell = cell_mm.max(1) as f32 * 1e-3;
                let s = ((p_local.x / cell).floor() as i64 + (p_local.y / cell).floor() as i64).rem_euclid(2);
                if s == 0 { 0.9 } else { 1.08 }
            }
            Pattern::Stripes { width_mm } => {
                let w = width_mm.max(1) as f32 * 1e-3;
                let s = (((p_local.x + p_local.y + p_local.z) / w).floor() as i64).rem_euclid(2);
                if s == 0 { 0.7 } else { 1.0 }
            }
        };
        [
            (base[0] * k).min(255.0),
            (base[1] * k).min(255.0),
            (base[2] * k).min(255.0),
        ]
    }
}

fn hash3(x: i32, y: i32, z: i32, seed: u32) -> u32 {
    let mut h = (x as u32).wrapping_mul(0x8da6_b343)
        ^ (y as u32).wrapping_mul(0xd816_3841)
        ^ (z as u32).wrapping_mul(0xcb1a_b31f)
        ^ seed.wrapping_mul(0x9e37_79b9);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297a_2d39);
    h ^ (h >> 15)
}

/// Lighting and sampling options.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RenderOptions {
    /// Cast a shadow ray towards the key light from every hit.
    pub shadows: bool,
    /// Direction towards the key light (world frame, need not be unit).
    pub light_dir: [f32; 3],
    /// Ambient fraction of the albedo, `[0, 1]`.
    pub ambient: f32,
    /// Colour where a ray hits nothing.
    pub background_rgb: [u8; 3],
    /// Rays per global pixel along each axis (1 = centre sample; `n` averages `n x n`).
    pub global_supersample: u32,
    /// Longest ray, metres.
    pub max_distance_m: f32,
}

/// The bench's lighting: an overhead key light slightly behind the table (`light_dir` points from
/// the scene towards it) with hard shadows, as under a room's ceiling lights. Shadows are on by
/// default because they are the height cue a teleoperator (and a network) has in a real camera
/// image: the hand's shadow falls below it in the image and meets the fingertips when they touch
/// the table. Without them the last centimetre of a descent is invisible from one view: at the
/// `sim` preset a 12 mm height change moves the fingertips ~2 px in the image, the same as a
/// 12 mm move away from the camera, and stereo disparity changes by ~0.2 px (session-5
/// diagnosis of PickCoin's local network stopping above the coin). Cost: one shadow ray per lit
/// hit (`cargo bench -p gcda_sim --bench step`).
impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            shadows: true,
            light_dir: [0.0, 0.25, 1.0],
            ambient: 0.35,
            background_rgb: [30, 30, 40],
            global_supersample: 1,
            max_distance_m: 6.0,
        }
    }
}

/// Length of a shadow ray, metres (the arms reach at most ~0.9 m above the table).
const SHADOW_RAY_M: f32 = 1.2;

fn shade(world: &PhysicsWorld, ray: &Ray, opts: &RenderOptions, light: Vector) -> [f32; 3] {
    let qp = world.query_pipeline();
    let Some((h, hit)) = qp.cast_ray_and_get_normal(ray, opts.max_distance_m, true) else {
        let b = opts.background_rgb;
        return [b[0] as f32, b[1] as f32, b[2] as f32];
    };
    let Some(col) = world.colliders.get(h) else {
        return [255.0, 0.0, 255.0];
    };
    let p = ray.point_at(hit.time_of_impact);
    let mut n = hit.normal;
    if n.dot(ray.dir) > 0.0 {
        n = -n;
    }
    let mat = Material::from_user_data(col.user_data);
    let albedo = mat.albedo(col.position().inverse_transform_point(p));
    let mut lam = n.dot(light).max(0.0);
    if opts.shadows && lam > 0.0 {
        let shadow_ray = Ray::new(p + n * 1e-3 + light * 4e-3, light);
        // Nothing on the bench stands higher than ~1 m above a lit surface; the short ray keeps
        // the shadow test's BVH traversal to the objects that can cast one.
        if qp.cast_ray(&shadow_ray, SHADOW_RAY_M, true).is_some() {
            lam = 0.0;
        }
    }
    let k = opts.ambient + (1.0 - opts.ambient) * lam;
    [albedo[0] * k, albedo[1] * k, albedo[2] * k]
}

/// Renders a window of `cam`'s pixel grid: output pixel `(i, j)` samples the raw pixel area
/// `origin_px + [i, i + 1) * scale` (with `samples x samples` rays averaged inside it).
pub fn render_window(
    world: &PhysicsWorld,
    cam: &PinholeCamera,
    origin_px: [f32; 2],
    out: Resolution,
    scale: f32,
    samples: u32,
    opts: &RenderOptions,
) -> RgbImage {
    let light = Vector::from(opts.light_dir).normalize_or(Vector::Z);
    let (w, h) = (out.width as usize, out.height as usize);
    let mut data = vec![0u8; w * h * 3];
    let n = samples.max(1);
    data.par_chunks_mut(w * 3).enumerate().for_each(|(j, row)| {
        for i in 0..w {
            let mut acc = [0.0f32; 3];
            for sy in 0..n {
                for sx in 0..n {
                    let u = origin_px[0] + (i as f32 + (sx as f32 + 0.5) / n as f32) * scale;
                    let v = origin_px[1] + (j as f32 + (sy as f32 + 0.5) / n as f32) * scale;
                    let c = shade(world, &cam.ray([u, v]), opts, light);
                    acc[0] += c[0];
                    acc[1] += c[1];
                    acc[2] += c[2];
                }
            }
            let inv = 1.0 / (n * n) as f32;
            for k in 0..3 {
                row[i * 3 + k] = (acc[k] * inv).round().clamp(0.0, 255.0) as u8;
            }
        }
    });
    RgbImage {
        width: out.width,
        height: out.height,
        data,
    }
}

/// The raw stereo image at the preset's raw resolution.
pub fn render_raw(world: &PhysicsWorld, rig: &StereoRig, opts: &RenderOptions) -> StereoImage {
    rig.eyes
        .map(|_, cam| render_window(world, &cam, [0.0, 0.0], cam.resolution, 1.0, 1, opts))
}

/// The global stereo image rendered directly at `preset.global`, `opts.global_supersample` rays
/// per pixel and axis (default 1: point-sampled). Cheaper than [`render_global_as_runtime`] but not the
/// runtime's resized image ([`render_global_as_runtime`]): for pictures, not for datasets.
pub fn render_global(
    world: &PhysicsWorld,
    rig: &StereoRig,
    preset: &VisionPreset,
    opts: &RenderOptions,
) -> StereoImage {
    let scale = preset.raw.width as f32 / preset.global.width as f32;
    rig.eyes.map(|_, cam| {
        render_window(
            world,
            &cam,
            [0.0, 0.0],
            preset.global,
            scale,
            opts.global_supersample,
            opts,
        )
    })
}

/// The global stereo image exactly as the runtime makes it from a camera frame: the raw image
/// resized bilinearly ([`RgbImage::resize_linear`], `gcda_runtime::views::global_view`) to
/// `preset.global` — but only the raw pixels the resize reads are ray-cast ([`linear_taps`]: 2 of
/// every 4 columns and rows at the sim preset, 2 of 10 at the paper's), each exactly as
/// [`render_raw`] would, so the result is bit-identical to resizing a full raw render at a
/// quarter (sim) or a 25th (paper) of its cost.
///
/// Datasets are recorded with it so that the networks train on the images they see in closed
/// loop. ([`render_global`] casts one ray per global pixel at the block's centre: a different
/// image, and a 2 cm coin — about 1.5 global pixels at the sim preset — looks different in it.)
pub fn render_global_as_runtime(
    world: &PhysicsWorld,
    rig: &StereoRig,
    preset: &VisionPreset,
    opts: &RenderOptions,
) -> StereoImage {
    let light = Vector::from(opts.light_dir).normalize_or(Vector::Z);
    rig.eyes.map(|_, cam| {
        let raw = cam.resolution;
        let needed = |n_in: u32, n_out: u32| {
            let mut keep = vec![false; n_in as usize];
            for (a, b, _) in linear_taps(n_in, n_out) {
                keep[a as usize] = true;
                keep[b as usize] = true;
            }
            keep
        };
        let cols = needed(raw.width, preset.global.width);
        let rows = needed(raw.height, preset.global.height);
        let w = raw.width as usize;
        let mut data = vec![0u8; w * raw.height as usize * 3];
        data.par_chunks_mut(w * 3).enumerate().for_each(|(j, row)| {
            if !rows[j] {
                return;
            }
            for (i, _) in cols.iter().enumerate().filter(|(_, k)| **k) {
                // The same ray and rounding as `render_window` at scale 1, one sample.
                let c = shade(world, &cam.ray([i as f32 + 0.5, j as f32 + 0.5]), opts, light);
                for k in 0..3 {
                    row[i * 3 + k] = c[k].round().clamp(0.0, 255.0) as u8;
                }
            }
        });
        let sparse = RgbImage {
            width: raw.width,
            height: raw.height,
            data,
        };
        sparse.resize_linear(preset.global.width, preset.global.height)
    })
}

/// The foveated stereo window centred at `gaze` (each eye at its own gaze point), raw resolution.
pub fn render_fovea(
    world: &PhysicsWorld,
    rig: &StereoRig,
    preset: &VisionPreset,
    gaze: &Gaze,
    opts: &RenderOptions,
) -> StereoImage {
    let centres = Bimanual::new(gaze.left_px, gaze.right_px);
    rig.eyes.map(|side, cam| {
        let o = preset.fovea_origin_px(*centres.get(side));
        render_window(
            world,
            &cam,
            [o[0] as f32, o[1] as f32],
            preset.fovea,
            1.0,
            1,
            opts,
        )
    })
}

/// Draws a one-pixel rectangle outline (pixel coordinates of the image).
pub fn draw_rect(img: &mut RgbImage, x0: i64, y0: i64, w: i64, h: i64, rgb: [u8; 3]) {
    for x in x0..x0 + w {
        img.put_pixel(x, y0, rgb);
        img.put_pixel(x, y0 + h - 1, rgb);
    }
    for y in y0..y0 + h {
        img.put_pixel(x0, y, rgb);
        img.put_pixel(x0 + w - 1, y, rgb);
    }
}

/// Draws a cross of half-size `r` pixels.
pub fn draw_cross(img: &mut RgbImage, x: i64, y: i64, r: i64, rgb: [u8; 3]) {
    for d in -r..=r {
        img.put_pixel(x + d, y, rgb);
        img.put_pixel(x, y + d, rgb);
    }
}

/// A picture for people: the raw stereo image with the gaze (green cross) and the fovea window
/// (yellow box) drawn on each eye.
pub fn render_picture(
    world: &PhysicsWorld,
    rig: &StereoRig,
    preset: &VisionPreset,
    gaze: &Gaze,
    opts: &RenderOptions,
) -> StereoImage {
    let mut raw = render_raw(world, rig, opts);
    let centres = Bimanual::new(gaze.left_px, gaze.right_px);
    for side in gcda_types::ArmSide::BOTH {
        let c = *centres.get(side);
        let o = preset.fovea_origin_px(c);
        let img = raw.get_mut(side);
        let r = (preset.raw.width / 100).max(3) as i64;
        draw_rect(
            img,
            o[0] as i64,
            o[1] as i64,
            preset.fovea.width as i64,
            preset.fovea.height as i64,
            [255, 230, 0],
        );
        draw_cross(img, c[0].round() as i64, c[1].round() as i64, r, [0, 255, 0]);
    }
    raw
}

/// Places the two eyes side by side in one image (left eye on the left).
pub fn side_by_side(stereo: &StereoImage) -> RgbImage {
    let (l, r) = (&stereo.left, &stereo.right);
    let w = l.width + r.width;
    let h = l.height.max(r.height);
    let mut out = RgbImage::black(w, h);
    for (img, x_off) in [(l, 0u32), (r, l.width)] {
        for y in 0..img.height {
            let src = (y * img.width * 3) as usize..((y + 1) * img.width * 3) as usize;
            let dst = ((y * w + x_off) * 3) as usize;
            out.data[dst..dst + (img.width * 3) as usize].copy_from_slice(&img.data[src]);
        }
    }
    out
}

/// Writes an RGB image as PNG.
pub fn write_png(path: &std::path::Path, img: &RgbImage) -> Result<(), SimError> {
    let err = |reason: String| SimError::Png {
        path: path.display().to_string(),
        reason,
    };
    let f = std::fs::File::create(path).map_err(|e| err(e.to_string()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(f), img.width, img.height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().map_err(|e| err(e.to_string()))?;
    w.write_image_data(&img.data).map_err(|e| err(e.to_string()))?;
    w.finish().map_err(|e| err(e.to_string()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn material_roundtrips_through_user_data() {
        for m in [
            Material::plain([1, 2, 3]),
            Material {
                rgb: [240, 210, 60],
                pattern: Pattern::Spots {
                    seed: 0xdead_beef,
                    density_pct: 17,
                },
            },
            Material {
                rgb: [9, 8, 7],
                pattern: Pattern::Checker { cell_mm: 50 },
            },
            Material {
                rgb: [9, 8, 7],
                pattern: Pattern::Stripes { width_mm: 6 },
            },
        ] {
            assert_eq!(Material::from_user_data(m.to_user_data()), m);
        }
    }
}
