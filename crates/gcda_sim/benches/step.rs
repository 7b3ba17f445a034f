//! One control step at the `sim` preset: physics to the next 5 Hz tick plus the global and the
//! foveated stereo renders, on one core (a one-thread rayon pool), and its parts (`control_part_*`:
//! the physics tick, and the global and foveated renders with and without shadows). Also one whole
//! GraspNeck demonstration with images on the default pool.
//!
//! `cargo bench -p gcda_sim --bench step`

use criterion::{Criterion, criterion_group, criterion_main};
use gcda_sim::collect::{CollectConfig, run_episode};
use gcda_sim::render::{RenderOptions, render_fovea, render_global_as_runtime};
use gcda_sim::tasks;
use gcda_sim::world::ArmTarget;
use gcda_types::{ArmSide, Bimanual, SubtaskId, TaskId, VisionPreset};
use std::hint::black_box;

fn control_step(c: &mut Criterion) {
    let preset = VisionPreset::SIM;
    let cfg = CollectConfig::new(preset);
    let Ok(pool) = rayon::ThreadPoolBuilder::new().num_threads(1).build() else {
        return;
    };
    let Ok(mut setup) = tasks::setup(TaskId::Banana, SubtaskId::GraspNeck, 1, &cfg.task) else {
        return;
    };
    let opts = RenderOptions::default();
    let home = setup.world.state();
    let gaze = setup
        .world
        .rig
        .project_gaze(setup.world.tool_iso(ArmSide::Right).translation)
        .unwrap_or_default();
    let mut k = 0u32;
    c.bench_function(
        "control_step_sim_1core (physics tick + 2x global + 2x fovea)",
        |b| {
            b.iter(|| {
                pool.install(|| {
                    // Sway the right hand 2 cm back and forth: the arm moves every tick.
                    k += 1;
                    let mut t = Bimanual::new(ArmTarget::from(home.left), ArmTarget::from(home.right));
                    t.right.pose.position_m[0] += if k.is_multiple_of(2) { 0.02 } else { -0.02 };
                    let w = &mut setup.world;
                    let _ = w.step_tick(&t);
                    black_box(render_global_as_runtime(&w.physics, &w.rig, &preset, &opts));
                    black_box(render_fovea(&w.physics, &w.rig, &preset, &gaze, &opts));
                })
            })
        },
    );
    // The parts of a control step, to see where its time goes.
    c.bench_function("control_part_physics_tick_sim", |b| {
        b.iter(|| {
            pool.install(|| {
                k += 1;
                let mut t = Bimanual::new(ArmTarget::from(home.left), ArmTarget::from(home.right));
                t.right.pose.position_m[0] += if k.is_multiple_of(2) { 0.02 } else { -0.02 };
                black_box(setup.world.step_tick(&t).is_ok())
            })
        })
    });
    let p = &setup.world.physics;
    c.bench_function(
        "render_global_stereo_sim_1core (as the runtime resizes it)",
        |b| {
            b.iter(|| {
                pool.install(|| black_box(render_global_as_runtime(p, &setup.world.rig, &preset, &opts)))
            })
        },
    );
    c.bench_function("control_part_render_fovea_stereo_sim_1core", |b| {
        b.iter(|| pool.install(|| black_box(render_fovea(p, &setup.world.rig, &preset, &gaze, &opts))))
    });
    let flat = RenderOptions {
        shadows: false,
        ..opts
    };
    c.bench_function("control_part_render_global_stereo_sim_1core_no_shadows", |b| {
        b.iter(|| pool.install(|| black_box(render_global_as_runtime(p, &setup.world.rig, &preset, &flat))))
    });
    c.bench_function("control_part_render_fovea_stereo_sim_1core_no_shadows", |b| {
        b.iter(|| pool.install(|| black_box(render_fovea(p, &setup.world.rig, &preset, &gaze, &flat))))
    });
}

fn demonstration(c: &mut Criterion) {
    let cfg = CollectConfig::new(VisionPreset::SIM);
    let mut g = c.benchmark_group("episode");
    g.sample_size(10);
    let mut seed = 0u64;
    g.bench_function("grasp_neck_demo_with_images_sim", |b| {
        b.iter(|| {
            seed += 1;
            black_box(run_episode(TaskId::Banana, SubtaskId::GraspNeck, seed, &cfg).map(|o| o.score))
        })
    });
    g.finish();
}

criterion_group!(benches, control_step, demonstration);
criterion_main!(benches);
