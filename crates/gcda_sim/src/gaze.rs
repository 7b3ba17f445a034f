//! Synthetic eye tracker: where the operator looks, in both eyes' raw pixels.
//!
//! The operator fixates a 3-D point (the current target); the gaze is that point projected
//! through each eye's pinhole camera, plus fixation jitter. When the attended point changes by
//! more than 2 cm the eyes follow after a saccade lag of a tick or two; an episode starts with
//! the eyes on the operator's own hand. With a small probability per tick the tracker drops out
//! and repeats its last sample (what a real tracker's driver does on a blink).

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
    /// Fixation jitter, standard deviation as a fraction of the raw image width.
    pub jitter_frac: f32,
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
            min_lag_ticks: 1,
            max_lag_ticks: 2,
            dropout_prob: 0.03,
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
        }
    }

    /// Starts the episode fixating `point` (e.g. the operator's hand).
    pub fn start_at(&mut self, point: Vector) {
        self.fixation = Some(point);
        self.pending = None;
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
        if let Some((p, lag)) = self.pending {
            if lag == 0 {
                self.fixation = Some(p);
                self.pending = None;
            } else {
                self.pending = Some((p, lag - 1));
            }
        }
        let fix = self.fixation.unwrap_or(look_at);
        if let Some(last) = self.last
            && self.rng.random_bool(self.cfg.dropout_prob.clamp(0.0, 1.0))
        {
            return last;
        }
        let w = rig.eyes.left.resolution.width as f32;
        let sigma = (self.cfg.jitter_frac * w).max(0.0);
        let mut n = || {
            Normal::new(0.0f32, sigma.max(1e-9))
                .map(|d| d.sample(&mut self.rng))
                .unwrap_or(0.0)
        };
        let (jx, jy) = (n(), n());
        let (vx, vy) = (0.2 * n(), 0.2 * n());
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
}
