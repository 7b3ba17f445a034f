//! `gcda run --rrd FILE`: the closed-loop trials as a [Rerun](https://rerun.io) recording, to scrub
//! through in the Rerun viewer (`rerun FILE`).
//!
//! Per tick: both raw camera images (PNG) with the predicted gaze (red), the target's projection
//! (green, the simulator's ground truth for failure analysis: the policy never sees it) and the
//! foveated window (yellow) drawn on them; the stereo fovea the policy saw; the hands, the target,
//! the predicted goal `s_T` and every new plan `s_{t+1}..s_T` in 3D (metres, robot base frame,
//! z up); the ATC's action type (0 global, 1 local), the latch, the plan's remaining length and
//! both grippers as plots; subtask changes and safety events as a text log. Timelines: `tick`
//! (counting across trials), `trial`, and `sim_time` (seconds into the trial).
//!
//! The Rerun SDK is large (about 160 crates beyond gcda's own, a second Arrow and a TLS stack), so
//! it is behind the `rerun` cargo feature (`cargo build --release -p gcda_cli --features rerun`);
//! without it `--rrd` is rejected before anything runs. The file is written beside its final name
//! as `FILE.partial`, fsynced and renamed when the run ends, so an interrupted run never leaves a
//! truncated recording under the name asked for.

use gcda_eval::{TrialLog, TrialObserver};
use gcda_types::VisionPreset;
use std::path::Path;

/// Whether this build can write `path` as a Rerun recording: an error saying how to build with the
/// `rerun` feature when it cannot, so `gcda run --rrd` fails before it loads or runs anything.
pub fn check_available(path: &Path) -> anyhow::Result<()> {
    if cfg!(feature = "rerun") {
        Ok(())
    } else {
        Err(unavailable(path))
    }
}

fn unavailable(path: &Path) -> anyhow::Error {
    anyhow::anyhow!(
        "--rrd {}: this gcda was built without Rerun support; rebuild with `cargo build --release -p gcda_cli --features rerun` (the Rerun SDK is an optional dependency: about 160 more crates)",
        path.display()
    )
}

/// Writes trials into one `.rrd` file.
pub struct RrdWriter {
    #[cfg(feature = "rerun")]
    inner: imp::Writer,
    #[cfg(not(feature = "rerun"))]
    never: std::convert::Infallible,
}

impl RrdWriter {
    /// Starts a recording that will be at `path` once [`RrdWriter::finish`] returns.
    #[cfg(feature = "rerun")]
    pub fn create(path: &Path, preset: VisionPreset) -> anyhow::Result<Self> {
        Ok(Self {
            inner: imp::Writer::create(path, preset)?,
        })
    }

    /// Without the `rerun` feature: the error of [`check_available`].
    #[cfg(not(feature = "rerun"))]
    pub fn create(path: &Path, _preset: VisionPreset) -> anyhow::Result<Self> {
        Err(unavailable(path))
    }

    /// Logs one trial.
    pub fn trial(&mut self, log: &TrialLog<'_>) -> anyhow::Result<()> {
        #[cfg(feature = "rerun")]
        return self.inner.trial(log);
        #[cfg(not(feature = "rerun"))]
        {
            let _ = log;
            match self.never {}
        }
    }

    /// Closes the recording and moves it to its final name.
    pub fn finish(self) -> anyhow::Result<()> {
        #[cfg(feature = "rerun")]
        return self.inner.finish();
        #[cfg(not(feature = "rerun"))]
        match self.never {}
    }
}

/// The recording as an observer of `gcda_eval`'s trials: it needs every tick's images.
impl TrialObserver for RrdWriter {
    fn keeps_observations(&self) -> bool {
        true
    }
    fn trial(&mut self, log: &TrialLog<'_>) -> Result<(), gcda_eval::error::BoxError> {
        RrdWriter::trial(self, log).map_err(Into::into)
    }
}

#[cfg(feature = "rerun")]
mod imp {
    use anyhow::Context;
    use gcda_eval::TrialLog;
    use gcda_runtime::views::fovea_view;
    use gcda_types::{ActionType, RgbImage, VisionPreset};
    use rerun::{
        Boxes2D, Color, EncodedImage, Image, LineStrips3D, Points2D, Points3D, RecordingStream, Scalars,
        TextLog, TextLogLevel, ViewCoordinates,
    };
    use std::path::{Path, PathBuf};

    fn red() -> Color {
        Color::from_rgb(230, 40, 40)
    }
    fn green() -> Color {
        Color::from_rgb(40, 200, 60)
    }
    fn yellow() -> Color {
        Color::from_rgb(240, 210, 30)
    }
    fn blue() -> Color {
        Color::from_rgb(60, 120, 240)
    }

    pub struct Writer {
        rec: RecordingStream,
        partial: PathBuf,
        path: PathBuf,
        preset: VisionPreset,
        tick: i64,
    }

    fn partial_path(path: &Path) -> PathBuf {
        let mut name = path.file_name().map(|n| n.to_os_string()).unwrap_or_default();
        name.push(".partial");
        path.with_file_name(name)
    }

    fn png(img: &RgbImage) -> anyhow::Result<EncodedImage> {
        let bytes = gcda_data::encode_png(img, gcda_data::PngCompression::Fast)?;
        Ok(EncodedImage::from_file_contents(bytes).with_media_type(rerun::MediaType::PNG))
    }

    fn rgb(img: &RgbImage) -> Image {
        Image::from_rgb24(img.data.clone(), [img.width, img.height])
    }

    fn xyz(s: &gcda_types::ArmState) -> [f32; 3] {
        s.pose.position_m
    }

    /// A point per eye, `camera/{left,right}/{what}`, at the stereo image coordinates of `g`.
    fn stereo_points(
        rec: &RecordingStream,
        what: &str,
        g: &gcda_types::Gaze,
        color: Color,
        radius: f32,
    ) -> anyhow::Result<()> {
        for (eye, p) in [("left", g.left_px), ("right", g.right_px)] {
            rec.log(
                format!("camera/{eye}/{what}"),
                &Points2D::new([(p[0], p[1])])
                    .with_colors([color])
                    .with_radii([radius]),
            )?;
        }
        Ok(())
    }

    impl Writer {
        pub fn create(path: &Path, preset: VisionPreset) -> anyhow::Result<Self> {
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
            }
            let partial = partial_path(path);
            let rec = rerun::RecordingStreamBuilder::new("gcda")
                .save(&partial)
                .with_context(|| format!("starting the Rerun recording {}", partial.display()))?;
            rec.log_static("world", &ViewCoordinates::RIGHT_HAND_Z_UP())?;
            Ok(Self {
                rec,
                partial,
                path: path.to_path_buf(),
                preset,
                tick: 0,
            })
        }

        pub fn trial(&mut self, log: &TrialLog<'_>) -> anyhow::Result<()> {
            let rec = &self.rec;
            let preset = &self.preset;
            let [fw, fh] = [preset.fovea.width as f32, preset.fovea.height as f32];
            let n = log.observations.len().min(log.ticks.len());
            let mut subtask = None;
            for i in 0..n {
                let (obs, tick) = (&log.observations[i], &log.ticks[i]);
                rec.set_time_sequence("tick", self.tick);
                rec.set_time_sequence("trial", log.index as i64);
                rec.set_duration_secs("sim_time", obs.timestamp_secs);
                self.tick += 1;
                if i == 0 {
                    rec.log(
                        "events",
                        &TextLog::new(format!("trial {} (seed {})", log.index, log.seed)),
                    )?;
                }
                if tick.subtask != subtask {
                    subtask = tick.subtask;
                    let name = subtask.map_or("none", |s| s.name());
                    rec.log("events", &TextLog::new(format!("subtask {name}")))?;
                }
                rec.log("camera/left", &png(&obs.raw_images.left)?)?;
                rec.log("camera/right", &png(&obs.raw_images.right)?)?;
                let report = tick.report.as_ref();
                if let Some(gaze) = report.and_then(|r| r.gaze) {
                    stereo_points(rec, "gaze", &gaze, red(), 3.0)?;
                    for (eye, p) in [("left", gaze.left_px), ("right", gaze.right_px)] {
                        let [x0, y0] = preset.fovea_origin_px(p);
                        rec.log(
                            format!("camera/{eye}/fovea"),
                            &Boxes2D::from_mins_and_sizes([(x0 as f32, y0 as f32)], [(fw, fh)])
                                .with_colors([yellow()]),
                        )?;
                    }
                    let fovea = fovea_view(&obs.raw_images, &gaze, preset);
                    rec.log("fovea/left", &rgb(&fovea.left))?;
                    rec.log("fovea/right", &rgb(&fovea.right))?;
                }
                if let Some((_, target, target_gaze)) = log.seen.get(i) {
                    if let Some(g) = target_gaze {
                        stereo_points(rec, "target", g, green(), 2.0)?;
                    }
                    if let Some(t) = target {
                        rec.log(
                            "world/target",
                            &Points3D::new([*t]).with_colors([green()]).with_radii([0.01]),
                        )?;
                    }
                }
                let s = &obs.state;
                rec.log(
                    "world/hands",
                    &Points3D::new([xyz(&s.left), xyz(&s.right)])
                        .with_labels(["left", "right"])
                        .with_colors([blue(), blue()])
                        .with_radii([0.012]),
                )?;
                rec.log("gripper/left", &Scalars::single(s.left.gripper as f64))?;
                rec.log("gripper/right", &Scalars::single(s.right.gripper as f64))?;
                if let Some(r) = report {
                    let local = matches!(r.action_type, ActionType::Local);
                    rec.log("atc/action_type", &Scalars::single(if local { 1.0 } else { 0.0 }))?;
                    rec.log("atc/latched", &Scalars::single(if r.latched { 1.0 } else { 0.0 }))?;
                    rec.log("plan/remaining", &Scalars::single(r.plan_remaining as f64))?;
                    if let Some(goal) = &r.predicted_goal {
                        rec.log(
                            "world/predicted_goal",
                            &Points3D::new([xyz(&goal.left), xyz(&goal.right)])
                                .with_labels(["goal left", "goal right"])
                                .with_colors([yellow(), yellow()])
                                .with_radii([0.01]),
                        )?;
                    }
                    if let Some(plan) = &r.new_plan {
                        let strip = |f: fn(&gcda_types::BimanualState) -> [f32; 3]| {
                            std::iter::once(f(s))
                                .chain(plan.iter().map(f))
                                .collect::<Vec<_>>()
                        };
                        rec.log(
                            "world/plan",
                            &LineStrips3D::new([strip(|b| xyz(&b.left)), strip(|b| xyz(&b.right))])
                                .with_colors([yellow(), yellow()]),
                        )?;
                    }
                    for e in &r.safety_events {
                        rec.log(
                            "events",
                            &TextLog::new(format!("safety: {e:?}")).with_level(TextLogLevel::WARN),
                        )?;
                    }
                }
                for e in &tick.loop_events {
                    rec.log(
                        "events",
                        &TextLog::new(format!("robot: {e:?}")).with_level(TextLogLevel::WARN),
                    )?;
                }
            }
            Ok(())
        }

        pub fn finish(self) -> anyhow::Result<()> {
            let Self {
                rec, partial, path, ..
            } = self;
            rec.flush_blocking()
                .map_err(|e| anyhow::anyhow!("flushing the Rerun recording {}: {e}", partial.display()))?;
            // Dropping the last handle joins the writer thread and writes the footer.
            drop(rec);
            let file =
                std::fs::File::open(&partial).with_context(|| format!("opening {}", partial.display()))?;
            file.sync_all()
                .with_context(|| format!("fsync {}", partial.display()))?;
            if file.metadata().map(|m| m.len()).unwrap_or(0) == 0 {
                anyhow::bail!("the Rerun recording {} is empty", partial.display());
            }
            std::fs::rename(&partial, &path)
                .with_context(|| format!("renaming {} to {}", partial.display(), path.display()))?;
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::File::open(dir)
                    .and_then(|d| d.sync_all())
                    .with_context(|| format!("fsync {}", dir.display()))?;
            }
            Ok(())
        }
    }
}
