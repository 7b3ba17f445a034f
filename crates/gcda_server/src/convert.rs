//! Conversions between protobuf messages and gcda domain types, with the checks the door needs.

use crate::proto;
use gcda_runtime::{SafetyEvent, Status as RunStatus, TaskDecision};
use gcda_types::{
    ActionType, BimanualState, Command, ForceTorque, Observation, RgbImage, StereoImage, VisionPreset,
};
use tonic::Status;

/// What a decoded observation turned out to be.
#[derive(Debug)]
pub enum Decoded {
    /// A usable observation.
    Observation(Observation),
    /// Well-formed but unusable (non-finite measured state): answer with a hold.
    Hold(SafetyEvent),
}

fn image(field: &str, img: Option<&proto::Image>, preset: &VisionPreset) -> Result<RgbImage, Status> {
    let img = img.ok_or_else(|| Status::invalid_argument(format!("observation.{field}: missing image")))?;
    if img.width != preset.raw.width || img.height != preset.raw.height {
        return Err(Status::invalid_argument(format!(
            "observation.{field}: image is {}x{}, the server's {} preset expects raw {}x{}",
            img.width, img.height, preset.name, preset.raw.width, preset.raw.height
        )));
    }
    RgbImage::from_raw(img.width, img.height, img.rgb.clone())
        .map_err(|e| Status::invalid_argument(format!("observation.{field}: {e}")))
}

/// Checks and converts an observation.
pub fn decode_observation(obs: &proto::Observation, preset: &VisionPreset) -> Result<Decoded, Status> {
    let left = image("left", obs.left.as_ref(), preset)?;
    let right = image("right", obs.right.as_ref(), preset)?;
    if obs.state.len() != BimanualState::DIM {
        return Err(Status::invalid_argument(format!(
            "observation.state: expected {} floats, got {}",
            BimanualState::DIM,
            obs.state.len()
        )));
    }
    if obs.force_torque.len() != ForceTorque::DIM {
        return Err(Status::invalid_argument(format!(
            "observation.force_torque: expected {} floats, got {}",
            ForceTorque::DIM,
            obs.force_torque.len()
        )));
    }
    let state = match BimanualState::decode(&obs.state) {
        Ok(s) => s,
        Err(_) => return Ok(Decoded::Hold(SafetyEvent::NonFinite { source: "state" })),
    };
    let force_torque = match ForceTorque::decode(&obs.force_torque) {
        Ok(f) => f,
        Err(_) => {
            return Ok(Decoded::Hold(SafetyEvent::NonFinite {
                source: "force_torque",
            }));
        }
    };
    Ok(Decoded::Observation(Observation {
        timestamp_secs: obs.timestamp_secs,
        raw_images: StereoImage::new(left, right),
        state,
        force_torque,
    }))
}

/// The protobuf image of an [`RgbImage`].
pub fn encode_image(img: &RgbImage) -> proto::Image {
    proto::Image {
        width: img.width,
        height: img.height,
        rgb: img.data.clone(),
    }
}

/// The protobuf observation of an [`Observation`] (what a robot client sends).
pub fn encode_observation(obs: &Observation) -> proto::Observation {
    proto::Observation {
        timestamp_secs: obs.timestamp_secs,
        left: Some(encode_image(&obs.raw_images.left)),
        right: Some(encode_image(&obs.raw_images.right)),
        state: obs.state.encode().to_vec(),
        force_torque: obs.force_torque.encode().to_vec(),
        subtask_override: String::new(),
    }
}

/// `(kind, target)` of a command.
pub fn encode_command(cmd: &Command) -> (proto::CommandKind, Vec<f32>) {
    match cmd {
        Command::Hold => (proto::CommandKind::Hold, vec![]),
        Command::PoseTarget(s) => (proto::CommandKind::PoseTarget, s.encode().to_vec()),
        Command::Delta(a) => (proto::CommandKind::Delta, a.encode().to_vec()),
    }
}

/// The command of a decision (what a robot client executes).
pub fn decode_command(d: &proto::Decision) -> Result<Command, String> {
    match proto::CommandKind::try_from(d.kind) {
        Ok(proto::CommandKind::Hold) => Ok(Command::Hold),
        Ok(proto::CommandKind::PoseTarget) => BimanualState::decode(&d.target)
            .map(Command::PoseTarget)
            .map_err(|e| e.to_string()),
        Ok(proto::CommandKind::Delta) => gcda_types::Action::decode(&d.target)
            .map(Command::Delta)
            .map_err(|e| e.to_string()),
        _ => Err(format!("decision.kind {} is not a command", d.kind)),
    }
}

fn status_name(s: &RunStatus) -> &'static str {
    match s {
        RunStatus::Running => "running",
        RunStatus::Done { .. } => "done",
        RunStatus::TimedOut => "timed_out",
        RunStatus::Aborted { .. } => "aborted",
    }
}

/// The protobuf decision of one task tick.
pub fn encode_decision(d: &TaskDecision, decide_ms: f64) -> proto::Decision {
    let (kind, target) = encode_command(&d.command);
    let mut out = proto::Decision {
        kind: kind as i32,
        target,
        subtask: d.subtask.map(|s| s.name().to_string()).unwrap_or_default(),
        decide_ms,
        ..Default::default()
    };
    if let Some(r) = &d.report {
        out.action_type = match r.action_type {
            ActionType::Global => proto::ActionType::Global,
            ActionType::Local => proto::ActionType::Local,
        } as i32;
        out.gaze = r.gaze.map(|g| g.encode().to_vec()).unwrap_or_default();
        if let Some(plan) = &r.new_plan {
            out.plan_len = plan.len() as u32;
            out.plan = plan.iter().flat_map(|s| s.encode()).collect();
        }
        out.safety_events = r
            .safety_events
            .iter()
            .filter_map(|e| serde_json::to_string(e).ok())
            .collect();
        out.step = r.step as u64;
    }
    out.status = if d.task_finished {
        "task_finished".into()
    } else {
        d.ended
            .as_ref()
            .map(|e| status_name(&e.status))
            .unwrap_or("running")
            .into()
    };
    out
}

/// A hold decision for a well-formed but unusable observation.
pub fn hold_decision(event: &SafetyEvent, subtask: Option<&str>) -> proto::Decision {
    proto::Decision {
        kind: proto::CommandKind::Hold as i32,
        subtask: subtask.unwrap_or_default().to_string(),
        status: "running".into(),
        safety_events: serde_json::to_string(event).ok().into_iter().collect(),
        ..Default::default()
    }
}

/// Most characters of client text [`echo_client_text`] copies into a status message.
pub const MAX_ECHOED_CHARS: usize = 64;

/// Client-supplied text, quoted and escaped for a status message, cut at [`MAX_ECHOED_CHARS`]
/// characters (of the escaped form, on a character boundary) with an ellipsis and the original
/// length: `"aaaa…" (10000 bytes)`. Every status that repeats client text goes through this, so a
/// client cannot make the server build, log or send back arbitrarily large messages.
pub fn echo_client_text(text: &str) -> String {
    let mut shown = String::new();
    let mut n = 0;
    for c in text.chars() {
        let escaped = c.escape_debug();
        if n + escaped.len() > MAX_ECHOED_CHARS {
            return format!("\"{shown}…\" ({} bytes)", text.len());
        }
        n += escaped.len();
        shown.extend(escaped);
    }
    format!("\"{shown}\"")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn echoed_client_text_is_capped_on_a_char_boundary() {
        assert_eq!(echo_client_text("peel-banana"), "\"peel-banana\"");
        let long = "a".repeat(10_000);
        let e = echo_client_text(&long);
        assert_eq!(e, format!("\"{}…\" (10000 bytes)", "a".repeat(MAX_ECHOED_CHARS)));
        // Multi-byte characters are never split; control characters are escaped and counted
        // escaped.
        let e = echo_client_text(&"é".repeat(100));
        assert!(
            e.starts_with(&format!("\"{}…\"", "é".repeat(MAX_ECHOED_CHARS))),
            "{e}"
        );
        assert!(e.ends_with("(200 bytes)"), "{e}");
        let e = echo_client_text(&"\u{1b}".repeat(100));
        assert!(e.len() < 100, "{e}");
        assert!(!e.contains('\u{1b}'), "{e}");
    }
}
