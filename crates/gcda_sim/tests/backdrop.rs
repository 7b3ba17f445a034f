//! Known and novel backdrops (the paper's robustness experiment): the two cloth sets never share a
//! look, and scenes use the configured set (known cloths are plain or checkered, novel ones plain
//! or striped).

use gcda_sim::collect::CollectConfig;
use gcda_sim::objects::{Backdrop, random_table_in};
use gcda_sim::render::{Material, Pattern};
use gcda_sim::tasks;
use gcda_types::{SubtaskId, TaskId, VisionPreset};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn draws(b: Backdrop, n: usize) -> Vec<Material> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    (0..n).map(|_| random_table_in(b, &mut rng)).collect()
}

#[test]
fn novel_cloths_never_look_like_known_ones() {
    let known = draws(Backdrop::Known, 300);
    let novel = draws(Backdrop::Novel, 300);
    assert!(
        known
            .iter()
            .all(|m| !matches!(m.pattern, Pattern::Stripes { .. }))
    );
    assert!(
        novel
            .iter()
            .all(|m| !matches!(m.pattern, Pattern::Checker { .. }))
    );
    assert!(novel.iter().any(|m| matches!(m.pattern, Pattern::Stripes { .. })));
    // Colour: every novel cloth is far (L1 > 60) from every known one.
    let l1 = |a: &Material, b: &Material| -> i32 {
        (0..3).map(|i| (a.rgb[i] as i32 - b.rgb[i] as i32).abs()).sum()
    };
    let nearest = novel
        .iter()
        .map(|n| known.iter().map(|k| l1(n, k)).min().unwrap_or(i32::MAX))
        .min()
        .unwrap();
    assert!(nearest > 60, "a novel cloth is {nearest} (L1) from a known one");
}

#[test]
fn scenes_use_the_configured_backdrop() {
    for (backdrop, subtask, task) in [
        (Backdrop::Novel, SubtaskId::PickCoin, TaskId::PickCoin),
        (Backdrop::Novel, SubtaskId::GraspNeck, TaskId::Banana),
        (Backdrop::Known, SubtaskId::PickCoin, TaskId::PickCoin),
    ] {
        let mut cfg = CollectConfig::new(VisionPreset::SIM);
        cfg.task.backdrop = backdrop;
        for seed in 0..6 {
            let st = tasks::setup(task, subtask, seed, &cfg.task).unwrap();
            let table = st.world.scene.table.unwrap();
            let m = Material::from_user_data(st.world.physics.colliders.get(table).unwrap().user_data);
            let striped = matches!(m.pattern, Pattern::Stripes { .. });
            let checkered = matches!(m.pattern, Pattern::Checker { .. });
            match backdrop {
                Backdrop::Known => assert!(!striped, "{m:?}"),
                Backdrop::Novel => assert!(!checkered, "{m:?}"),
            }
        }
    }
}
