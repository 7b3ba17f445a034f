//! Image augmentation of the paper's appendix ("Data augmentation"): random brightness, contrast,
//! saturation and hue, and random erasing (Zhong et al., "Random Erasing Data Augmentation").
//!
//! The paper gives no magnitudes; the defaults are torchvision's common `ColorJitter(0.2, 0.2, 0.2,
//! 0.05)` and Zhong et al.'s erasing settings (p = 0.5, area 2-33 %, aspect 0.3-3.3, random-value
//! fill). Photometric jitter is the same for both eyes (one camera, one exposure); erasing is drawn
//! independently per eye (an occluder is not at the same pixels in both views). Jitter is applied in
//! a fixed order (brightness, contrast, saturation, hue) so a seed fully determines the result. Hue is
//! rotated in the YIQ chroma plane, which matches an HSV hue shift closely for small angles and
//! keeps luma unchanged.
//!
//! Every sample gets its own RNG from [`sample_seed`]`(run seed, epoch, index)`, so augmentation
//! is identical whichever loader thread decodes the sample.

use gcda_types::{RgbImage, StereoImage};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Augmentation magnitudes (0 disables a transform).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AugmentConfig {
    /// Brightness factor drawn from `[1 - b, 1 + b]`.
    pub brightness: f32,
    /// Contrast factor drawn from `[1 - c, 1 + c]`.
    pub contrast: f32,
    /// Saturation factor drawn from `[1 - s, 1 + s]`.
    pub saturation: f32,
    /// Hue shift drawn from `[-h, h]`, in turns (1.0 = full circle; at most 0.5).
    pub hue: f32,
    /// Probability of erasing one rectangle per eye.
    pub erase_prob: f32,
    /// Erased area as a fraction of the image, `[min, max]`.
    pub erase_area: [f32; 2],
    /// Aspect ratio (height / width) of the erased rectangle, `[min, max]`, sampled log-uniformly.
    pub erase_aspect: [f32; 2],
    /// Crop-position shift of the foveated image, standard deviation per axis in raw pixels, clamped
    /// to the dataset's `fovea_margin` (without a margin there is nothing to shift into). Paper-
    /// silent, our addition: the training foveae are centred on the recorded gaze, the run-time
    /// ones on the predicted gaze, which is off by ~12 px at GraspBanana's planning tick (the
    /// closed-loop figures in `docs/benchmarks.md`). Shifting the crop, and the gaze input by the
    /// same pixels, shows the action networks targets off the fovea's centre. One shift for both
    /// eyes (an error of the gazed 3-D point parallel to the image plane). 0 in manifests written
    /// before it existed.
    #[serde(default)]
    pub crop_shift_px: f32,
    /// Erase rectangles of the gaze predictor's global image as well (the paper applies its
    /// augmentation to every network). Off by default, a departure from the paper: the gaze
    /// target is a few pixels of a 128x72 image (PickCoin's coin 1-2 px, the banana ~17x2), and a
    /// rectangle of up to a third of one eye's image hides it from that eye, leaving a label no
    /// image supports. Measured on PickCoin (1,500 demonstrations, docs/benchmarks.md): with
    /// erasing the predictor's first-frame error stays above the constant predictor's; without
    /// it, and with [`crate::GAZE_GLOBAL_SHARE`], it falls to ~0.55x. Photometric jitter
    /// applies either way. True in manifests written before it existed.
    #[serde(default = "yes")]
    pub erase_gaze: bool,
    /// Translation of the gaze predictor's global image, most global-image pixels per axis: both
    /// eyes move by the same whole number of pixels drawn uniformly from `[-m, m]` per axis, the
    /// edge pixels repeated into the uncovered border, and the recorded gaze moves with the image
    /// (scaled to raw pixels). Paper-silent, our addition. A subtask's gaze target moves only a
    /// few pixels between scenes (GraspBanana's ~3.5 of the 128-pixel width), and a SpatialSoftmax
    /// network learns to localize a target that barely moves far more slowly than one that moves
    /// across the image (`gcda bench gaze-synthetic --spread-px`, docs/benchmarks.md): a
    /// translated image makes the target move. Only the gaze predictor: the other networks'
    /// targets are robot states, which a translated image does not move. 0 (off) in manifests
    /// written before it existed.
    #[serde(default)]
    pub gaze_shift_px: u32,
}

/// Refuses a gaze-image translation of half the `image_wh` image's height (its shorter side) or
/// more ([`AugmentConfig::gaze_shift_px`]): most of the image would be the repeated edge. The
/// message says what was expected.
pub fn check_gaze_shift(shift_px: u32, image_wh: [usize; 2]) -> std::result::Result<(), String> {
    let half = image_wh[0].min(image_wh[1]) / 2;
    if shift_px as usize >= half {
        return Err(format!(
            "{shift_px} px would move the {}x{} global image by half its height or more (expected under {half})",
            image_wh[0], image_wh[1]
        ));
    }
    Ok(())
}

fn yes() -> bool {
    true
}

impl Default for AugmentConfig {
    fn default() -> Self {
        Self {
            brightness: 0.2,
            contrast: 0.2,
            saturation: 0.2,
            hue: 0.05,
            erase_prob: 0.5,
            erase_area: [0.02, 0.33],
            erase_aspect: [0.3, 3.3],
            crop_shift_px: 8.0,
            erase_gaze: false,
            gaze_shift_px: 0,
        }
    }
}

impl AugmentConfig {
    /// No augmentation (validation, inference).
    pub fn none() -> Self {
        Self {
            brightness: 0.0,
            contrast: 0.0,
            saturation: 0.0,
            hue: 0.0,
            erase_prob: 0.0,
            erase_area: [0.0, 0.0],
            erase_aspect: [1.0, 1.0],
            crop_shift_px: 0.0,
            erase_gaze: false,
            gaze_shift_px: 0,
        }
    }

    /// This augmentation without its photometric jitter (brightness, contrast, saturation, hue).
    pub fn without_jitter(self) -> Self {
        Self {
            brightness: 0.0,
            contrast: 0.0,
            saturation: 0.0,
            hue: 0.0,
            ..self
        }
    }

    /// The augmentation of network `gaze` (true: the gaze predictor): without erasing where
    /// [`AugmentConfig::erase_gaze`] is off; the translation
    /// ([`AugmentConfig::gaze_shift_px`]) for the gaze predictor only.
    pub fn for_network(&self, gaze: bool) -> Self {
        if !gaze {
            return Self {
                gaze_shift_px: 0,
                ..*self
            };
        }
        Self {
            erase_prob: if self.erase_gaze { self.erase_prob } else { 0.0 },
            ..*self
        }
    }
}

/// The crop-position shift `[dx, dy]` (raw pixels, each within `±margin`) of the sample with
/// augmentation seed `seed`: normal with standard deviation `std_px` per axis, rounded, clamped.
pub fn crop_shift(std_px: f32, margin: usize, seed: u64) -> [i64; 2] {
    if margin == 0 || std_px <= 0.0 {
        return [0, 0];
    }
    let Ok(normal) = Normal::new(0.0, std_px) else {
        return [0, 0]; // a non-finite std
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xc409_5b1f_7a11_e3d5);
    let m = margin as f32;
    let mut draw = || normal.sample(&mut rng).round().clamp(-m, m) as i64;
    [draw(), draw()]
}

/// The global-image translation `[dx, dy]` (global-image pixels, each within `±max_px`) of the
/// sample with augmentation seed `seed`: uniform per axis.
pub fn gaze_shift(max_px: u32, seed: u64) -> [i64; 2] {
    if max_px == 0 {
        return [0, 0];
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5a17_9e3b_04c2_d6f1);
    let m = i64::from(max_px);
    [rng.random_range(-m..=m), rng.random_range(-m..=m)]
}

/// The recorded gaze `[x_l, y_l, x_r, y_r]` (raw pixels) of a global image translated by
/// `[sx, sy]` global-image pixels, `raw_per_global` raw pixels per global pixel and axis.
pub fn shift_gaze(gaze: [f32; 4], [sx, sy]: [i64; 2], raw_per_global: [f32; 2]) -> [f32; 4] {
    let (fx, fy) = (sx as f32 * raw_per_global[0], sy as f32 * raw_per_global[1]);
    [gaze[0] + fx, gaze[1] + fy, gaze[2] + fx, gaze[3] + fy]
}

/// `gazes` as training with a translation of up to `max_px` presents them: each moved by its own
/// draw of [`gaze_shift`] (seeded from `seed` and its index). Unchanged for `max_px` 0.
pub fn translated_gazes(
    gazes: &[[f32; 4]],
    max_px: u32,
    raw_per_global: [f32; 2],
    seed: u64,
) -> Vec<[f32; 4]> {
    gazes
        .iter()
        .enumerate()
        .map(|(i, g)| {
            shift_gaze(
                *g,
                gaze_shift(max_px, sample_seed(seed, u64::MAX, i as u64)),
                raw_per_global,
            )
        })
        .collect()
}

/// `img` moved by `[dx, dy]` pixels (content at `(x, y)` lands at `(x + dx, y + dy)`), the edge
/// pixels repeated into the uncovered border.
pub fn translate(img: &RgbImage, [dx, dy]: [i64; 2]) -> RgbImage {
    let (w, h) = (i64::from(img.width), i64::from(img.height));
    if w == 0 || h == 0 || (dx == 0 && dy == 0) {
        return img.clone();
    }
    let mut data = Vec::with_capacity(img.data.len());
    for y in 0..h {
        let sy = (y - dy).clamp(0, h - 1);
        for x in 0..w {
            let sx = (x - dx).clamp(0, w - 1);
            let at = ((sy * w + sx) * 3) as usize;
            data.extend_from_slice(&img.data[at..at + 3]);
        }
    }
    RgbImage {
        width: img.width,
        height: img.height,
        data,
    }
}

/// The per-sample seed: a SplitMix64 mix of the run seed, the epoch and the sample index.
pub fn sample_seed(run_seed: u64, epoch: u64, index: u64) -> u64 {
    let mut z =
        run_seed ^ epoch.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Augments a stereo pair (and, with the same jitter, any extra pairs of the same sample such as
/// global and foveated images) in place.
pub fn augment_stereo(images: &mut [&mut StereoImage], config: &AugmentConfig, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let jitter = Jitter::draw(config, &mut rng);
    for pair in images.iter_mut() {
        for img in [&mut pair.left, &mut pair.right] {
            jitter.apply(img);
            if config.erase_prob > 0.0 && rng.random::<f32>() < config.erase_prob {
                erase(img, config, &mut rng);
            }
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Jitter {
    brightness: f32,
    contrast: f32,
    saturation: f32,
    hue_turns: f32,
}

fn factor(rng: &mut ChaCha8Rng, m: f32) -> f32 {
    if m > 0.0 {
        rng.random_range((1.0 - m).max(0.0)..=1.0 + m)
    } else {
        1.0
    }
}

impl Jitter {
    fn draw(c: &AugmentConfig, rng: &mut ChaCha8Rng) -> Self {
        let brightness = factor(rng, c.brightness);
        let contrast = factor(rng, c.contrast);
        let saturation = factor(rng, c.saturation);
        let h = c.hue.clamp(0.0, 0.5);
        let hue_turns = if h > 0.0 { rng.random_range(-h..=h) } else { 0.0 };
        Self {
            brightness,
            contrast,
            saturation,
            hue_turns,
        }
    }

    fn is_identity(&self) -> bool {
        self.brightness == 1.0 && self.contrast == 1.0 && self.saturation == 1.0 && self.hue_turns == 0.0
    }

    fn apply(&self, img: &mut RgbImage) {
        if self.is_identity() || img.data.is_empty() {
            return;
        }
        let luma = |p: [f32; 3]| 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
        // Contrast blends towards the mean luma of the brightness-adjusted image.
        let n = (img.data.len() / 3) as f32;
        let mean = img
            .data
            .chunks_exact(3)
            .map(|p| luma([p[0] as f32, p[1] as f32, p[2] as f32]) * self.brightness)
            .sum::<f32>()
            / n;
        let (sin_h, cos_h) = (self.hue_turns * std::f32::consts::TAU).sin_cos();
        for p in img.data.chunks_exact_mut(3) {
            let mut c = [p[0] as f32, p[1] as f32, p[2] as f32].map(|v| v * self.brightness);
            c = c.map(|v| mean + self.contrast * (v - mean));
            let g = luma(c);
            c = c.map(|v| g + self.saturation * (v - g));
            if self.hue_turns != 0.0 {
                // RGB -> YIQ, rotate (I, Q), back.
                let y = luma(c);
                let i = 0.596 * c[0] - 0.274 * c[1] - 0.322 * c[2];
                let q = 0.211 * c[0] - 0.523 * c[1] + 0.312 * c[2];
                let (i2, q2) = (i * cos_h - q * sin_h, i * sin_h + q * cos_h);
                c = [
                    y + 0.956 * i2 + 0.621 * q2,
                    y - 0.272 * i2 - 0.647 * q2,
                    y - 1.106 * i2 + 1.703 * q2,
                ];
            }
            for (dst, v) in p.iter_mut().zip(c) {
                *dst = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

fn erase(img: &mut RgbImage, c: &AugmentConfig, rng: &mut ChaCha8Rng) {
    let (w, h) = (img.width as f32, img.height as f32);
    // Zhong et al.: try a few times to fit a rectangle of the drawn area and aspect.
    for _ in 0..10 {
        let area = rng.random_range(c.erase_area[0]..=c.erase_area[1].max(c.erase_area[0])) * w * h;
        let (lo, hi) = (
            c.erase_aspect[0].ln(),
            c.erase_aspect[1].max(c.erase_aspect[0]).ln(),
        );
        let aspect = rng.random_range(lo..=hi).exp();
        let eh = (area * aspect).sqrt().round() as u32;
        let ew = (area / aspect).sqrt().round() as u32;
        if ew == 0 || eh == 0 || ew >= img.width || eh >= img.height {
            continue;
        }
        let x0 = rng.random_range(0..=img.width - ew);
        let y0 = rng.random_range(0..=img.height - eh);
        for y in y0..y0 + eh {
            for x in x0..x0 + ew {
                let rgb = [rng.random::<u8>(), rng.random::<u8>(), rng.random::<u8>()];
                img.put_pixel(x as i64, y as i64, rgb);
            }
        }
        return;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> StereoImage {
        let data: Vec<u8> = (0..72u32)
            .flat_map(|y| (0..128u32).flat_map(move |x| [(x * 2) as u8, (y * 3) as u8, 120]))
            .collect();
        let img = RgbImage::from_raw(128, 72, data).unwrap();
        StereoImage::new(img.clone(), img)
    }

    #[test]
    fn same_seed_same_result_other_seed_differs() {
        let (mut a, mut b, mut c) = (scene(), scene(), scene());
        let cfg = AugmentConfig::default();
        augment_stereo(&mut [&mut a], &cfg, sample_seed(1, 0, 5));
        augment_stereo(&mut [&mut b], &cfg, sample_seed(1, 0, 5));
        augment_stereo(&mut [&mut c], &cfg, sample_seed(1, 1, 5));
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, scene());
    }

    #[test]
    fn translated_gazes_move_both_eyes_alike_by_whole_global_pixels() {
        let gazes: Vec<[f32; 4]> = (0..200)
            .map(|i| [100.0 + i as f32, 50.0, 90.0 + i as f32, 50.5])
            .collect();
        assert_eq!(translated_gazes(&gazes, 0, [4.0, 4.0], 7), gazes);
        let moved = translated_gazes(&gazes, 5, [4.0, 4.0], 7);
        let mut any = false;
        for (g, m) in gazes.iter().zip(&moved) {
            let (dx, dy) = (m[0] - g[0], m[1] - g[1]);
            assert_eq!((m[2] - g[2], m[3] - g[3]), (dx, dy), "{g:?} -> {m:?}");
            for d in [dx, dy] {
                assert!(d.abs() <= 20.0 && (d / 4.0).fract() == 0.0, "{d}");
            }
            any |= dx != 0.0 || dy != 0.0;
        }
        assert!(any);
        assert_eq!(
            moved,
            translated_gazes(&gazes, 5, [4.0, 4.0], 7),
            "not deterministic"
        );
    }

    #[test]
    fn none_is_identity() {
        let mut a = scene();
        augment_stereo(&mut [&mut a], &AugmentConfig::none(), 3);
        assert_eq!(a, scene());
    }

    #[test]
    fn without_jitter_keeps_the_colours_and_the_rest() {
        let cfg = AugmentConfig {
            erase_prob: 0.0,
            ..AugmentConfig::default()
        };
        let mut jittered = scene();
        augment_stereo(&mut [&mut jittered], &cfg, 5);
        assert_ne!(jittered, scene());
        let plain = cfg.without_jitter();
        let mut kept = scene();
        augment_stereo(&mut [&mut kept], &plain, 5);
        assert_eq!(kept, scene());
        assert_eq!(plain.crop_shift_px, cfg.crop_shift_px);
        assert_eq!(plain.gaze_shift_px, cfg.gaze_shift_px);
    }

    #[test]
    fn brightness_only_scales_and_hue_keeps_luma() {
        let mut cfg = AugmentConfig::none();
        cfg.brightness = 0.5;
        let mut a = scene();
        augment_stereo(&mut [&mut a], &cfg, 11);
        let ratio = a.left.data[3 * 50 + 2] as f32 / 120.0; // blue channel is constant 120
        assert!((0.5..=1.5).contains(&ratio) && (ratio - 1.0).abs() > 1e-3);
        // Both eyes got the same jitter.
        assert_eq!(a.left, a.right);

        let mut cfg = AugmentConfig::none();
        cfg.hue = 0.5;
        let mut h = scene();
        augment_stereo(&mut [&mut h], &cfg, 2);
        let luma = |p: &[u8]| 0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32;
        let i = 3 * (40 * 128 + 60);
        assert!((luma(&h.left.data[i..i + 3]) - luma(&scene().left.data[i..i + 3])).abs() < 3.0);
    }

    #[test]
    fn erasing_changes_a_rectangle_per_eye() {
        let mut cfg = AugmentConfig::none();
        cfg.erase_prob = 1.0;
        cfg.erase_area = [0.1, 0.1];
        let mut a = scene();
        augment_stereo(&mut [&mut a], &cfg, 9);
        let changed = |img: &RgbImage| {
            img.data
                .chunks_exact(3)
                .zip(scene().left.data.chunks_exact(3))
                .filter(|(x, y)| x != y)
                .count()
        };
        let (l, r) = (changed(&a.left), changed(&a.right));
        let expect = (0.1 * 128.0 * 72.0) as usize;
        assert!(l > expect / 2 && l < expect * 2, "{l} vs {expect}");
        assert!(r > expect / 2 && r < expect * 2);
        assert_ne!(a.left, a.right);

        // Without erasing for the gaze predictor, its images keep every pixel under jitter-free
        // settings; the other networks still erase.
        cfg.erase_gaze = false;
        let mut g = scene();
        augment_stereo(&mut [&mut g], &cfg.for_network(true), 9);
        assert_eq!(g, scene());
        let mut o = scene();
        augment_stereo(&mut [&mut o], &cfg.for_network(false), 9);
        assert_eq!(o, a);
        cfg.erase_gaze = true;
        assert_eq!(cfg.for_network(true), cfg);
    }
}
