//! The action-type latch of the paper (Fig. 2 caption): "once the ATC's output transitions from
//! local-action to global-action or global-action to local-action, the ATC's output is fixed,
//! improving system robustness despite possibly noisy output of the ATC."
//!
//! The paper switches on the first differing output. [`ActionTypeLatch::with_frames`] asks for
//! `k` consecutive ones instead (our addition, paper-silent on noise within a switch).

use gcda_types::{ActionType, NetworkType, SubtaskSpec};
use serde::Serialize;

/// Holds the current action type of a subtask and switches it at most once.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ActionTypeLatch {
    current: ActionType,
    /// Whether the subtask has an ATC at all (Global-only subtasks never switch).
    switchable: bool,
    latched: bool,
    /// Consecutive differing outputs that switch (1: the paper).
    frames: usize,
    /// Differing outputs in a row so far.
    run: usize,
}

impl ActionTypeLatch {
    /// A latch at the subtask's first action type (Global for G and G->L, Local for L->G).
    pub fn new(spec: &SubtaskSpec) -> Self {
        Self::with_frames(spec, 1)
    }

    /// A latch that switches after `frames` consecutive ATC outputs that differ from the current
    /// type (at least 1; 1 is [`ActionTypeLatch::new`], the paper).
    pub fn with_frames(spec: &SubtaskSpec, frames: usize) -> Self {
        let switchable = matches!(
            spec.network_type,
            NetworkType::GlobalToLocal | NetworkType::LocalToGlobal
        );
        Self {
            current: spec.first_action_type(),
            switchable,
            latched: false,
            frames: frames.max(1),
            run: 0,
        }
    }

    /// The current action type.
    pub fn current(&self) -> ActionType {
        self.current
    }

    /// Whether the one allowed switch has happened.
    pub fn is_latched(&self) -> bool {
        self.latched
    }

    /// Whether this subtask consults the ATC (not yet latched and switchable).
    pub fn wants_atc(&self) -> bool {
        self.switchable && !self.latched
    }

    /// Feeds one ATC output; returns the action type to use this tick. The `frames`-th
    /// consecutive output that differs from the starting type switches and latches; everything
    /// after is ignored.
    pub fn update(&mut self, atc_output: ActionType) -> ActionType {
        if !self.wants_atc() {
            return self.current;
        }
        if atc_output == self.current {
            self.run = 0;
        } else {
            self.run += 1;
            if self.run >= self.frames {
                self.current = atc_output;
                self.latched = true;
            }
        }
        self.current
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ActionType::{Global, Local};
    use gcda_types::SubtaskId;

    #[test]
    fn global_to_local_switches_once() {
        let mut l = ActionTypeLatch::new(&SubtaskId::GraspNeck.spec());
        assert_eq!(l.current(), Global);
        assert_eq!(l.update(Global), Global);
        assert_eq!(l.update(Local), Local);
        assert!(l.is_latched());
        // A noisy ATC flipping back is ignored.
        assert_eq!(l.update(Global), Local);
        assert_eq!(l.update(Local), Local);
    }

    #[test]
    fn with_frames_it_takes_that_many_in_a_row() {
        let mut l = ActionTypeLatch::with_frames(&SubtaskId::GraspNeck.spec(), 3);
        // Two local frames, then a global one: the count starts over.
        for atc in [Local, Local, Global, Local, Local] {
            assert_eq!(l.update(atc), Global);
        }
        assert!(!l.is_latched());
        assert_eq!(l.update(Local), Local);
        assert!(l.is_latched());
        assert_eq!(l.update(Global), Local);
        // 0 frames means 1: the paper's latch.
        let mut p = ActionTypeLatch::with_frames(&SubtaskId::GraspNeck.spec(), 0);
        assert_eq!(p.update(Local), Local);
    }

    #[test]
    fn local_to_global_starts_local() {
        let mut l = ActionTypeLatch::new(&SubtaskId::PeelRight.spec());
        assert_eq!(l.current(), Local);
        assert_eq!(l.update(Global), Global);
        assert_eq!(l.update(Local), Global);
    }

    #[test]
    fn global_only_never_switches() {
        let mut l = ActionTypeLatch::new(&SubtaskId::GraspBanana.spec());
        assert!(!l.wants_atc());
        assert_eq!(l.update(Local), Global);
    }
}
