//! In-memory records of one step and one episode, before they are written or after they are read.
//!
//! This is the contract between producers (simulator, robot recorder) and the dataset writer, and
//! between the reader and consumers (training). Column names are in [`crate::columns`].

use gcda_types::{
    Action, ActionTypeLabel, AnnotationProvenance, BimanualState, ForceTorque, Gaze, HardToReachCase,
    StereoImage, SubtaskId,
};

/// One recorded step `t` of an episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// `observation.images.{left,right}`: the global image per eye (raw resized to the preset's
    /// global resolution). A dataset may instead store raw images here (see the dataset's
    /// `image_kind` in `meta/gcda.json`).
    pub images: StereoImage,
    /// `observation.images.fovea_{left,right}`: the foveated window at the recorded gaze, at raw
    /// resolution. Optional: a dataset either has it on every frame or on none.
    pub fovea: Option<StereoImage>,
    /// `observation.state`: `s_t`.
    pub state: BimanualState,
    /// `action`: `a_t = s_{t+1} - s_t` (zero on the last step).
    pub action: Action,
    /// `observation.gaze`: the operator's stereo gaze at `t`, raw-image pixels.
    pub gaze: Gaze,
    /// `observation.force_torque`: right-wrist F/T at `t`.
    pub force_torque: ForceTorque,
    /// `action_type`: global, local or unlabelled.
    pub action_type: ActionTypeLabel,
}

/// Per-episode facts that are not per-frame.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeMeta {
    /// The LeRobot task string (e.g. "peel a banana with two arms").
    pub task: String,
    /// The subtask this episode demonstrates (`subtask_index` column; one subtask per episode).
    pub subtask: SubtaskId,
    /// Frame index of the goal state `s_T` (normally the last frame).
    pub goal_frame: usize,
    /// Who produced the `action_type` labels.
    pub annotation: AnnotationProvenance,
    /// Normal or a hard-to-reach case (ReachRight/ReachLeft).
    pub case: HardToReachCase,
    /// Seed that produced this episode in the simulator, if it came from one.
    pub seed: Option<u64>,
}

/// One episode: its frames in order and its metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// Per-episode metadata.
    pub meta: EpisodeMeta,
    /// Frames `0..T`, in time order.
    pub frames: Vec<Frame>,
}
