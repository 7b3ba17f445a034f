//! Writes a synthetic GC-DA dataset (sim preset: 128x72 global + 128x72 fovea per eye).
//!
//! `cargo run -p gcda_data --example write_synthetic -- OUT_DIR [EPISODES] [FRAMES] [--no-fovea]`

use gcda_data::synth::{self, SynthConfig};
use gcda_data::{DatasetConfig, DatasetWriter, ImageKind, WriterOptions};
use gcda_types::VisionPreset;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = args
        .first()
        .ok_or("usage: write_synthetic OUT_DIR [EPISODES] [FRAMES] [--no-fovea]")?;
    let episodes: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(3);
    let frames: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(20);
    let fovea = !args.iter().any(|a| a == "--no-fovea");
    let preset = VisionPreset::SIM;
    let config = DatasetConfig::from_preset(preset, ImageKind::Global, fovea);
    let synth_cfg = SynthConfig {
        image: preset.global,
        fovea: fovea.then_some(preset.fovea),
        raw: preset.raw,
    };
    let t = std::time::Instant::now();
    let mut w = DatasetWriter::create(out, config, WriterOptions::default())?;
    for e in 0..episodes {
        w.append_episode(&synth::episode(e as u64, frames + e, &synth_cfg))?;
    }
    let s = w.finish()?;
    println!(
        "wrote {} episodes, {} frames to {} in {:.2}s",
        s.total_episodes,
        s.total_frames,
        out,
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
