//! Reader benchmarks on a 10,000-frame dataset with 4 PNG images of 128x72 per frame (global
//! left/right + fovea left/right, rendered-looking synthetic scenes), generated once into a temp
//! dir: random frame access, sequential and shuffled sampling, and episode writing.
//!
//! `cargo bench -p gcda_data --bench reader`  (GCDA_BENCH_FRAMES=N to change the size)

#![allow(clippy::expect_used, clippy::unwrap_used)] // a benchmark harness: failures abort the run

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use gcda_data::synth::{self, SynthConfig};
use gcda_data::{
    Dataset, DatasetConfig, DatasetWriter, ImageKind, Order, Sampler, SamplerConfig, WriterOptions,
};
use gcda_types::VisionPreset;
use rand::{Rng, SeedableRng};
use std::path::PathBuf;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

const FRAMES_PER_EPISODE: usize = 200;

fn frames() -> usize {
    std::env::var("GCDA_BENCH_FRAMES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10_000)
}

fn config() -> DatasetConfig {
    DatasetConfig::from_preset(VisionPreset::SIM, ImageKind::Global, true)
}

fn dataset() -> &'static PathBuf {
    static DS: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DS.get_or_init(|| {
        let tmp = tempfile::tempdir().expect("tempdir");
        let root = tmp.path().join("bench-ds");
        let n_eps = frames().div_ceil(FRAMES_PER_EPISODE);
        let t = Instant::now();
        let mut w = DatasetWriter::create(&root, config(), WriterOptions::default()).expect("create");
        let sc = SynthConfig::default();
        let mut encode = Duration::ZERO;
        for e in 0..n_eps {
            let len = FRAMES_PER_EPISODE.min(frames() - e * FRAMES_PER_EPISODE);
            let ep = synth::episode(e as u64, len, &sc);
            let t1 = Instant::now();
            w.append_episode(&ep).expect("append");
            encode += t1.elapsed();
        }
        let s = w.finish().expect("finish");
        let bytes: u64 = walk(&root);
        eprintln!(
            "bench dataset: {} episodes, {} frames, {:.1} MiB ({:.1} KiB/frame, 4 PNGs), generated in {:.1}s (writer: {:.1}s = {:.0} frames/s)",
            s.total_episodes,
            s.total_frames,
            bytes as f64 / 1048576.0,
            bytes as f64 / 1024.0 / s.total_frames as f64,
            t.elapsed().as_secs_f64(),
            encode.as_secs_f64(),
            s.total_frames as f64 / encode.as_secs_f64()
        );
        (tmp, root)
    })
    .1
}

fn walk(p: &std::path::Path) -> u64 {
    std::fs::read_dir(p)
        .map(|rd| {
            rd.flatten()
                .map(|e| {
                    if e.path().is_dir() {
                        walk(&e.path())
                    } else {
                        e.metadata().map(|m| m.len()).unwrap_or(0)
                    }
                })
                .sum()
        })
        .unwrap_or(0)
}

fn bench(c: &mut Criterion) {
    let ds = Dataset::open(dataset()).expect("open");
    let n = ds.len();

    let mut g = c.benchmark_group("reader");
    g.throughput(Throughput::Elements(1));
    let mut reader = ds.reader();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    g.bench_function("random_frame_access (1 thread, 4 PNG decodes)", |b| {
        b.iter(|| reader.record(rng.random_range(0..n)).expect("record"))
    });
    let mut reader = ds.reader();
    let mut i = 0;
    g.bench_function("sequential_frame_access (1 thread)", |b| {
        b.iter(|| {
            i = (i + 1) % n;
            reader.record(i).expect("record")
        })
    });
    g.finish();

    let mut g = c.benchmark_group("sampler");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    g.throughput(Throughput::Elements(n));
    for (name, order) in [
        ("sequential", Order::Sequential),
        ("shuffle_frames", Order::ShuffleFrames),
        ("shuffle_episodes", Order::ShuffleEpisodes),
    ] {
        g.bench_function(format!("{name} (all frames, default workers)"), |b| {
            b.iter(|| {
                let cfg = SamplerConfig {
                    order: order.clone(),
                    ..Default::default()
                };
                let mut k = 0u64;
                for r in Sampler::new(&ds, cfg).expect("sampler") {
                    r.expect("frame");
                    k += 1;
                }
                assert_eq!(k, n);
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("writer");
    g.sample_size(10);
    let ep = synth::episode(7, FRAMES_PER_EPISODE, &SynthConfig::default());
    g.throughput(Throughput::Elements(FRAMES_PER_EPISODE as u64));
    let tmp = tempfile::tempdir().expect("tempdir");
    let mut k = 0;
    g.bench_function("append_episode+commit (200 frames, 4 PNG encodes each)", |b| {
        b.iter(|| {
            k += 1;
            let mut w = DatasetWriter::create(
                tmp.path().join(format!("w{k}")),
                config(),
                WriterOptions::default(),
            )
            .expect("create");
            w.append_episode(&ep).expect("append");
            w.finish().expect("finish")
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
