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
//!
//! Rays are cast without the query pipeline's BVH traversal but with its per-collider tests, so
//! the images are those `QueryPipeline::cast_ray_and_get_normal` (primary rays) and
//! `QueryPipeline::cast_ray` (shadow rays) give, at about 60% of their cost: a primary ray tests
//! the colliders whose BVH boxes project into its 16-pixel tile of the image, a shadow ray those
//! whose boxes' shadows (projections along the light) contain its start (`EyeScene`,
//! `ShadowGrid`; a unit test compares every pixel with the BVH-traversal renderer).
//!
//! Drawing on finished images (outlines, crosses, eyes side by side, tiling, PNG export) lives in
//! [`crate::picture`]; its helpers are re-exported here.

use crate::camera::{PinholeCamera, StereoRig};
pub use crate::picture::{draw_cross, draw_rect, grid, side_by_side, write_png};
use gcda_types::{Bimanual, Gaze, Resolution, RgbImage, StereoImage, VisionPreset, linear_taps};
use rapier3d::prelude::{Collider, PhysicsWorld, Ray, RayIntersection, Vector};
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
/// 12 mm move away from the camera, and stereo disparity changes by ~0.2 px (without them
/// PickCoin's local network stops above the coin: docs/benchmarks.md). Cost: one shadow ray per
/// lit hit, ~20% of a global render (`cargo bench -p gcda_sim --bench step`).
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

/// Side of a culling tile, raw pixels.
const TILE_PX: u32 = 16;

/// How much wider than a collider's box its shadow is entered in the [`ShadowGrid`], metres (the
/// grid only culls: a wider entry costs time, never a hit).
const SHADOW_MARGIN_M: f32 = 1e-3;

/// One collider of the scene and its box in the query pipeline's BVH (the box parry tests before
/// it casts a ray on the collider).
struct Item<'a> {
    collider: &'a Collider,
    mins: Vector,
    maxs: Vector,
}

/// Where a primary ray enters the box `[mins, maxs]` (0 when it starts inside), if it does within
/// `max_toi`: parry's `Aabb::cast_local_ray(ray, max_toi, true)`, the test its BVH traversal for
/// `cast_ray_and_get_normal` makes at every node, operation for operation (`inv_dir` is
/// `1 / ray.dir`, as parry computes it per axis).
fn box_entry(mins: Vector, maxs: Vector, ray: &Ray, inv_dir: Vector, max_toi: f32) -> Option<f32> {
    let (mut tmin, mut tmax) = (0.0f32, max_toi);
    for k in 0..3 {
        if ray.dir[k] == 0.0 {
            if ray.origin[k] < mins[k] || ray.origin[k] > maxs[k] {
                return None;
            }
        } else {
            let mut near = (mins[k] - ray.origin[k]) * inv_dir[k];
            let mut far = (maxs[k] - ray.origin[k]) * inv_dir[k];
            if near > far {
                std::mem::swap(&mut near, &mut far);
            }
            tmin = tmin.max(near);
            tmax = tmax.min(far);
            if tmin > tmax {
                return None;
            }
        }
    }
    Some(tmin)
}

/// Whether a shadow ray from `origin` (direction `light`, `inv_dir` as [`shadow_inv_dir`] makes
/// it) enters the box `[mins, maxs]` before `max_toi`: the test parry's SIMD BVH traversal for
/// `cast_ray` makes at every node (`BvhNode::cast_inv_ray_simd`), operation for operation.
fn shadow_box_hit(mins: Vector, maxs: Vector, origin: Vector, inv_dir: Vector, max_toi: f32) -> bool {
    let (mut tmin, mut tmax) = (f32::NEG_INFINITY, f32::INFINITY);
    for k in 0..3 {
        let t1 = (mins[k] - origin[k]) * inv_dir[k];
        let t2 = (maxs[k] - origin[k]) * inv_dir[k];
        tmin = tmin.max(t1.min(t2));
        tmax = tmax.min(t1.max(t2));
    }
    tmax >= tmin && tmax >= 0.0 && tmin < max_toi
}

/// A direction's inverse as parry's SIMD ray traversal computes it (components below
/// `f32::EPSILON` in size become `±1 / f32::EPSILON`).
fn shadow_inv_dir(dir: Vector) -> Vector {
    let inv = |r: f32| {
        if r.abs() < f32::EPSILON {
            r.signum() / f32::EPSILON
        } else {
            1.0 / r
        }
    };
    Vector::new(inv(dir.x), inv(dir.y), inv(dir.z))
}

/// Side of a cell of the shadow grid, metres.
const SHADOW_CELL_M: f32 = 0.02;

/// A collider whose box spans more shadow cells than this along either axis (the table, the
/// floor) is tested by every shadow ray instead of being entered in the grid.
const SHADOW_BIG_CELLS: f32 = 32.0;

/// The colliders a shadow ray can hit, found by where it starts: all shadow rays are parallel (to
/// the key light), so a collider can only stop those that start inside its box's shadow, the
/// projection of its box along the light. The grid covers the plane perpendicular to the light
/// with [`SHADOW_CELL_M`] cells, each listing the colliders whose projected box overlaps it.
struct ShadowGrid {
    light: Vector,
    /// `light`'s inverse for the box tests ([`shadow_inv_dir`]).
    inv_dir: Vector,
    /// Two unit axes of the grid plane, perpendicular to `light` and to each other.
    axes: [Vector; 2],
    /// Grid-plane coordinates of the corner of cell `(0, 0)`, metres.
    origin: [f32; 2],
    cells_n: [u32; 2],
    starts: Vec<u32>,
    cells: Vec<u32>,
    /// Items in no cell: tested by every shadow ray.
    big: Vec<u32>,
}

impl ShadowGrid {
    fn new(items: &[Item<'_>], light: Vector) -> Self {
        let a0 = light.any_orthonormal_vector();
        let axes = [a0, light.cross(a0)];
        // Each item's projected box, in grid-plane coordinates.
        let rects: Vec<[f32; 4]> = items
            .iter()
            .map(|it| {
                let mut r = [f32::INFINITY, f32::INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY];
                for corner in box_corners(it.mins, it.maxs) {
                    for k in 0..2 {
                        let x = corner.dot(axes[k]);
                        r[k] = r[k].min(x - SHADOW_MARGIN_M);
                        r[k + 2] = r[k + 2].max(x + SHADOW_MARGIN_M);
                    }
                }
                r
            })
            .collect();
        let is_big = |r: &[f32; 4]| {
            !(r[2] - r[0] <= SHADOW_BIG_CELLS * SHADOW_CELL_M
                && r[3] - r[1] <= SHADOW_BIG_CELLS * SHADOW_CELL_M)
        };
        let mut big = Vec::new();
        let mut lo = [f32::INFINITY; 2];
        let mut hi = [f32::NEG_INFINITY; 2];
        for (i, r) in rects.iter().enumerate() {
            if is_big(r) {
                big.push(i as u32);
            } else {
                for k in 0..2 {
                    lo[k] = lo[k].min(r[k]);
                    hi[k] = hi[k].max(r[k + 2]);
                }
            }
        }
        let (origin, cells_n) = if lo[0] <= hi[0] && lo[1] <= hi[1] {
            let n = |k: usize| ((hi[k] - lo[k]) / SHADOW_CELL_M).floor() as u32 + 1;
            (lo, [n(0), n(1)])
        } else {
            ([0.0; 2], [0, 0])
        };
        let cell = |x: f32, k: usize| {
            (((x - origin[k]) / SHADOW_CELL_M).floor().max(0.0) as u32).min(cells_n[k].saturating_sub(1))
        };
        let ranges: Vec<Option<[u32; 4]>> = rects
            .iter()
            .map(|r| (!is_big(r)).then(|| [cell(r[0], 0), cell(r[1], 1), cell(r[2], 0), cell(r[3], 1)]))
            .collect();
        let (starts, cells) = bucket(&ranges, cells_n);
        Self {
            light,
            inv_dir: shadow_inv_dir(light),
            axes,
            origin,
            cells_n,
            starts,
            cells,
            big,
        }
    }

    /// The grid's items a ray along the light from `origin` can hit (without [`Self::big`]).
    fn candidates(&self, origin: Vector) -> &[u32] {
        let mut c = [0u32; 2];
        for (k, ck) in c.iter_mut().enumerate() {
            let x = (origin.dot(self.axes[k]) - self.origin[k]) / SHADOW_CELL_M;
            // Outside the grid (or NaN): no grid item's shadow.
            if !(x >= 0.0 && x < self.cells_n[k] as f32) {
                return &[];
            }
            *ck = (x as u32).min(self.cells_n[k] - 1);
        }
        let t = (c[1] * self.cells_n[0] + c[0]) as usize;
        &self.cells[self.starts[t] as usize..self.starts[t + 1] as usize]
    }
}

/// The eight corners of the box `[mins, maxs]`.
fn box_corners(mins: Vector, maxs: Vector) -> [Vector; 8] {
    std::array::from_fn(|c| {
        Vector::new(
            if c & 1 == 0 { mins.x } else { maxs.x },
            if c & 2 == 0 { mins.y } else { maxs.y },
            if c & 4 == 0 { mins.z } else { maxs.z },
        )
    })
}

/// Buckets items into a `n[0] x n[1]` grid (row-major): item `i` goes into the cells of its
/// inclusive range `[x0, y0, x1, y1]` (none for `None`). Returns `(starts, cells)`: the items of
/// cell `t` are `cells[starts[t]..starts[t + 1]]`, in item order.
fn bucket(ranges: &[Option<[u32; 4]>], n: [u32; 2]) -> (Vec<u32>, Vec<u32>) {
    let n_cells = (n[0] * n[1]) as usize;
    let mut starts = vec![0u32; n_cells + 1];
    for r in ranges.iter().flatten() {
        for y in r[1]..=r[3] {
            for x in r[0]..=r[2] {
                starts[(y * n[0] + x) as usize + 1] += 1;
            }
        }
    }
    for t in 0..n_cells {
        starts[t + 1] += starts[t];
    }
    let mut fill = starts.clone();
    let mut cells = vec![0u32; starts[n_cells] as usize];
    for (i, r) in ranges.iter().enumerate() {
        let Some(r) = r else { continue };
        for y in r[1]..=r[3] {
            for x in r[0]..=r[2] {
                let t = (y * n[0] + x) as usize;
                cells[fill[t] as usize] = i as u32;
                fill[t] += 1;
            }
        }
    }
    (starts, cells)
}

/// The scene as one eye sees it, prepared for that eye's rays: the colliders of the query
/// pipeline's BVH, for every [`TILE_PX`]-pixel tile of the eye's image the colliders whose box
/// projects into it, and the [`ShadowGrid`].
///
/// A primary ray tests only its tile's colliders, nearest box first, with the same per-collider
/// ray cast parry's BVH traversal makes at a leaf (`Shape::cast_ray_and_get_normal`, solid), and
/// stops when the next box starts beyond the nearest hit: the nearest hit, its normal and its
/// collider are those `QueryPipeline::cast_ray_and_get_normal` finds (up to which of two colliders
/// wins an exact tie in distance, where parry's traversal order decides), without the traversal's
/// eager tests of shallow leaves (the floor and the table: ~2.6 collider tests per ray). A shadow ray tests the colliders of its cell of the
/// shadow grid whose boxes it enters, with parry's leaf ray cast (`Shape::cast_ray`, solid), and
/// stops at the first hit: it is blocked exactly when `QueryPipeline::cast_ray` finds a hit.
struct EyeScene<'a> {
    cam: PinholeCamera,
    items: Vec<Item<'a>>,
    /// Tiles per row and per column.
    tiles: [u32; 2],
    /// `cells[starts[t]..starts[t + 1]]`: the items of tile `t` (row-major).
    starts: Vec<u32>,
    cells: Vec<u32>,
    /// Every item, for rays outside the image.
    all: Vec<u32>,
    /// `None` without shadows.
    shadow: Option<ShadowGrid>,
}

impl<'a> EyeScene<'a> {
    fn new(world: &'a PhysicsWorld, cam: &PinholeCamera, opts: &RenderOptions) -> Self {
        let qp = world.query_pipeline();
        let items: Vec<Item<'a>> = qp
            .bvh
            .leaves(|_| true)
            .filter_map(|id| {
                let (collider, _) = world.colliders.get_unknown_gen(id)?;
                let aabb = qp.bvh.leaf_node(id)?.aabb();
                Some(Item {
                    collider,
                    mins: aabb.mins,
                    maxs: aabb.maxs,
                })
            })
            .collect();
        let res = cam.resolution;
        let tiles = [res.width.div_ceil(TILE_PX), res.height.div_ceil(TILE_PX)];
        // Each item's tiles: its box's eight corners projected, one pixel wider (a perspective
        // projection keeps a box in front of the camera inside its corners' projections); every
        // tile when a corner lies behind the camera; none when the box projects outside the image.
        let ranges: Vec<Option<[u32; 4]>> = items
            .iter()
            .map(|it| {
                let mut lo = [f32::INFINITY; 2];
                let mut hi = [f32::NEG_INFINITY; 2];
                for corner in box_corners(it.mins, it.maxs) {
                    let Some(uv) = cam.project(corner) else {
                        return Some([0, 0, tiles[0] - 1, tiles[1] - 1]);
                    };
                    for k in 0..2 {
                        lo[k] = lo[k].min(uv[k]);
                        hi[k] = hi[k].max(uv[k]);
                    }
                }
                let size = [res.width as f32, res.height as f32];
                if !(0..2).all(|k| hi[k] >= -1.0 && lo[k] <= size[k] + 1.0) {
                    return None;
                }
                let tile = |x: f32, n: u32| ((x / TILE_PX as f32).floor().max(0.0) as u32).min(n - 1);
                Some([
                    tile(lo[0] - 1.0, tiles[0]),
                    tile(lo[1] - 1.0, tiles[1]),
                    tile(hi[0] + 1.0, tiles[0]),
                    tile(hi[1] + 1.0, tiles[1]),
                ])
            })
            .collect();
        let (starts, cells) = bucket(&ranges, tiles);
        let light = Vector::from(opts.light_dir).normalize_or(Vector::Z);
        let shadow = opts.shadows.then(|| ShadowGrid::new(&items, light));
        Self {
            cam: *cam,
            all: (0..items.len() as u32).collect(),
            items,
            tiles,
            starts,
            cells,
            shadow,
        }
    }

    /// The items a ray through pixel coordinates `uv_px` can hit.
    fn candidates(&self, uv_px: [f32; 2]) -> &[u32] {
        if !self.cam.contains(uv_px) {
            return &self.all;
        }
        let tx = ((uv_px[0] as u32) / TILE_PX).min(self.tiles[0] - 1);
        let ty = ((uv_px[1] as u32) / TILE_PX).min(self.tiles[1] - 1);
        let t = (ty * self.tiles[0] + tx) as usize;
        &self.cells[self.starts[t] as usize..self.starts[t + 1] as usize]
    }

    /// The nearest hit of the ray through `uv_px` closer than `max_toi` (see [`EyeScene`]);
    /// `order` is scratch space.
    fn first_hit(
        &self,
        ray: &Ray,
        uv_px: [f32; 2],
        max_toi: f32,
        order: &mut Vec<(f32, u32)>,
    ) -> Option<(&'a Collider, RayIntersection)> {
        let inv_dir = Vector::ONE / ray.dir;
        order.clear();
        for &i in self.candidates(uv_px) {
            let it = &self.items[i as usize];
            if let Some(t) = box_entry(it.mins, it.maxs, ray, inv_dir, max_toi) {
                order.push((t, i));
            }
        }
        order.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut best: Option<(&'a Collider, RayIntersection)> = None;
        let mut best_toi = max_toi;
        for &(entry, i) in order.iter() {
            if entry >= best_toi {
                break;
            }
            let co = self.items[i as usize].collider;
            if let Some(hit) = co
                .shape()
                .cast_ray_and_get_normal(co.position(), ray, best_toi, true)
                && hit.time_of_impact < best_toi
            {
                best_toi = hit.time_of_impact;
                best = Some((co, hit));
            }
        }
        best
    }

    /// Whether a ray from `origin` towards the light hits a collider within [`SHADOW_RAY_M`].
    fn in_shadow(&self, grid: &ShadowGrid, origin: Vector) -> bool {
        let ray = Ray::new(origin, grid.light);
        grid.big.iter().chain(grid.candidates(origin)).any(|&i| {
            let it = &self.items[i as usize];
            shadow_box_hit(it.mins, it.maxs, origin, grid.inv_dir, SHADOW_RAY_M)
                && it
                    .collider
                    .shape()
                    .cast_ray(it.collider.position(), &ray, SHADOW_RAY_M, true)
                    .is_some_and(|t| t < SHADOW_RAY_M)
        })
    }

    /// The colour of the pixel sample at `uv_px` (unrounded RGB).
    fn shade(
        &self,
        uv_px: [f32; 2],
        opts: &RenderOptions,
        light: Vector,
        order: &mut Vec<(f32, u32)>,
    ) -> [f32; 3] {
        let ray = self.cam.ray(uv_px);
        let Some((col, hit)) = self.first_hit(&ray, uv_px, opts.max_distance_m, order) else {
            let b = opts.background_rgb;
            return [b[0] as f32, b[1] as f32, b[2] as f32];
        };
        let p = ray.point_at(hit.time_of_impact);
        let mut n = hit.normal;
        if n.dot(ray.dir) > 0.0 {
            n = -n;
        }
        let mat = Material::from_user_data(col.user_data);
        let albedo = mat.albedo(col.position().inverse_transform_point(p));
        let mut lam = n.dot(light).max(0.0);
        if let Some(grid) = &self.shadow
            && lam > 0.0
            // Nothing on the bench stands higher than ~1 m above a lit surface; the short ray
            // keeps the shadow test to the objects that can cast one.
            && self.in_shadow(grid, p + n * 1e-3 + light * 4e-3)
        {
            lam = 0.0;
        }
        let k = opts.ambient + (1.0 - opts.ambient) * lam;
        [albedo[0] * k, albedo[1] * k, albedo[2] * k]
    }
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
    let scene = EyeScene::new(world, cam, opts);
    let (w, h) = (out.width as usize, out.height as usize);
    let mut data = vec![0u8; w * h * 3];
    let n = samples.max(1);
    data.par_chunks_mut(w * 3).enumerate().for_each(|(j, row)| {
        let mut order = Vec::with_capacity(scene.items.len());
        for i in 0..w {
            let mut acc = [0.0f32; 3];
            for sy in 0..n {
                for sx in 0..n {
                    let u = origin_px[0] + (i as f32 + (sx as f32 + 0.5) / n as f32) * scale;
                    let v = origin_px[1] + (j as f32 + (sy as f32 + 0.5) / n as f32) * scale;
                    let c = scene.shade([u, v], opts, light, &mut order);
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
        let scene = EyeScene::new(world, &cam, opts);
        data.par_chunks_mut(w * 3).enumerate().for_each(|(j, row)| {
            if !rows[j] {
                return;
            }
            let mut order = Vec::with_capacity(scene.items.len());
            for (i, _) in cols.iter().enumerate().filter(|(_, k)| **k) {
                // The same ray and rounding as `render_window` at scale 1, one sample.
                let c = scene.shade([i as f32 + 0.5, j as f32 + 0.5], opts, light, &mut order);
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
    render_fovea_with_margin(world, rig, preset, gaze, 0, opts)
}

/// The foveated windows with `margin` more raw pixels on every side (what a dataset with
/// `fovea_margin` records: the crop at the gaze is the window's centre, and a trainer can move it
/// by up to `margin`). The margin is rendered even where it reaches past the raw frame's edge
/// (the ray caster has no frame), so the crop's position inside the window never depends on
/// where the gaze is.
pub fn render_fovea_with_margin(
    world: &PhysicsWorld,
    rig: &StereoRig,
    preset: &VisionPreset,
    gaze: &Gaze,
    margin: u32,
    opts: &RenderOptions,
) -> StereoImage {
    let centres = Bimanual::new(gaze.left_px, gaze.right_px);
    let size = Resolution::new(preset.fovea.width + 2 * margin, preset.fovea.height + 2 * margin);
    rig.eyes.map(|side, cam| {
        let o = preset.fovea_origin_px(*centres.get(side));
        render_window(
            world,
            &cam,
            [o[0] as f32 - margin as f32, o[1] as f32 - margin as f32],
            size,
            1.0,
            1,
            opts,
        )
    })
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::ArmTarget;
    use crate::{CollectConfig, tasks};
    use gcda_types::{ArmSide, SubtaskId, TaskId};

    /// The reference renderer the culled one must equal: one `cast_ray_and_get_normal` per pixel
    /// on the whole query pipeline, the shadow ray as `shade` casts it.
    fn shade_reference(world: &PhysicsWorld, ray: &Ray, opts: &RenderOptions, light: Vector) -> [f32; 3] {
        let qp = world.query_pipeline();
        let Some((h, hit)) = qp.cast_ray_and_get_normal(ray, opts.max_distance_m, true) else {
            let b = opts.background_rgb;
            return [b[0] as f32, b[1] as f32, b[2] as f32];
        };
        let col = world.colliders.get(h).unwrap();
        let p = ray.point_at(hit.time_of_impact);
        let mut n = hit.normal;
        if n.dot(ray.dir) > 0.0 {
            n = -n;
        }
        let albedo =
            Material::from_user_data(col.user_data).albedo(col.position().inverse_transform_point(p));
        let mut lam = n.dot(light).max(0.0);
        if opts.shadows && lam > 0.0 {
            let shadow_ray = Ray::new(p + n * 1e-3 + light * 4e-3, light);
            if qp.cast_ray(&shadow_ray, SHADOW_RAY_M, true).is_some() {
                lam = 0.0;
            }
        }
        let k = opts.ambient + (1.0 - opts.ambient) * lam;
        [albedo[0] * k, albedo[1] * k, albedo[2] * k]
    }

    /// The full raw image of one eye with [`shade_reference`].
    fn raw_reference(world: &PhysicsWorld, cam: &PinholeCamera, opts: &RenderOptions) -> RgbImage {
        let light = Vector::from(opts.light_dir).normalize_or(Vector::Z);
        let mut img = RgbImage::black(cam.resolution.width, cam.resolution.height);
        for j in 0..cam.resolution.height {
            for i in 0..cam.resolution.width {
                let c = shade_reference(world, &cam.ray([i as f32 + 0.5, j as f32 + 0.5]), opts, light);
                let o = ((j * cam.resolution.width + i) * 3) as usize;
                for (k, ck) in c.iter().enumerate() {
                    img.data[o + k] = ck.round().clamp(0.0, 255.0) as u8;
                }
            }
        }
        img
    }

    /// Pixels that differ and the largest difference (grey levels) between two images.
    fn diff(a: &RgbImage, b: &RgbImage) -> (usize, u8) {
        assert_eq!((a.width, a.height), (b.width, b.height));
        let mut n = 0;
        let mut max = 0u8;
        for (pa, pb) in a.data.chunks(3).zip(b.data.chunks(3)) {
            let d = pa.iter().zip(pb).map(|(x, y)| x.abs_diff(*y)).max().unwrap_or(0);
            if d > 0 {
                n += 1;
                max = max.max(d);
            }
        }
        (n, max)
    }

    /// The fast renderer's raw frames, global images and foveae equal the reference renderer's,
    /// pixel for pixel, with and without shadows, in scenes with the arms, the banana (whole and
    /// being peeled), the coin, the bowl and distractors in view, at set-up and after the right
    /// hand has moved down for a few ticks.
    #[test]
    fn fast_renders_equal_the_reference_renderer() {
        let preset = VisionPreset::SIM;
        let cfg = CollectConfig::new(preset);
        for (task, subtask, seed) in [
            (TaskId::PickCoin, SubtaskId::PickCoin, 4),
            (TaskId::Banana, SubtaskId::GraspNeck, 1),
            (TaskId::Banana, SubtaskId::PeelRight, 3),
            (TaskId::MoveBowl, SubtaskId::SupportRight, 2),
        ] {
            let mut setup = tasks::setup(task, subtask, seed, &cfg.task).unwrap();
            for ticks in [0, 3] {
                let w = &mut setup.world;
                let home = w.state();
                let mut t = Bimanual::new(ArmTarget::from(home.left), ArmTarget::from(home.right));
                t.right.pose.position_m[2] -= 0.03;
                for _ in 0..ticks {
                    w.step_tick(&t).unwrap();
                }
                let gaze = w
                    .rig
                    .project_gaze(w.tool_iso(ArmSide::Right).translation)
                    .unwrap();
                for shadows in [true, false] {
                    let opts = RenderOptions {
                        shadows,
                        ..RenderOptions::default()
                    };
                    let raw = w.rig.eyes.map(|_, cam| raw_reference(&w.physics, &cam, &opts));
                    let fast = render_raw(&w.physics, &w.rig, &opts);
                    let global = render_global_as_runtime(&w.physics, &w.rig, &preset, &opts);
                    let fovea = render_fovea(&w.physics, &w.rig, &preset, &gaze, &opts);
                    for side in ArmSide::BOTH {
                        let r = raw.get(side);
                        let what = format!(
                            "{task:?} {subtask:?} seed {seed} tick {ticks} shadows {shadows} {side:?}"
                        );
                        assert_eq!(diff(fast.get(side), r), (0, 0), "{what}: raw frame");
                        let g = r.resize_linear(preset.global.width, preset.global.height);
                        assert_eq!(diff(global.get(side), &g), (0, 0), "{what}: global image");
                        let o = preset.fovea_origin_px(gaze_centre(&gaze, side));
                        let f = r.crop(o[0], o[1], preset.fovea.width, preset.fovea.height);
                        assert_eq!(diff(fovea.get(side), &f), (0, 0), "{what}: fovea");
                    }
                }
            }
        }
    }

    fn gaze_centre(gaze: &Gaze, side: ArmSide) -> [f32; 2] {
        *Bimanual::new(gaze.left_px, gaze.right_px).get(side)
    }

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
