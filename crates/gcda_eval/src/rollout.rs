//! `gcda run --record`: a closed-loop rollout turned into dataset episodes, one per subtask, so a
//! policy's behaviour can be viewed (`gcda dataset view`), compared with the demonstrations, and
//! replayed like any recording.
//!
//! Each tick's frame holds what the policy saw and did: the global image made from the raw camera
//! image, the fovea cropped at the *predicted* gaze, the state, the force/torque, the executed
//! action `s_{t+1} - s_t`, and the action type the controller used (provenance `classifier`: it is
//! the ATC's output, latched). The observation after a subtask's last command (the first of the
//! next subtask, or one more observation at the end of the trial) is its goal frame `s_T`, as in
//! the simulator's demonstrations.

use gcda_data::{Episode, EpisodeMeta, Frame};
use gcda_runtime::TaskTick;
use gcda_runtime::views::{fovea_view, global_view};
use gcda_types::{
    Action, ActionType, ActionTypeLabel, AnnotationProvenance, Gaze, HardToReachCase, Observation, TaskId,
    VisionPreset,
};

/// The gaze of a tick without a prediction (it stopped before the gaze predictor): the last
/// predicted one, or the image centre before any.
fn centre_gaze(preset: &VisionPreset) -> Gaze {
    let c = [preset.raw.width as f32 / 2.0, preset.raw.height as f32 / 2.0];
    Gaze {
        left_px: c,
        right_px: c,
    }
}

/// One episode per subtask of a trial. `observations[i]` is what tick `ticks[i]` decided on;
/// `after` is the observation after the last tick (the final state).
pub fn rollout_episodes(
    task: TaskId,
    preset: &VisionPreset,
    seed: u64,
    observations: &[Observation],
    ticks: &[TaskTick],
    after: Option<&Observation>,
) -> Vec<Episode> {
    let n = observations.len().min(ticks.len());
    let mut episodes = Vec::new();
    let mut start = 0;
    let mut last_gaze = centre_gaze(preset);
    while start < n {
        let Some(subtask) = ticks[start].subtask else {
            start += 1;
            continue;
        };
        let end = (start..n)
            .find(|&i| ticks[i].subtask != Some(subtask))
            .unwrap_or(n);
        let goal_obs = if end < n { Some(&observations[end]) } else { after };
        let mut frames = Vec::with_capacity(end - start + 1);
        let mut cases = [0usize; 3];
        let mut label = ActionTypeLabel::Unlabelled;
        for i in start..end {
            let report = ticks[i].report.as_ref();
            let gaze = report.and_then(|r| r.gaze).unwrap_or(last_gaze);
            last_gaze = gaze;
            if let Some(r) = report {
                cases[r.case.index()] += 1;
                label = match r.action_type {
                    ActionType::Global => ActionTypeLabel::Global,
                    ActionType::Local => ActionTypeLabel::Local,
                };
            }
            frames.push(frame(&observations[i], gaze, label, preset));
        }
        if let Some(obs) = goal_obs {
            frames.push(frame(obs, last_gaze, label, preset));
        }
        for t in 0..frames.len().saturating_sub(1) {
            frames[t].action = Action::between(&frames[t].state, &frames[t + 1].state);
        }
        let case = HardToReachCase::ALL
            .into_iter()
            .max_by_key(|c| cases[c.index()])
            .unwrap_or(HardToReachCase::Normal);
        episodes.push(Episode {
            meta: EpisodeMeta {
                task: task.spec().description.to_string(),
                subtask,
                goal_frame: frames.len().saturating_sub(1),
                annotation: AnnotationProvenance::Classifier,
                case,
                seed: Some(seed),
            },
            frames,
        });
        start = end;
    }
    episodes
}

fn frame(obs: &Observation, gaze: Gaze, label: ActionTypeLabel, preset: &VisionPreset) -> Frame {
    Frame {
        images: global_view(&obs.raw_images, preset),
        fovea: Some(fovea_view(&obs.raw_images, &gaze, preset)),
        state: obs.state,
        action: Action::between(&obs.state, &obs.state),
        gaze,
        force_torque: obs.force_torque,
        action_type: label,
    }
}
