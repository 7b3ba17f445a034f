//! [`Sampler`]: a multi-threaded, prefetching, deterministic frame sampler for training.
//!
//! The visiting order (sequential, shuffled frames, shuffled episodes, or a caller's index list)
//! is fixed up front from the seed. Positions are dealt to `workers` background threads in blocks
//! of [`SamplerConfig::block`] consecutive positions (block `b` goes to worker `b % workers`), each
//! with its own [`FrameReader`](crate::FrameReader) and a bounded output channel of `capacity` decoded frames. The
//! consumer reads the channels in position order, so the output sequence depends only on the
//! seed and the order, never on the number of workers or on thread timing; memory is bounded by
//! `workers * capacity` frames. Dropping the sampler stops the workers.

use crate::error::{DataError, Result};
use crate::reader::Dataset;
use crate::record::Record;
use crossbeam_channel::{Receiver, bounded};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

/// The order frames are visited in.
#[derive(Debug, Clone, PartialEq)]
pub enum Order {
    /// Index order `0..len`.
    Sequential,
    /// A seeded permutation of all frames (reshuffled every epoch).
    ShuffleFrames,
    /// Episodes in a seeded order, frames in time order inside each episode.
    ShuffleEpisodes,
    /// Exactly these global frame indices, in this order (e.g. only local-action frames).
    Indices(Vec<u64>),
}

/// Sampler settings.
#[derive(Debug, Clone, PartialEq)]
pub struct SamplerConfig {
    /// Visiting order.
    pub order: Order,
    /// Seed of the shuffles.
    pub seed: u64,
    /// Passes over the order (each shuffled anew with `seed + epoch`).
    pub epochs: usize,
    /// Background decode threads (0 = available parallelism).
    pub workers: usize,
    /// Decoded frames buffered per worker.
    pub capacity: usize,
    /// Consecutive positions per work unit (sequential reads share row groups within a block).
    pub block: usize,
    /// Decode only these columns (plus the automatic ones); `None` = all.
    pub columns: Option<Vec<String>>,
}

impl Default for SamplerConfig {
    fn default() -> Self {
        Self {
            order: Order::ShuffleFrames,
            seed: 0,
            epochs: 1,
            workers: 0,
            capacity: 64,
            block: 16,
            columns: None,
        }
    }
}

/// Global frame indices in the order `config` visits them, for every epoch.
pub fn visiting_order(ds: &Dataset, config: &SamplerConfig) -> Result<Vec<u64>> {
    let n = ds.len();
    if let Order::Indices(ix) = &config.order
        && let Some(bad) = ix.iter().find(|&&i| i >= n)
    {
        return Err(DataError::OutOfRange {
            what: format!("sampler index {bad}"),
            detail: format!("dataset has {n} frames"),
        });
    }
    let mut out = Vec::new();
    for epoch in 0..config.epochs.max(1) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(config.seed.wrapping_add(epoch as u64));
        match &config.order {
            Order::Sequential => out.extend(0..n),
            Order::ShuffleFrames => {
                let mut v: Vec<u64> = (0..n).collect();
                v.shuffle(&mut rng);
                out.extend(v);
            }
            Order::ShuffleEpisodes => {
                let mut eps: Vec<usize> = (0..ds.num_episodes()).collect();
                eps.shuffle(&mut rng);
                for e in eps {
                    let info = &ds.episodes()[e];
                    out.extend(info.from_index..info.to_index);
                }
            }
            Order::Indices(ix) => out.extend_from_slice(ix),
        }
    }
    Ok(out)
}

/// Iterator of decoded frames, prefetched by background threads (see the module docs).
pub struct Sampler {
    receivers: Vec<Receiver<Result<Record>>>,
    handles: Vec<JoinHandle<()>>,
    stop: Arc<AtomicBool>,
    pos: usize,
    total: usize,
    block: usize,
}

impl Sampler {
    /// Starts the workers.
    pub fn new(ds: &Dataset, config: SamplerConfig) -> Result<Self> {
        let order = Arc::new(visiting_order(ds, &config)?);
        let workers = match config.workers {
            0 => std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
            n => n,
        }
        .max(1);
        let block = config.block.max(1);
        let cols: Option<Vec<String>> = config.columns.clone();
        if let Some(c) = &cols {
            ds.reader_with_columns(&c.iter().map(|s| s.as_str()).collect::<Vec<_>>())?;
        }
        let stop = Arc::new(AtomicBool::new(false));
        let mut receivers = Vec::with_capacity(workers);
        let mut handles = Vec::with_capacity(workers);
        for w in 0..workers {
            let (tx, rx) = bounded::<Result<Record>>(config.capacity.max(1));
            receivers.push(rx);
            let (ds, order, stop, cols) = (ds.clone(), order.clone(), stop.clone(), cols.clone());
            let h = std::thread::Builder::new()
                .name(format!("gcda-sampler-{w}"))
                .spawn(move || {
                    let mut reader = match &cols {
                        Some(c) => {
                            match ds.reader_with_columns(&c.iter().map(|s| s.as_str()).collect::<Vec<_>>()) {
                                Ok(r) => r,
                                Err(e) => {
                                    let _ = tx.send(Err(e));
                                    return;
                                }
                            }
                        }
                        None => ds.reader(),
                    };
                    let mut b = w;
                    while b * block < order.len() {
                        for p in b * block..((b + 1) * block).min(order.len()) {
                            if stop.load(Ordering::Relaxed) {
                                return;
                            }
                            if tx.send(reader.record(order[p])).is_err() {
                                return; // sampler dropped
                            }
                        }
                        b += workers;
                    }
                })
                .map_err(|e| DataError::io("gcda-sampler", "spawn sampler thread", e))?;
            handles.push(h);
        }
        Ok(Self {
            receivers,
            handles,
            stop,
            pos: 0,
            total: order.len(),
            block,
        })
    }

    /// Frames still to come.
    pub fn remaining(&self) -> usize {
        self.total - self.pos
    }
}

impl Iterator for Sampler {
    type Item = Result<Record>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.pos >= self.total {
            return None;
        }
        let w = (self.pos / self.block) % self.receivers.len();
        self.pos += 1;
        match self.receivers[w].recv() {
            Ok(r) => Some(r),
            Err(_) => Some(Err(DataError::OutOfRange {
                what: "sampler".into(),
                detail: format!("worker {w} stopped early (it panicked)"),
            })),
        }
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        (self.remaining(), Some(self.remaining()))
    }
}

impl Drop for Sampler {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.receivers.clear(); // unblocks workers waiting to send
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}
