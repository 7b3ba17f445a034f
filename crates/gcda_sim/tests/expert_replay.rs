//! A perfect imitation must not fail in the closed-loop harness: for every learned subtask, the
//! expert demonstration replayed as a policy ([`gcda_runtime::Replay`]: its gaze, labels, case,
//! recorded states as the global trajectory, the step to the next recorded state as the local
//! action) runs through the runtime's executor ([`gcda_runtime::run_task`], Algorithm 1) on the
//! same start scene and is scored by the simulator where `gcda run` scores, in `on_subtask_end`.
//! It must score what the expert scored. A subtask this test cannot pass is one no trained policy
//! can. The simulator renders nothing ([`SimRobot::blind`]): the replay never looks at pixels.
//!
//! One exception, measured: Reach*'s score needs the finger to touch the flap, and a replay of
//! the reached states (what a network trained on them commands) ends about 0.5 mm from the
//! expert's final hand position — enough, in ReachLeft's scene 22, to end out of contact with the
//! fingertip 6.8 mm from the border (8 mm allowed). Reach* must agree in 2 of 3 scenes;
//! `gcda bench tolerance` gives the rate over many.

use gcda_runtime::{ControllerConfig, PushConfig, Replay, TaskController, run_task};
use gcda_sim::collect::{CollectConfig, run_episode, start_world};
use gcda_sim::{SharedSim, SimRobot};
use gcda_types::{ManualClock, SubtaskId, TaskId, VisionPreset};

/// (expert score, replay score, replay ticks, demonstration frames).
fn replay(task: TaskId, subtask: SubtaskId, seed: u64) -> Result<(f32, f32, usize, usize), String> {
    let fail = |what: &str, e: &dyn std::fmt::Display| format!("{subtask} seed {seed}: {what}: {e}");
    let preset = VisionPreset::SIM;
    let mut cfg = CollectConfig::new(preset);
    cfg.images = false;
    let expert = run_episode(task, subtask, seed, &cfg).map_err(|e| fail("expert demonstration", &e))?;
    let frames = expert.episode.frames.len();
    let sim = SharedSim::new(SimRobot::blind(
        start_world(task, subtask, seed, &cfg).map_err(|e| fail("start scene", &e))?,
    ));
    let mut robot = sim.clone();
    let f = &expert.episode.frames;
    let mut policy = Replay::new(
        subtask,
        f.iter().map(|f| f.state).collect(),
        f.iter().map(|f| f.gaze).collect(),
        f.iter().map(|f| f.action_type).collect(),
        expert.episode.meta.case,
    )
    .ok_or_else(|| fail("demonstration", &"fewer than 2 frames"))?;
    let mut controller = TaskController::with_subtasks(
        vec![subtask],
        ControllerConfig::for_preset(preset),
        PushConfig::default(),
    );
    let mut scored = None;
    let run = run_task(
        &mut robot,
        &mut ManualClock::default(),
        &mut controller,
        &mut policy,
        &mut |r| {
            assert!(scored.is_none(), "{subtask} ended twice");
            scored = Some(gcda_sim::score(r.subtask, &sim.0.borrow().world));
        },
    );
    assert!(run.robot_fault.is_none(), "{subtask}: {:?}", run.robot_fault);
    let result = &run.results[0];
    assert!(
        matches!(result.status, gcda_runtime::Status::Done { .. }),
        "{subtask} seed {seed}: the replay ended {:?} after {} ticks",
        result.status,
        result.ticks
    );
    let scored = scored.ok_or_else(|| fail("replay", &"never scored"))?;
    Ok((expert.score, scored, result.ticks, frames))
}

/// Three scenes for every learned subtask of `task`; each subtask's expert must succeed in at
/// least one of them, so the comparison covers a success. Reach* may disagree in one (see the
/// module doc).
fn check(task: TaskId) -> Result<(), String> {
    let mut failed = vec![];
    let learned = task
        .spec()
        .subtasks
        .iter()
        .copied()
        .filter(|s| !s.spec().is_hand_crafted());
    for s in learned {
        let contact_knife_edge = matches!(s, SubtaskId::ReachRight | SubtaskId::ReachLeft);
        let mut disagreements = vec![];
        let mut expert_successes = 0;
        for seed in [21, 22, 23] {
            let (expert, replayed, ticks, frames) = replay(task, s, seed)?;
            let line = format!(
                "{s} seed {seed}: expert {expert}, replay {replayed} ({ticks} ticks, {frames} frames)"
            );
            eprintln!("{line}");
            if replayed != expert {
                disagreements.push(line);
            }
            expert_successes += usize::from(expert > 0.5);
        }
        if disagreements.len() > usize::from(contact_knife_edge) {
            failed.extend(disagreements);
        }
        if expert_successes == 0 {
            return Err(format!("{s}: the expert failed in every scene"));
        }
    }
    if failed.is_empty() {
        Ok(())
    } else {
        Err(format!("{failed:?}"))
    }
}

#[test]
fn replayed_banana_demonstrations_score_what_the_expert_scored() {
    check(TaskId::Banana).unwrap();
}

#[test]
fn replayed_pick_coin_and_bowl_demonstrations_score_what_the_expert_scored() {
    check(TaskId::PickCoin).unwrap();
    check(TaskId::MoveBowl).unwrap();
}
