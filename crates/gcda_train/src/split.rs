//! Train/validation split by episode (never by frame: frames of one episode are near-duplicates,
//! and a frame split would leak them into validation). The paper uses 90% / 10%.

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Which episodes train and which validate.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeSplit {
    /// Training episode indices, ascending.
    pub train: Vec<usize>,
    /// Validation episode indices, ascending.
    pub val: Vec<usize>,
}

impl EpisodeSplit {
    /// Shuffles `0..num_episodes` with `seed` and puts `round(val_fraction * n)` episodes (at least
    /// one when there are two or more episodes) into validation.
    pub fn new(num_episodes: usize, val_fraction: f64, seed: u64) -> Self {
        let mut idx: Vec<usize> = (0..num_episodes).collect();
        idx.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
        let mut n_val = (val_fraction.clamp(0.0, 1.0) * num_episodes as f64).round() as usize;
        if num_episodes >= 2 {
            n_val = n_val.clamp(1, num_episodes - 1);
        } else {
            n_val = 0;
        }
        let mut val = idx[..n_val].to_vec();
        let mut train = idx[n_val..].to_vec();
        val.sort_unstable();
        train.sort_unstable();
        Self { train, val }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ninety_ten_disjoint_and_deterministic() {
        let s = EpisodeSplit::new(100, 0.1, 7);
        assert_eq!((s.train.len(), s.val.len()), (90, 10));
        assert!(s.val.iter().all(|v| !s.train.contains(v)));
        assert_eq!(s, EpisodeSplit::new(100, 0.1, 7));
        assert_ne!(s, EpisodeSplit::new(100, 0.1, 8));
        assert_eq!(EpisodeSplit::new(3, 0.1, 0).val.len(), 1);
        assert_eq!(EpisodeSplit::new(1, 0.1, 0).val.len(), 0);
    }
}
