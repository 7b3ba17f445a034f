//! Quick throughput summary (wall and CPU time) of the reader and sampler on a synthetic
//! 10k-frame, 4 x 128x72 PNG dataset; complements `cargo bench --bench reader` with figures that
//! can be read on a loaded machine (CPU seconds per frame do not depend on other processes).
//!
//! `cargo run --release -p gcda_data --example bench_summary -- [DATASET_DIR] [FRAMES]`
//! (the dataset is generated into DATASET_DIR unless it already holds one)

#![allow(clippy::expect_used, clippy::unwrap_used)] // a benchmark harness: failures abort the run

use gcda_data::synth::{self, SynthConfig};
use gcda_data::{
    Dataset, DatasetConfig, DatasetWriter, ImageKind, Order, Sampler, SamplerConfig, WriterOptions,
};
use gcda_types::VisionPreset;
use rand::{Rng, SeedableRng};
use std::time::Instant;

/// Process CPU seconds (user + system) from /proc/self/stat (Linux; 0 elsewhere).
fn cpu_s() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let rest = s.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

fn measure(name: &str, frames: u64, f: impl FnOnce()) {
    let (w0, c0) = (Instant::now(), cpu_s());
    f();
    let (wall, cpu) = (w0.elapsed().as_secs_f64(), cpu_s() - c0);
    println!(
        "{name:<44} {frames:>6} frames  wall {wall:7.2}s = {:7.0} frames/s   cpu {cpu:7.2}s = {:6.0} us/frame",
        frames as f64 / wall,
        cpu * 1e6 / frames as f64
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = std::path::PathBuf::from(
        args.first()
            .cloned()
            .unwrap_or_else(|| "/tmp/gcda-bench-ds".into()),
    );
    let frames: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(10_000);
    if !root.join("meta/info.json").exists() {
        let cfg = DatasetConfig::from_preset(VisionPreset::SIM, ImageKind::Global, true);
        let eps: Vec<_> = (0..frames.div_ceil(200))
            .map(|e| synth::episode(e as u64, 200.min(frames - e * 200), &SynthConfig::default()))
            .collect();
        let mut w = DatasetWriter::create(&root, cfg, WriterOptions::default())?;
        measure("write (append_episode + commit, 4 PNGs)", frames as u64, || {
            for e in &eps {
                w.append_episode(e).expect("append");
            }
        });
        w.finish()?;
    }
    let ds = Dataset::open(&root)?;
    let n = ds.len();
    println!(
        "dataset {}: {} frames, {} data files, {} row groups",
        root.display(),
        n,
        ds.data_files().len(),
        ds.row_groups().iter().sum::<usize>()
    );
    let k = 2000.min(n);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut r = ds.reader();
    measure("random frame access (1 thread)", k, || {
        for _ in 0..k {
            r.record(rng.random_range(0..n)).expect("record");
        }
    });
    let mut r = ds.reader();
    measure("sequential frame access (1 thread)", k, || {
        for i in 0..k {
            r.record(i).expect("record");
        }
    });
    for (name, order) in [
        ("sequential", Order::Sequential),
        ("shuffle_frames", Order::ShuffleFrames),
        ("shuffle_episodes", Order::ShuffleEpisodes),
    ] {
        for workers in [1, 2] {
            measure(&format!("sampler {name}, {workers} worker(s)"), n, || {
                let cfg = SamplerConfig {
                    order: order.clone(),
                    workers,
                    ..Default::default()
                };
                for x in Sampler::new(&ds, cfg).expect("sampler") {
                    x.expect("frame");
                }
            });
        }
    }
    let imgs: Vec<Vec<u8>> = {
        let img = synth::scene(VisionPreset::SIM.global, 3, 0.4, 0);
        [
            gcda_data::PngCompression::Fastest,
            gcda_data::PngCompression::Fast,
            gcda_data::PngCompression::Balanced,
        ]
        .iter()
        .map(|&c| gcda_data::encode_png(&img, c).expect("png"))
        .collect()
    };
    for (name, b) in ["fastest", "fast", "balanced"].iter().zip(&imgs) {
        measure(
            &format!("png decode 128x72 ({name}, {} bytes)", b.len()),
            4000,
            || {
                for _ in 0..4000 {
                    gcda_data::decode_png(b, None).expect("decode");
                }
            },
        );
    }
    let img = synth::scene(VisionPreset::SIM.global, 3, 0.4, 0);
    for (name, c) in [
        ("fastest", gcda_data::PngCompression::Fastest),
        ("fast", gcda_data::PngCompression::Fast),
        ("balanced", gcda_data::PngCompression::Balanced),
    ] {
        measure(&format!("png encode 128x72 ({name})"), 4000, || {
            for _ in 0..4000 {
                gcda_data::encode_png(&img, c).expect("encode");
            }
        });
    }
    Ok(())
}
