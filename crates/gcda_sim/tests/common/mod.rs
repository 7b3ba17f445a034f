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

/// Moves the right hand 10 mm along the unit vector `dir` (world frame) in each of `ticks` ticks,
/// gripper closed, the left hand holding still: the wrong-direction pull of the tear tests.
#[allow(dead_code)] // experts.rs includes this module but pulls nothing
pub fn pull_right_closed(
    world: &mut gcda_sim::World,
    dir: [f32; 3],
    ticks: usize,
) -> Result<(), gcda_sim::SimError> {
    let left = gcda_sim::world::ArmTarget::from(world.state().left);
    for _ in 0..ticks {
        let mut t = gcda_sim::world::ArmTarget::from(world.state().right);
        for (p, a) in t.pose.position_m.iter_mut().zip(dir) {
            *p += 0.01 * a;
        }
        t.gripper = 1.0;
        world.step_tick(&gcda_types::Bimanual::new(left, t))?;
    }
    Ok(())
}
