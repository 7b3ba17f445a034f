//! Collects demonstrations into a counting sink and prints the time and success rate.
//!
//! `cargo run --release -p gcda_sim --example collect -- grasp-neck 100 [seed] [case]`
//! (`case`: `from-left` or `from-right`, ReachRight's and ReachLeft's hard-to-reach starts).

use gcda_sim::collect::{CollectConfig, collect_episodes_with};
use gcda_types::{HardToReachCase, SubtaskId, TaskId, VisionPreset};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let sub: SubtaskId = args.next().unwrap_or_else(|| "grasp-neck".into()).parse()?;
    let n: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(10);
    let seed: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(0);
    let mut cfg = CollectConfig::new(VisionPreset::SIM);
    cfg.task.case = match args.next().as_deref() {
        Some("from-left") => Some(HardToReachCase::FromLeft),
        Some("from-right") => Some(HardToReachCase::FromRight),
        _ => None,
    };
    let task = TaskId::ALL
        .into_iter()
        .find(|t| t.contains(sub))
        .unwrap_or(TaskId::Banana);
    let t0 = std::time::Instant::now();
    let mut frames = 0usize;
    let report = collect_episodes_with(&cfg, task, sub, n, seed, |e| {
        frames += e.frames.len();
        Ok::<(), std::io::Error>(())
    })?;
    let mean = report.scores.iter().sum::<f32>() / report.scores.len().max(1) as f32;
    println!(
        "{sub}: {} episodes, {frames} frames in {:.1} s on {} threads; success rate {:.3}, mean score {mean:.3}",
        report.episodes,
        t0.elapsed().as_secs_f64(),
        rayon::current_num_threads(),
        report.success_rate()
    );
    Ok(())
}
