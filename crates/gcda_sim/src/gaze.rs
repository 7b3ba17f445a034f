//! Synthetic eye tracker: where the operator looks, in both eyes' raw pixels.
//!
//! The operator fixates a 3-D point (the current target); the gaze is that point projected
//! through each eye's pinhole camera, plus a fixation offset and per-sample jitter. When the
//! attended point changes by more than 2 cm the eyes follow after a saccade lag of a tick or two;
//! an episode's first sample fixates its first attended point (the expert's look point: the
//! target), unless [`EyeTracker::start_at`] put the eyes elsewhere. With a small probability per tick
//! the tracker drops out and repeats its last sample (what a real tracker's driver does on a
//! blink).
//!
//! The fixation offset models where on the target a person actually looks plus the tracker's
//! calibration error: a head-mounted tracker (the paper's Tobii in an HMD) is accurate to about
//! 0.5-1 deg, and a person fixating a coin looks at its edge, the gap beside the fingers, the
//! fingertips — not its centre. With the camera's ~85 deg horizontal field of view, 1 deg is
//! about 1.2% of the image width. The offset is drawn at every saccade and again at
//! micro-saccades (a small probability per tick), and held in between, so consecutive samples
//! are correlated the way fixations are. Why it matters: the foveated crop is taken at the
//! recorded gaze, so with a perfect tracker the target sits exactly at the crop's centre in every
//! training frame and the action networks can ignore it; at test time the crop is centred on the
//! *predicted* gaze, which is never exact (closed-loop gaze errors: docs/benchmarks.md).

use crate::camera::StereoRig;
use gcda_types::Gaze;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rapier3d::prelude::Vector;
use serde::{Deserialize, Serialize};

/// Eye-tracker behaviour.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EyeTrackerConfig {
    /// Per-sample jitter, standard deviation as a fraction of the raw image width.
    pub jitter_frac: f32,
    /// Fixation offset (held from one saccade or micro-saccade to the next), standard deviation
    /// per axis as a fraction of the raw image width.
    pub fixation_offset_frac: f32,
    /// Probability per tick of a micro-saccade (a new fixation offset on the same target).
    pub microsaccade_prob: f64,
    /// Shortest saccade lag, ticks.
    pub min_lag_ticks: u32,
    /// Longest saccade lag, ticks.
    pub max_lag_ticks: u32,
    /// Probability that a tick's sample is a drop-out (the last sample repeats).
    pub dropout_prob: f64,
}

impl Default for EyeTrackerConfig {
    fn default() -> Self {
        Self {
            jitter_frac: 0.003,
            fixation_offset_frac: 0.01,
            microsaccade_prob: 0.2,
            min_lag_ticks: 1,
            max_lag_ticks: 2,
            dropout_prob: 0.03,
        }
    }
}

impl EyeTrackerConfig {
    /// A tracker without noise: every sample is the attended point's projection (no fixation
    /// offset, jitter, micro-saccades or drop-outs; saccades keep their lag). No person looks this
    /// way; `gcda run --oracle-gaze --exact-gaze` uses it to ask what a gaze exactly on the target
    /// (a predictor of the operator's mean fixation) would give the action networks.
    pub fn exact() -> Self {
        Self {
            jitter_frac: 0.0,
            fixation_offset_frac: 0.0,
            microsaccade_prob: 0.0,
            dropout_prob: 0.0,
            ..Self::default()
        }
    }
}

/// The eye tracker of one episode.
#[derive(Debug, Clone)]
pub struct EyeTracker {
    cfg: EyeTrackerConfig,
    rng: ChaCha8Rng,
    fixation: Option<Vector>,
    pending: Option<(Vector, u32)>,
    last: Option<Gaze>,
    /// The current fixation offset, raw pixels (the same in both eyes).
    offset_px: [f32; 2],
}

impl EyeTracker {
    /// A tracker with its own noise stream.
    pub fn new(cfg: EyeTrackerConfig, seed: u64) -> Self {
        Self {
            cfg,
            rng: ChaCha8Rng::seed_from_u64(seed),
            fixation: None,
            pending: None,
            last: None,
            offset_px: [0.0; 2],
        }
    }

    /// Starts the episode fixating `point` (e.g. the operator's hand).
    pub fn start_at(&mut self, point: Vector) {
        self.fixation = Some(point);
        self.pending = None;
    }

    /// [`Self::sample`] for a point given as `[x, y, z]` metres (callers without rapier's types).
    pub fn sample_at(&mut self, rig: &StereoRig, look_at_m: [f32; 3]) -> Gaze {
        self.sample(rig, Vector::from_array(look_at_m))
    }

    /// A standard normal sample times `sigma` (0 for a non-positive sigma).
    fn normal(&mut self, sigma: f32) -> f32 {
        if sigma <= 0.0 {
            return 0.0;
        }
        Normal::new(0.0f32, sigma)
            .map(|d| d.sample(&mut self.rng))
            .unwrap_or(0.0)
    }

    /// The gaze of this tick while the operator attends `look_at`.
    pub fn sample(&mut self, rig: &StereoRig, look_at: Vector) -> Gaze {
        match (self.fixation, self.pending) {
            (None, _) => self.fixation = Some(look_at),
            (Some(f), pending) => {
                let target = pending.map(|(p, _)| p).unwrap_or(f);
                if (target - look_at).length() > 0.02 {
                    let lag = self.rng.random_range(
                        self.cfg.min_lag_ticks..=self.cfg.max_lag_ticks.max(self.cfg.min_lag_ticks),
                    );
                    self.pending = Some((look_at, lag));
                } else if pending.is_none() {
                    // Smooth pursuit of a slowly moving target.
                    self.fixation = Some(look_at);
                }
            }
        }
        let w = rig.eyes.left.resolution.width as f32;
        let mut new_fixation = self.last.is_none();
        if let Some((p, lag)) = self.pending {
            if lag == 0 {
                self.fixation = Some(p);
                self.pending = None;
                new_fixation = true;
            } else {
                self.pending = Some((p, lag - 1));
            }
        }
        if new_fixation || self.rng.random_bool(self.cfg.microsaccade_prob.clamp(0.0, 1.0)) {
            let s = self.cfg.fixation_offset_frac * w;
            self.offset_px = [self.normal(s), self.normal(s)];
        }
        let fix = self.fixation.unwrap_or(look_at);
        if let Some(last) = self.last
            && self.rng.random_bool(self.cfg.dropout_prob.clamp(0.0, 1.0))
        {
            return last;
        }
        let sigma = self.cfg.jitter_frac * w;
        let jx = self.offset_px[0] + self.normal(sigma);
        let jy = self.offset_px[1] + self.normal(sigma);
        let (vx, vy) = (self.normal(0.2 * sigma), self.normal(0.2 * sigma));
        let clamp = |uv: [f32; 2], res: gcda_types::Resolution| {
            [
                uv[0].clamp(0.0, res.width as f32 - 1.0),
                uv[1].clamp(0.0, res.height as f32 - 1.0),
            ]
        };
        let g = match rig.project_gaze(fix) {
            Some(g) => Gaze {
                left_px: clamp([g.left_px[0] + jx, g.left_px[1] + jy], rig.eyes.left.resolution),
                right_px: clamp(
                    [g.right_px[0] + jx + vx, g.right_px[1] + jy + vy],
                    rig.eyes.right.resolution,
                ),
            },
            None => self.last.unwrap_or_default(),
        };
        self.last = Some(g);
        g
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::CameraMount;
    use gcda_types::VisionPreset;

    #[test]
    fn gaze_lands_on_the_target_after_the_saccade() {
        let rig = StereoRig::new(&CameraMount::PAPER, &VisionPreset::PAPER);
        let cfg = EyeTrackerConfig {
            dropout_prob: 0.0,
            fixation_offset_frac: 0.0,
            ..EyeTrackerConfig::default()
        };
        let mut et = EyeTracker::new(cfg, 7);
        let hand = Vector::new(0.25, -0.05, 0.3);
        let target = Vector::new(0.0, 0.1, 0.0);
        et.start_at(hand);
        let truth = rig.project_gaze(target).unwrap();
        let first = et.sample(&rig, target);
        assert!(
            first.error_px(&truth) > 50.0,
            "the first sample is still on the hand"
        );
        let mut errs = vec![];
        for _ in 0..6 {
            errs.push(et.sample(&rig, target).error_px(&truth));
        }
        let late = errs[3..].iter().copied().fold(0.0, f32::max);
        assert!(late < 20.0, "{errs:?}");
    }

    #[test]
    fn fixations_are_offset_from_the_target_and_held_between_saccades() {
        let rig = StereoRig::new(&CameraMount::PAPER, &VisionPreset::PAPER);
        let cfg = EyeTrackerConfig {
            dropout_prob: 0.0,
            ..EyeTrackerConfig::default()
        };
        let mut et = EyeTracker::new(cfg, 11);
        let target = Vector::new(0.0, 0.1, 0.0);
        let truth = rig.project_gaze(target).unwrap();
        et.start_at(target);
        let samples: Vec<Gaze> = (0..2000).map(|_| et.sample(&rig, target)).collect();
        let sigma = cfg.fixation_offset_frac * 1280.0;
        // Mean distance of a 2-D Gaussian offset (plus small jitter) is about 1.25 sigma.
        let mean = samples.iter().map(|g| g.error_px(&truth)).sum::<f32>() / samples.len() as f32;
        assert!(
            mean > 0.9 * sigma && mean < 1.7 * sigma,
            "mean {mean} px, sigma {sigma}"
        );
        // Consecutive samples share their fixation offset most of the time: they are closer to
        // each other than to the target (independent offsets would be ~1.4x farther apart).
        let step = samples.windows(2).map(|w| w[0].error_px(&w[1])).sum::<f32>() / (samples.len() - 1) as f32;
        assert!(step < 0.75 * mean, "step {step} px vs offset {mean} px");
    }

    #[test]
    fn the_exact_tracker_samples_the_target_projection() {
        let rig = StereoRig::new(&CameraMount::PAPER, &VisionPreset::PAPER);
        let target = Vector::new(0.0, 0.1, 0.0);
        let truth = rig.project_gaze(target).unwrap();
        let mut exact = EyeTracker::new(EyeTrackerConfig::exact(), 11);
        exact.start_at(target);
        for _ in 0..200 {
            assert!(exact.sample(&rig, target).error_px(&truth) < 1e-3);
        }
        // The default tracker is not: the difference is its noise.
        let mut noisy = EyeTracker::new(EyeTrackerConfig::default(), 11);
        noisy.start_at(target);
        let worst = (0..200)
            .map(|_| noisy.sample(&rig, target).error_px(&truth))
            .fold(0.0, f32::max);
        assert!(worst > 5.0, "{worst} px");
    }
}
