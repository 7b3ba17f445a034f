//! `gcda bench`: `train`, training throughput of the local- and global-action networks, burn beside
//! the PyTorch twin, in one invocation (so both run on the same machine in the same state);
//! `control`, the latency of one control step; `gaze-synthetic`, the gaze predictor on synthetic
//! images; `tolerance` ([`super::tolerance`]), the goal precision each subtask needs.

use anyhow::Context;
use clap::{Args, Subcommand};
use gcda_policy::method::Preset;
use std::path::PathBuf;
use std::process::ExitCode;

use super::train::NetPresetArg;

/// Arguments of `gcda bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// What to measure.
    #[command(subcommand)]
    pub command: BenchCommand,
}

/// `gcda bench` subcommands.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// One RAdam training step at batch 16 (forward, backward, update) of the GC-DA local- and
    /// global-action networks, and the same step of the PyTorch twin; prints samples/s and the ratio.
    Train {
        /// Network preset.
        #[arg(long, value_enum, default_value_t = NetPresetArg::Sim)]
        preset: NetPresetArg,
        /// Measured steps per network (median reported).
        #[arg(long, default_value_t = 10, value_parser = super::parse_count)]
        steps: usize,
        /// Python with torch installed (the twin is skipped, with a message, if it cannot run).
        #[arg(long, default_value = "python3")]
        python: String,
        /// The PyTorch twin script.
        #[arg(long, default_value = "bench/torch/twin.py")]
        twin: PathBuf,
        /// Also write the table to this markdown file.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Latency of one full control step of Algorithm 1 (views + gaze + fovea crop + ATC + action
    /// network, a planning tick) on a simulator observation, in process and through the gRPC server
    /// on loopback, at the `sim` and `paper` presets; median and p99.
    Control {
        /// Measured steps per preset and path.
        #[arg(long, default_value_t = 50, value_parser = super::parse_count)]
        steps: usize,
        /// Also write the table to this markdown file.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Trains the gaze predictor (the trainer's own job: NLL, RAdam, batch 16) on
    /// synthetic global images with one yellow blob at a random position and the eye tracker's
    /// noise on the label, and reports the error curve beside the noise floor and the constant
    /// predictor. Runs once with the mixture fitted in whitened gaze coordinates (what `gcda
    /// train` does) and, with `--compare-pixels`, once in range-normalised pixels.
    GazeSynthetic(GazeSyntheticArgs),
    /// How precise each subtask's networks must be: every expert demonstration replayed through
    /// Algorithm 1's executor with the effective arm's goal offset along x, y, z or yaw, scored by
    /// the simulator (success against the offset, per subtask; `tolerance.md`).
    Tolerance(super::tolerance::ToleranceArgs),
}

/// Arguments of `gcda bench gaze-synthetic`.
#[derive(Debug, Args)]
pub struct GazeSyntheticArgs {
    /// Optimizer steps per run.
    #[arg(long, default_value_t = 2000, value_parser = super::parse_count)]
    pub steps: usize,
    /// Distractor blobs (red and blue) per image.
    #[arg(long, default_value_t = 0)]
    pub distractors: usize,
    /// Keep the blob within this many global-image pixels of the image centre per axis (a
    /// real subtask's target moves only a few pixels between scenes: GraspBanana's ~3.5);
    /// unset, anywhere in the image.
    #[arg(long, value_parser = super::parse_positive_f32)]
    pub spread_px: Option<f32>,
    /// Translate the training images by up to this many global-image pixels per axis, the
    /// labels with them (`gcda train --gaze-shift-px`); evaluation images stay put. 0: none.
    #[arg(long, default_value_t = 0)]
    pub gaze_shift_px: u32,
    /// The SpatialSoftmax's temperature at initialisation (above 0; 1 as `gcda train`
    /// starts it).
    #[arg(long, default_value_t = 1.0, value_parser = super::parse_positive_f32)]
    pub initial_temperature: f32,
    /// Weight of the keypoint loss added to the NLL (`gcda train --gaze-keypoint-loss`; 0: the
    /// paper's NLL alone).
    #[arg(long, default_value_t = gcda_policy::gaze::KEYPOINT_LOSS_WEIGHT, value_parser = super::parse_non_negative_f32)]
    pub keypoint_loss: f32,
    /// Also train with the plain range normalisation of the gaze (range-normalised pixel
    /// coordinates, for comparison).
    #[arg(long)]
    pub compare_pixels: bool,
    /// Learning rate, constant (the `sim` schedule's gaze rate; the paper's is 1e-4).
    #[arg(long, default_value_t = 1e-3, value_parser = super::parse_positive)]
    pub lr: f64,
    /// Network size: `sim` (128x72 global image), or `tiny` (32x18, the test's size).
    #[arg(long, value_enum, default_value_t = NetPresetArg::Sim)]
    pub preset: NetPresetArg,
    /// Seed of the data and the initialisation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Directory for `report.md`, `curve.json` and `curve.png`.
    #[arg(long, default_value = "runs/gaze-synthetic")]
    pub out: PathBuf,
}

/// Runs `gcda bench`.
pub fn run(args: &BenchArgs) -> anyhow::Result<ExitCode> {
    // A table file that cannot be written is refused before the benchmark runs, not after.
    if let BenchCommand::Train { out: Some(out), .. } | BenchCommand::Control { out: Some(out), .. } =
        &args.command
    {
        super::check_output_path("--out", out, super::OutputKind::File)?;
    }
    match &args.command {
        BenchCommand::Train {
            preset,
            steps,
            python,
            twin,
            out,
        } => train(*preset, *steps, python, twin, out.as_ref()),
        BenchCommand::Control { steps, out } => control(*steps, out.as_ref()),
        BenchCommand::GazeSynthetic(g) => gaze_synthetic(g),
        BenchCommand::Tolerance(t) => super::tolerance::run(t),
    }
}

fn gaze_synthetic(args: &GazeSyntheticArgs) -> anyhow::Result<ExitCode> {
    let GazeSyntheticArgs {
        steps,
        distractors,
        spread_px,
        gaze_shift_px,
        initial_temperature,
        keypoint_loss,
        compare_pixels,
        lr,
        preset,
        seed,
        ref out,
    } = *args;
    anyhow::ensure!(
        lr.is_finite() && lr > 0.0,
        "--lr must be a positive number, got {lr}"
    );
    use gcda_train::synthetic_gaze::{SyntheticGazeConfig, SyntheticGazeReport, plot, run};
    anyhow::ensure!(steps > 0, "--steps must be at least 1");
    let variants: &[(&str, bool)] = if compare_pixels {
        &[("whitened gaze", true), ("pixel gaze", false)]
    } else {
        &[("whitened gaze", true)]
    };
    let base = match preset {
        NetPresetArg::Sim => SyntheticGazeConfig::sim(steps),
        NetPresetArg::Tiny => SyntheticGazeConfig::tiny(steps),
        NetPresetArg::Paper => anyhow::bail!("--preset paper: the synthetic benchmark runs at sim or tiny"),
    };
    let mut base = base;
    base.net.encoder.initial_temperature = initial_temperature;
    base.net.keypoint_loss_weight = keypoint_loss;
    let configs: Vec<(&str, SyntheticGazeConfig)> = variants
        .iter()
        .map(|(name, whiten)| {
            let cfg = SyntheticGazeConfig {
                distractors,
                spread_px,
                train_shift_px: gaze_shift_px,
                whiten: *whiten,
                learning_rate: lr,
                seed,
                eval_every: 250.min(steps),
                ..base.clone()
            };
            (*name, cfg)
        })
        .collect();
    // Refuse a meaningless --gaze-shift-px or --distractors before anything is written.
    for (_, cfg) in &configs {
        cfg.validate().context("gcda bench gaze-synthetic")?;
    }
    super::check_output_not_in_dataset("--out", out)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut runs: Vec<(&str, SyntheticGazeReport)> = vec![];
    for (name, cfg) in &configs {
        let bar = gcda_train::fit::progress_bar(true);
        bar.set_prefix(name.to_string());
        let report = run(cfg, &bar)?;
        bar.finish();
        runs.push((name, report));
    }
    let preset_name = match preset {
        NetPresetArg::Tiny => "tiny",
        _ => "sim",
    };
    let mut md = format!(
        "Gaze predictor (`{}` preset, {}x{} global image of a {}x{} raw image) trained on synthetic images: one yellow blob of radius {} px at a uniformly random position {}, {distractors} distractor blob(s), the simulator's eye-tracker noise on the label (fixation offset 1 %, jitter 0.3 % of the width per axis). RAdam lr {lr:e}, batch 16. Radial error in raw px, mean over both eyes and {} held-out images. `gcda bench gaze-synthetic --steps {steps} --distractors {distractors}{} --lr {lr:e}{} --preset {} --seed {seed}`.\n\n| run | steps | train s | mode | mixture mean | heaviest mean | mode vs true centre | floor | constant |\n|---|---|---|---|---|---|---|---|---|\n",
        preset_name,
        base.net.image_wh[0],
        base.net.image_wh[1],
        base.net.raw_wh[0],
        base.net.raw_wh[1],
        base.blob_radius_px,
        spread_px.map_or("anywhere in the image".to_string(), |s| format!(
            "within {s} px of the centre per axis"
        )),
        runs.first().map_or(0, |r| r.1.config.eval_images),
        spread_px.map_or(String::new(), |s| format!(" --spread-px {s}"))
            + &if gaze_shift_px == 0 {
                String::new()
            } else {
                format!(" --gaze-shift-px {gaze_shift_px}")
            }
            + &if initial_temperature == 1.0 {
                String::new()
            } else {
                format!(" --initial-temperature {initial_temperature}")
            }
            + &format!(" --keypoint-loss {keypoint_loss}"),
        if compare_pixels { " --compare-pixels" } else { "" },
        preset_name,
    );
    for (name, r) in &runs {
        if let Some(p) = r.last() {
            md.push_str(&format!(
                "| {name} | {} | {:.0} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} |\n",
                p.step,
                r.train_seconds,
                p.mode_px,
                p.mean_px,
                p.top_px,
                p.mode_vs_truth_px,
                r.floor_px,
                r.constant_px
            ));
        }
    }
    let refs: Vec<(&str, &SyntheticGazeReport)> = runs.iter().map(|(n, r)| (*n, r)).collect();
    plot(&refs, &out.join("curve.png"))?;
    md.push_str("\n![curve](curve.png)\n");
    let json = serde_json::to_vec_pretty(&runs.iter().map(|(n, r)| (n, r)).collect::<Vec<_>>())?;
    gcda_train::rundir::write_atomic(&out.join("curve.json"), &json)?;
    gcda_train::rundir::write_atomic(&out.join("report.md"), md.as_bytes())?;
    print!("{md}");
    Ok(ExitCode::SUCCESS)
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let i = ((v.len() as f64 - 1.0) * q).round() as usize;
    v.get(i).copied().unwrap_or(f64::NAN)
}

fn control(steps: usize, out: Option<&PathBuf>) -> anyhow::Result<ExitCode> {
    use gcda_policy::Method;
    use gcda_policy::deploy::{TrainedPolicy, TrainedProvider};
    use gcda_runtime::{ControllerConfig, PolicyError, PolicyProvider, PushConfig, TaskController};
    use gcda_types::{Robot, SubtaskId, TaskId, VisionPreset};
    use std::time::Instant;

    let subtask = SubtaskId::PickCoin;
    let mut md = String::from(
        "Full control step (views + gaze + fovea crop + ATC + action network; a planning tick of PickCoin, GC-DA), batch 1, untrained weights.\n\n| preset | path | median (ms) | p99 (ms) | steps |\n|---|---|---|---|---|\n",
    );
    for (preset, vision, name) in [
        (Preset::Sim, VisionPreset::SIM, "sim"),
        (Preset::Paper, VisionPreset::PAPER, "paper"),
    ] {
        let n = if preset == Preset::Paper {
            steps.div_ceil(2).max(5)
        } else {
            steps
        };
        let cfg = gcda_sim::CollectConfig::new(vision);
        let mut robot = gcda_sim::SimRobot::new(gcda_sim::start_world(TaskId::PickCoin, subtask, 7, &cfg)?);
        let obs = robot.observe()?;
        let device = gcda_nn::cpu_device();
        let make = move || -> Result<TrainedProvider, PolicyError> {
            TrainedPolicy::fresh(subtask, Method::GcDa, preset, &gcda_nn::cpu_device())
                .map(|p| TrainedProvider::from_policies(vec![p]))
                .map_err(|e| PolicyError::new("provider", e.to_string()))
        };
        let _ = &device;
        let mut provider = make()?;
        let config = ControllerConfig::for_preset(vision);
        let mut ctl = TaskController::with_subtasks(vec![subtask], config, PushConfig::default());
        eprintln!("{name}: {n} in-process steps ...");
        let mut times = vec![];
        for i in 0..n + 2 {
            ctl.jump_to(subtask);
            let t0 = Instant::now();
            let _ = ctl.decide(&obs, &mut provider);
            if i >= 2 {
                times.push(t0.elapsed().as_secs_f64() * 1e3);
            }
        }
        let (med, p99) = (percentile(&mut times, 0.5), percentile(&mut times, 0.99));
        md.push_str(&format!("| {name} | in process | {med:.1} | {p99:.1} | {n} |\n"));

        eprintln!("{name}: {n} steps through gRPC on loopback ...");
        let rt = tokio::runtime::Runtime::new()?;
        let listener = rt.block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))?;
        let addr = listener.local_addr()?;
        let factory = move || -> Result<Box<dyn PolicyProvider + Send>, PolicyError> {
            make().map(|p| Box::new(p) as Box<dyn PolicyProvider + Send>)
        };
        rt.spawn(gcda_server::serve_with_listener(
            listener,
            gcda_server::ServerConfig::new("pick-coin", vec![subtask], config),
            factory,
            std::future::pending(),
        ));
        let mut msg = gcda_server::convert::encode_observation(&obs);
        msg.subtask_override = subtask.name().into();
        let times = rt.block_on(async move {
            use gcda_server::proto::policy_client::PolicyClient;
            let mut client = PolicyClient::connect(format!("http://{addr}"))
                .await?
                .max_decoding_message_size(8 << 20)
                .max_encoding_message_size(8 << 20);
            let (tx, rx) = tokio::sync::mpsc::channel(1);
            let mut stream = client.control(tokio_stream_wrapper(rx)).await?.into_inner();
            let mut times = vec![];
            for i in 0..n + 2 {
                let t0 = Instant::now();
                tx.send(msg.clone()).await?;
                stream
                    .message()
                    .await?
                    .ok_or_else(|| anyhow::anyhow!("stream ended"))?;
                if i >= 2 {
                    times.push(t0.elapsed().as_secs_f64() * 1e3);
                }
            }
            anyhow::Ok(times)
        })?;
        let mut times = times;
        let (med, p99) = (percentile(&mut times, 0.5), percentile(&mut times, 0.99));
        md.push_str(&format!(
            "| {name} | gRPC loopback | {med:.1} | {p99:.1} | {n} |\n"
        ));
    }
    println!("{md}");
    if let Some(path) = out {
        std::fs::write(path, &md).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

fn tokio_stream_wrapper<T: Send + 'static>(
    rx: tokio::sync::mpsc::Receiver<T>,
) -> tokio_stream::wrappers::ReceiverStream<T> {
    tokio_stream::wrappers::ReceiverStream::new(rx)
}

fn train(
    preset: NetPresetArg,
    steps: usize,
    python: &str,
    twin: &PathBuf,
    out: Option<&PathBuf>,
) -> anyhow::Result<ExitCode> {
    let p = match preset {
        NetPresetArg::Sim => Preset::Sim,
        NetPresetArg::Paper => Preset::Paper,
        NetPresetArg::Tiny => anyhow::bail!("the twin has no tiny preset: use sim or paper"),
    };
    let name = if p == Preset::Sim { "sim" } else { "paper" };
    eprintln!("burn: {steps} training steps per network at the {name} preset ...");
    let ours = gcda_train::bench::train_step_timings(p, steps).context("timing the burn networks")?;
    eprintln!("PyTorch twin: {python} {} ...", twin.display());
    let torch = std::process::Command::new(python)
        .arg(twin)
        .args([
            "--preset",
            name,
            "--train-only",
            "--json",
            "--steps",
            &steps.to_string(),
        ])
        .output();
    let mut theirs: Vec<serde_json::Value> = vec![];
    let mut note = String::new();
    match torch {
        Ok(o) if o.status.success() => {
            for line in String::from_utf8_lossy(&o.stdout).lines() {
                if let Ok(v) = serde_json::from_str::<serde_json::Value>(line) {
                    theirs.push(v);
                }
            }
        }
        Ok(o) => {
            note = format!(
                "PyTorch twin not run ({}): {}",
                o.status,
                String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or("")
            )
        }
        Err(e) => note = format!("PyTorch twin not run: {python}: {e}"),
    }
    let threads = std::thread::available_parallelism().map_or(0, |n| n.get());
    let mut md = format!(
        "Training step, batch 16, {name} preset, {threads} CPU threads (burn flex; PyTorch 2 threads).\n\n| network | burn step (ms) | forward+loss | backward | RAdam | burn samples/s | PyTorch step (ms) | PyTorch samples/s | burn / PyTorch time |\n|---|---|---|---|---|---|---|---|---|\n"
    );
    for r in &ours {
        let t = theirs
            .iter()
            .find(|v| v["network"] == r.network.as_str())
            .and_then(|v| v["train_b16_ms"].as_f64());
        let (tm, ts, ratio) = match t {
            Some(t) => (
                format!("{t:.1}"),
                format!("{:.1}", 16e3 / t),
                format!("{:.2}", r.step_ms / t),
            ),
            None => ("-".into(), "-".into(), "-".into()),
        };
        md.push_str(&format!(
            "| {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {tm} | {ts} | {ratio} |\n",
            r.network, r.step_ms, r.forward_ms, r.backward_ms, r.optim_ms, r.samples_per_s
        ));
    }
    if let Some(v) = theirs.first() {
        md.push_str(&format!("\nPyTorch {}.\n", v["torch"].as_str().unwrap_or("?")));
    }
    if !note.is_empty() {
        md.push_str(&format!("\n{note}\n"));
    }
    println!("{md}");
    if let Some(path) = out {
        std::fs::write(path, &md).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}
