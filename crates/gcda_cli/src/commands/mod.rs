//! One module per subcommand; [`dispatch`] routes a parsed [`Command`] to it.

pub mod bench;
pub mod consecutive;
pub mod dataset;
pub mod eval;
pub mod quickstart;
pub mod rrd;
pub mod run;
pub mod serve;
pub mod sim;
pub mod sim_args;
pub mod tasks;
pub mod tolerance;
pub mod train;

use crate::cli::Command;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Value parser of a count that means nothing at 0 (`--episodes`, `--epochs`, `--trials`,
/// `--max-steps`, ...): a whole number, at least 1.
pub fn parse_count(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(format!("not a whole number: {e}")),
    }
}

/// Value parser of a count with an upper bound (`--max-steps`, `--atc-frames`): a whole number
/// from 1 to `max`, so that a typo of a few digits is refused and not run for days.
pub fn count_at_most(max: usize) -> impl Fn(&str) -> Result<usize, String> + Clone + Send + Sync + 'static {
    move |s| match parse_count(s)? {
        n if n <= max => Ok(n),
        n => Err(format!("{n} is more than {max}")),
    }
}

/// The most ticks a subtask may be given (`--max-steps`): 100,000 ticks are 5.5 hours at 5 Hz,
/// where the paper's longest subtask takes about a minute.
pub const MAX_STEPS_LIMIT: usize = 100_000;

/// A number as an error message shows it: in scientific notation when very large or small
/// (`1e300`, not its 301 digits).
pub fn shown(v: f64) -> String {
    if v.is_finite() && v != 0.0 && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Value parser of a factor or rate that means nothing at 0 or below (`--lr-scale`, `--lr`): a
/// finite number above 0.
pub fn parse_positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        Ok(v) => Err(format!("{} is not a finite number above 0", shown(v))),
        Err(e) => Err(format!("not a number: {e}")),
    }
}

/// [`parse_positive`] for an `f32` option (`--spread-px`).
pub fn parse_positive_f32(s: &str) -> Result<f32, String> {
    parse_positive(s).map(|v| v as f32)
}

/// Value parser of a weight or spread that may be 0 but not negative (`--gaze-keypoint-loss`,
/// `--crop-shift-px`): a finite number, at least 0.
pub fn parse_non_negative_f32(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        Ok(v) => Err(format!(
            "{} is not a finite number of at least 0",
            shown(v.into())
        )),
        Err(e) => Err(format!("not a number: {e}")),
    }
}

/// `s` as a number in `range`, or the message "VALUE is not WHAT" (`what` names the range).
fn parse_f32_in(s: &str, range: std::ops::RangeInclusive<f32>, what: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(v) if range.contains(&v) => Ok(v),
        Ok(v) => Err(format!("{} is not {what}", shown(v.into()))),
        Err(e) => Err(format!("not a number: {e}")),
    }
}

/// Value parser of a probability (`--erase-prob`): a number in [0, 1].
pub fn parse_probability(s: &str) -> Result<f32, String> {
    parse_f32_in(s, 0.0..=1.0, "a probability in [0, 1]")
}

/// Value parser of `--gaze-global-share` and `--local-beside-share`: a share in
/// [0, [`gcda_train::MAX_REPEAT_SHARE`]] (a share of 1 would repeat frames without end).
pub fn parse_share(s: &str) -> Result<f32, String> {
    let max = gcda_train::MAX_REPEAT_SHARE;
    parse_f32_in(s, 0.0..=max, &format!("a share in [0, {max}]"))
}

/// Value parser of `--hue-jitter`: a hue shift in [0, 0.5] turns (half the colour circle either
/// way is every hue).
pub fn parse_hue(s: &str) -> Result<f32, String> {
    parse_f32_in(s, 0.0..=0.5, "a hue shift in [0, 0.5] turns")
}

/// The first entry of a list option that an earlier entry repeats (`--subtasks a,a`).
pub fn first_repeated<T: PartialEq>(items: &[T]) -> Option<&T> {
    items
        .iter()
        .enumerate()
        .find(|(i, x)| items[..*i].contains(x))
        .map(|(_, x)| x)
}

/// `path` made absolute with its symbolic links resolved as far as it exists (the rest, not yet
/// created, appended as given).
fn resolved(path: &Path) -> PathBuf {
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut existing = abs.as_path();
    let mut rest = vec![];
    while !existing.exists() {
        match (existing.parent(), existing.file_name()) {
            (Some(parent), Some(name)) => {
                rest.push(name.to_os_string());
                existing = parent;
            }
            _ => return abs,
        }
    }
    let mut out = existing.canonicalize().unwrap_or_else(|_| existing.to_path_buf());
    out.extend(rest.iter().rev());
    out
}

/// Refuses, before any work, an output path that cannot be written where the work ends:
/// `file` (a file to write, e.g. `--json`) that is a folder or whose parent is a file, or `dir`
/// (a folder to write into, e.g. `--trace`) that is a file. Nothing is created.
pub fn check_output_path(option: &str, path: &Path, kind: OutputKind) -> anyhow::Result<()> {
    let abs = resolved(path);
    match kind {
        OutputKind::File if abs.is_dir() => {
            anyhow::bail!("{option} {}: a folder, expected a file to write", path.display())
        }
        OutputKind::Dir if abs.exists() && !abs.is_dir() => {
            anyhow::bail!(
                "{option} {}: a file, expected a folder to write into",
                path.display()
            )
        }
        _ => {}
    }
    if let Some(file) = abs.ancestors().skip(1).find(|a| a.exists() && !a.is_dir()) {
        anyhow::bail!(
            "{option} {}: {} is a file, not a folder",
            path.display(),
            file.display()
        );
    }
    Ok(())
}

/// What an output option names ([`check_output_path`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputKind {
    /// A file to write.
    File,
    /// A folder to write into.
    Dir,
}

/// Refuses an output folder (`option`'s value `out`) that is, or lies inside, a dataset (a folder
/// with `meta/info.json`): pictures and reports written there would become files of the
/// dataset that no checksum covers.
pub fn check_output_not_in_dataset(option: &str, out: &Path) -> anyhow::Result<()> {
    let out_abs = resolved(out);
    if let Some(ds) = out_abs
        .ancestors()
        .find(|d| d.join("meta").join("info.json").is_file())
    {
        anyhow::bail!(
            "{option} {}: inside the dataset {}; write the output elsewhere",
            out.display(),
            ds.display()
        );
    }
    Ok(())
}

/// Refuses an output path (`option`'s value `out`) that is, or lies inside, one of the directories
/// the command reads (`inputs`, named by `input_option`): writing there would change or destroy
/// what it reads (`gcda run --models RUN --json RUN/policy.json`).
pub fn check_output_outside(
    option: &str,
    out: &Path,
    input_option: &str,
    inputs: &[PathBuf],
) -> anyhow::Result<()> {
    let out_abs = resolved(out);
    for input in inputs {
        if out_abs.starts_with(resolved(input)) {
            anyhow::bail!(
                "{option} {}: inside {input_option} {}, which this command reads; write the output elsewhere",
                out.display(),
                input.display()
            );
        }
    }
    Ok(())
}

/// Runs one parsed subcommand.
pub fn dispatch(command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Tasks(args) => tasks::run(&args),
        Command::Dataset(args) => dataset::run(&args),
        Command::Quickstart(args) => quickstart::run(&args),
        Command::Sim(args) => sim::run(&args),
        Command::Train(args) => train::run(&args),
        Command::Bench(args) => bench::run(&args),
        Command::Run(args) => run::run(&args),
        Command::Serve(args) => serve::run(&args),
        Command::Eval(args) => eval::run(&args),
    }
}
