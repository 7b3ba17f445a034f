//! Every column, file and metadata key of a GC-DA dataset, in one place.
//!
//! A GC-DA dataset is a LeRobot v3.0 dataset (images stored as PNG inside parquet, no videos)
//! with these columns in `data/chunk-XXX/file-XXX.parquet`:
//!
//! | column | dtype, shape | meaning |
//! | --- | --- | --- |
//! | `observation.images.left` / `.right` | image `[H, W, 3]` | global image per eye (or raw, see `image_kind`) |
//! | `observation.images.fovea_left` / `_right` | image `[h, w, 3]` | optional: foveated crop at the gaze, raw resolution, with `fovea_margin` pixels around it |
//! | `observation.state` | float32 `[20]` | `s_t`, names [`BimanualState::names`] |
//! | `action` | float32 `[14]` | `a_t = s_{t+1} - s_t`, names [`Action::names`] |
//! | `observation.gaze` | float32 `[4]` | stereo gaze in raw pixels, names [`Gaze::names`] |
//! | `observation.force_torque` | float32 `[6]` | right-wrist F/T, names [`ForceTorque::names`] |
//! | `subtask_index` | int64 `[1]` | row of `meta/subtasks.parquet` (subtask name, e.g. `reach-right`) |
//! | `action_type` | int64 `[1]` | 0 global, 1 local, -1 unlabelled |
//! | `timestamp` | float32 `[1]` | `frame_index / fps` |
//! | `frame_index`, `episode_index`, `index`, `task_index` | int64 `[1]` | LeRobot's automatic columns |
//!
//! Per-episode GC-DA facts are extra columns of `meta/episodes/chunk-XXX/file-XXX.parquet`
//! (LeRobot loads the episodes table and ignores columns it does not know; verified with
//! lerobot 0.4.4): [`EP_SUBTASK`], [`EP_GOAL_FRAME`], [`EP_ANNOTATION`], [`EP_CASE`], [`EP_SEED`].
//! Dataset-wide GC-DA facts (image kind, vision preset, fovea size and margin, format version) live in
//! [`GCDA_META_PATH`] (`meta/gcda.json`), a file LeRobot never opens. Subtask names live in
//! `meta/subtasks.parquet`, the table LeRobot 0.4.4 itself reads to add `item["subtask"]`.
//!
//! [`BimanualState::names`]: gcda_types::BimanualState::names
//! [`Action::names`]: gcda_types::Action::names
//! [`Gaze::names`]: gcda_types::Gaze::names
//! [`ForceTorque::names`]: gcda_types::ForceTorque::names

/// Left-eye image (global, or raw when `image_kind` is `raw`).
pub const IMAGE_LEFT: &str = "observation.images.left";
/// Right-eye image.
pub const IMAGE_RIGHT: &str = "observation.images.right";
/// Left-eye foveated crop (optional column).
pub const FOVEA_LEFT: &str = "observation.images.fovea_left";
/// Right-eye foveated crop (optional column).
pub const FOVEA_RIGHT: &str = "observation.images.fovea_right";
/// The 20-d robot state.
pub const STATE: &str = "observation.state";
/// The 14-d action.
pub const ACTION: &str = "action";
/// The 4-d stereo gaze.
pub const GAZE: &str = "observation.gaze";
/// The 6-d right-wrist force/torque.
pub const FORCE_TORQUE: &str = "observation.force_torque";
/// Index into `meta/subtasks.parquet`.
pub const SUBTASK_INDEX: &str = "subtask_index";
/// Global (0) / local (1) / unlabelled (-1).
pub const ACTION_TYPE: &str = "action_type";

/// LeRobot automatic column: seconds since the episode start.
pub const TIMESTAMP: &str = "timestamp";
/// LeRobot automatic column: frame number inside the episode.
pub const FRAME_INDEX: &str = "frame_index";
/// LeRobot automatic column: episode number.
pub const EPISODE_INDEX: &str = "episode_index";
/// LeRobot automatic column: frame number across the dataset.
pub const INDEX: &str = "index";
/// LeRobot automatic column: row of `meta/tasks.parquet`.
pub const TASK_INDEX: &str = "task_index";

/// The five automatic columns LeRobot adds to every dataset, in its order.
pub const AUTOMATIC: [&str; 5] = [TIMESTAMP, FRAME_INDEX, EPISODE_INDEX, INDEX, TASK_INDEX];

/// Episodes-table column: the subtask's name (`reach-right`), redundant with `subtask_index` but
/// readable without the subtasks table.
pub const EP_SUBTASK: &str = "gcda/subtask";
/// Episodes-table column: frame index of the goal state `s_T`.
pub const EP_GOAL_FRAME: &str = "gcda/goal_frame";
/// Episodes-table column: annotation provenance (`human`, `classifier`, `geometric`, `none`).
pub const EP_ANNOTATION: &str = "gcda/annotation";
/// Episodes-table column: hard-to-reach case (`normal`, `from_left`, `from_right`).
pub const EP_CASE: &str = "gcda/case";
/// Episodes-table column: simulator seed (null when not from the simulator).
pub const EP_SEED: &str = "gcda/seed";

/// `meta/info.json`.
pub const INFO_PATH: &str = "meta/info.json";
/// `meta/stats.json`.
pub const STATS_PATH: &str = "meta/stats.json";
/// `meta/tasks.parquet`.
pub const TASKS_PATH: &str = "meta/tasks.parquet";
/// `meta/subtasks.parquet` (read by LeRobot 0.4.4 when the data has `subtask_index`).
pub const SUBTASKS_PATH: &str = "meta/subtasks.parquet";
/// `meta/gcda.json`: GC-DA dataset-wide metadata.
pub const GCDA_META_PATH: &str = "meta/gcda.json";
/// Directory of the episodes tables.
pub const EPISODES_DIR: &str = "meta/episodes";
/// Directory of the data files.
pub const DATA_DIR: &str = "data";
/// LeRobot's data path template.
pub const DATA_PATH_TEMPLATE: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
/// The codebase version this crate reads and writes.
pub const CODEBASE_VERSION: &str = "v3.0";

/// Path of data file `(chunk, file)` relative to the dataset root.
pub fn data_file(chunk: u64, file: u64) -> String {
    format!("data/chunk-{chunk:03}/file-{file:03}.parquet")
}

/// Path of episodes file `(chunk, file)` relative to the dataset root.
pub fn episodes_file(chunk: u64, file: u64) -> String {
    format!("meta/episodes/chunk-{chunk:03}/file-{file:03}.parquet")
}

/// The GC-DA non-image vector columns with their lengths and names from `gcda_types`.
pub fn vector_columns() -> Vec<(&'static str, usize, Vec<String>)> {
    use gcda_types::{Action, BimanualState, ForceTorque, Gaze};
    vec![
        (STATE, BimanualState::DIM, BimanualState::names()),
        (ACTION, Action::DIM, Action::names()),
        (
            GAZE,
            Gaze::DIM,
            Gaze::names().iter().map(|s| s.to_string()).collect(),
        ),
        (
            FORCE_TORQUE,
            ForceTorque::DIM,
            ForceTorque::names().iter().map(|s| s.to_string()).collect(),
        ),
    ]
}
