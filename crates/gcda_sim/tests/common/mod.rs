//! Helpers shared by the simulator's integration tests.

use std::hash::{Hash, Hasher};

/// A hash of everything an episode records per frame: both eyes' global images and foveae,
/// state, action, gaze, force/torque and the action-type label (same seed -> same hash).
pub fn episode_hash(e: &gcda_data::Episode) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    for f in &e.frames {
        f.images.left.data.hash(&mut h);
        f.images.right.data.hash(&mut h);
        if let Some(fv) = &f.fovea {
            fv.left.data.hash(&mut h);
            fv.right.data.hash(&mut h);
        }
        for v in f
            .state
            .encode()
            .iter()
            .chain(f.action.encode().iter())
            .chain(f.gaze.encode().iter())
            .chain(f.force_torque.force_n.iter())
            .chain(f.force_torque.torque_nm.iter())
        {
            v.to_bits().hash(&mut h);
        }
        f.action_type.to_i64().hash(&mut h);
    }
    h.finish()
}
