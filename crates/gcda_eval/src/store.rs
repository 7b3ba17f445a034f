//! A resumable result file for one evaluation cell (one policy, one set of scenes).
//!
//! The file is JSON lines: a header with the cell's settings (task, subtasks, models, scene seed,
//! controller switches, ...), then one finished [`Trial`] per line, appended and fsynced as each
//! trial ends. Kill an evaluation at any point and run it again: the trials on disk are kept and
//! the next one runs; a line cut off by the kill (the last one, without its newline) is dropped.
//! Running a cell again with other settings is refused, naming the setting, so one file never
//! mixes two evaluations.

use crate::error::{BoxError, EvalError, Result};
use crate::trials::{Trial, TrialLog, TrialObserver};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The settings of a cell, compared key by key when it is resumed.
pub type Settings = BTreeMap<String, String>;

/// Version of the file layout, in its header.
const FORMAT: u32 = 1;

#[derive(Debug, Serialize, Deserialize)]
struct Header {
    gcda_eval_trials: u32,
    settings: Settings,
}

/// The trials of one cell on disk.
#[derive(Debug)]
pub struct TrialStore {
    path: PathBuf,
    trials: Vec<Trial>,
}

impl TrialStore {
    /// Opens the cell at `path` with `settings`, creating it (and its folder) if it does not
    /// exist. An existing file must hold the same settings and only trials.
    pub fn open(path: &Path, settings: &Settings) -> Result<Self> {
        if !path.exists() {
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).map_err(|e| EvalError::io(dir, "creating the folder", e))?;
            }
            let header = Header {
                gcda_eval_trials: FORMAT,
                settings: settings.clone(),
            };
            let mut line =
                serde_json::to_vec(&header).map_err(|e| store_error(path, format!("encoding: {e}")))?;
            line.push(b'\n');
            write_atomic(path, &line)?;
            return Ok(Self {
                path: path.to_path_buf(),
                trials: Vec::new(),
            });
        }
        let text = std::fs::read_to_string(path).map_err(|e| EvalError::io(path, "reading", e))?;
        let complete = text.ends_with('\n');
        let lines: Vec<&str> = text.lines().collect();
        let Some(first) = lines.first() else {
            return Err(store_error(path, "empty: expected a header line".into()));
        };
        let header: Header = serde_json::from_str(first).map_err(|e| {
            store_error(
                path,
                format!(
                    "line 1 is not the header of a gcda evaluation cell ({e}): not a file `gcda eval` wrote"
                ),
            )
        })?;
        if header.gcda_eval_trials != FORMAT {
            return Err(store_error(
                path,
                format!(
                    "header field `gcda_eval_trials` is {}, expected {FORMAT}",
                    header.gcda_eval_trials
                ),
            ));
        }
        check_settings(path, &header.settings, settings)?;
        let mut trials = Vec::with_capacity(lines.len().saturating_sub(1));
        let mut torn = false;
        for (k, line) in lines.iter().enumerate().skip(1) {
            match serde_json::from_str::<Trial>(line) {
                Ok(t) => {
                    if let Err(m) = check_trial(&t, &header.settings) {
                        return Err(store_error(path, format!("line {}: {m}", k + 1)));
                    }
                    trials.push(t)
                }
                // The last line of an interrupted append: the trial is run again.
                Err(_) if k + 1 == lines.len() && !complete => torn = true,
                Err(e) => {
                    return Err(store_error(path, format!("line {} is not a trial: {e}", k + 1)));
                }
            }
        }
        let store = Self {
            path: path.to_path_buf(),
            trials,
        };
        if torn {
            store.rewrite(&header)?;
        }
        Ok(store)
    }

    /// The finished trials, in order.
    pub fn trials(&self) -> &[Trial] {
        &self.trials
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends a finished trial and fsyncs it.
    pub fn append(&mut self, trial: &Trial) -> Result<()> {
        let mut line =
            serde_json::to_vec(trial).map_err(|e| store_error(&self.path, format!("encoding: {e}")))?;
        line.push(b'\n');
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&self.path)
            .map_err(|e| EvalError::io(&self.path, "opening to append", e))?;
        f.write_all(&line)
            .and_then(|()| f.sync_all())
            .map_err(|e| EvalError::io(&self.path, "appending a trial", e))?;
        self.trials.push(trial.clone());
        Ok(())
    }

    /// Writes the header and the whole trials again (dropping a torn line), atomically.
    fn rewrite(&self, header: &Header) -> Result<()> {
        let mut bytes =
            serde_json::to_vec(header).map_err(|e| store_error(&self.path, format!("encoding: {e}")))?;
        bytes.push(b'\n');
        for t in &self.trials {
            bytes.extend(
                serde_json::to_vec(t).map_err(|e| store_error(&self.path, format!("encoding: {e}")))?,
            );
            bytes.push(b'\n');
        }
        write_atomic(&self.path, &bytes)
    }
}

impl TrialObserver for TrialStore {
    fn trial(&mut self, log: &TrialLog<'_>) -> std::result::Result<(), BoxError> {
        self.append(log.trial).map_err(Into::into)
    }
}

fn check_settings(path: &Path, stored: &Settings, asked: &Settings) -> Result<()> {
    let keys: std::collections::BTreeSet<&String> = stored.keys().chain(asked.keys()).collect();
    for key in keys {
        let (s, a) = (stored.get(key), asked.get(key));
        if s != a {
            let show = |v: Option<&String>| v.map_or_else(|| "unset".to_string(), |v| format!("`{v}`"));
            return Err(store_error(
                path,
                format!(
                    "setting `{key}` is {} here but {} in the trials already on disk: finish this \
                     evaluation with its settings, or write the new one elsewhere",
                    show(a),
                    show(s)
                ),
            ));
        }
    }
    Ok(())
}

/// What a trial on disk must satisfy to count: every score a score (finite, in [0, 1]) and no
/// subtask longer than the stored `max_steps` setting allows.
fn check_trial(t: &Trial, settings: &Settings) -> std::result::Result<(), String> {
    let max_steps = settings.get("max_steps").and_then(|v| v.parse::<usize>().ok());
    for s in &t.subtasks {
        if !(0.0..=1.0).contains(&s.score) {
            return Err(format!(
                "trial of seed {}: {} scores {}, expected a score in [0, 1]",
                t.seed,
                s.subtask.name(),
                s.score
            ));
        }
        if let Some(m) = max_steps
            && s.ticks > m
        {
            return Err(format!(
                "trial of seed {}: {} ran {} ticks, more than the setting max_steps {m}",
                t.seed,
                s.subtask.name(),
                s.ticks
            ));
        }
    }
    Ok(())
}

fn store_error(path: &Path, message: String) -> EvalError {
    EvalError::Store {
        path: path.to_path_buf(),
        message,
    }
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    gcda_data::fsutil::write_atomic(path, bytes).map_err(|source| EvalError::Data {
        what: format!("writing {}", path.display()),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use gcda_runtime::{EndReason, Status};
    use gcda_types::{BimanualState, SubtaskId};

    fn trial(seed: u64, score: f32) -> Trial {
        Trial {
            seed,
            subtasks: vec![crate::trials::SubtaskScore {
                subtask: SubtaskId::GraspNeck,
                score,
                status: Status::Done {
                    reason: EndReason::GripperClosed,
                },
                ticks: 20,
                final_state: BimanualState::default(),
            }],
            fault: None,
            safety_events: 0,
            gaze_error_px: Some(7.5),
        }
    }

    fn settings(seed: &str) -> Settings {
        [
            ("seed".to_string(), seed.to_string()),
            ("task".into(), "banana".into()),
        ]
        .into()
    }

    #[test]
    fn trials_survive_a_reopen_and_a_torn_last_line_is_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cells/a.jsonl");
        let mut store = TrialStore::open(&path, &settings("5000")).unwrap();
        store.append(&trial(1, 1.0)).unwrap();
        store.append(&trial(2, 0.0)).unwrap();
        drop(store);
        let store = TrialStore::open(&path, &settings("5000")).unwrap();
        assert_eq!(store.trials(), &[trial(1, 1.0), trial(2, 0.0)]);
        // A kill in the middle of an append leaves part of a line.
        let mut f = std::fs::OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(br#"{"seed": 3, "subta"#).unwrap();
        drop(f);
        let mut store = TrialStore::open(&path, &settings("5000")).unwrap();
        assert_eq!(store.trials().len(), 2);
        store.append(&trial(3, 1.0)).unwrap();
        let store = TrialStore::open(&path, &settings("5000")).unwrap();
        assert_eq!(store.trials().len(), 3);
        assert_eq!(store.trials()[2], trial(3, 1.0));
    }

    #[test]
    fn other_settings_and_a_corrupt_middle_line_are_refused_naming_what() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.jsonl");
        let mut store = TrialStore::open(&path, &settings("5000")).unwrap();
        store.append(&trial(1, 1.0)).unwrap();
        let e = TrialStore::open(&path, &settings("7000"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("a.jsonl") && e.contains("`seed`") && e.contains("`7000`") && e.contains("`5000`"),
            "{e}"
        );
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.replace("\"seed\":1", "\"seed\":\"x\"") + "{}\n").unwrap();
        let e = TrialStore::open(&path, &settings("5000"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2 is not a trial"), "{e}");
        // A line that parses but cannot be a result.
        std::fs::write(&path, text.replace("\"score\":1.0", "\"score\":5.0")).unwrap();
        let e = TrialStore::open(&path, &settings("5000"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") && e.contains("scores 5"), "{e}");
        std::fs::write(&path, "not json\n").unwrap();
        let e = TrialStore::open(&path, &settings("5000"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 1") && e.contains("header"), "{e}");
    }
}
