//! The batch loader on simulator data: the crop-position shift (a dataset recorded with a fovea
//! margin gives the networks the same crops as one without in validation, and in training moves
//! each crop and its gaze input together), the gaze predictor's translated global image (image and
//! gaze label move together), the goal-relative trajectory targets and the absolute gripper target.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use gcda_data::{DatasetConfig, DatasetWriter, ImageKind, WriterOptions};
use gcda_train::AugmentConfig;
use gcda_train::augment::{crop_shift, gaze_shift, sample_seed};
use gcda_train::batch::{ImageSource, Item, LoaderSpec, fit_normalizers};
use gcda_train::data::SubtaskData;
use gcda_train::{GoalStatistics, GripperAction, TrajectoryStatistics};
use gcda_types::{SubtaskId, TaskId, VisionPreset};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Three GraspBanana demonstrations (the same scenes for every margin).
fn collect(dir: &Path, margin: u32) -> PathBuf {
    let path = dir.join(format!("margin-{margin}"));
    let preset = VisionPreset::SIM;
    let mut config = DatasetConfig::from_preset(preset, ImageKind::Global, true);
    config.fovea_margin = margin;
    let mut writer = DatasetWriter::create(&path, config, WriterOptions::default()).unwrap();
    let mut cfg = gcda_sim::CollectConfig::new(preset);
    cfg.fovea_margin = margin;
    gcda_sim::collect_episodes_range(&cfg, TaskId::Banana, SubtaskId::GraspBanana, 0..3, 5, |ep| {
        writer.append_episode(&ep).map(|_| ())
    })
    .unwrap();
    writer.finish().unwrap();
    path
}

/// Every frame of `data` with an action after it (`t < T`), as loader items of source 0.
fn acting_items(data: &SubtaskData) -> Vec<Item> {
    (0..data.samples.len())
        .filter(|&i| data.remaining(i) > 0)
        .map(|index| Item {
            source: 0,
            index,
            label: 0,
            copy: 0,
        })
        .collect()
}

/// The first `n` frames of `data` (all of them if fewer), as loader items of source 0.
fn first_items(data: &SubtaskData, n: usize) -> Vec<Item> {
    (0..data.samples.len().min(n))
        .map(|index| Item {
            source: 0,
            index,
            label: 0,
            copy: 0,
        })
        .collect()
}

fn spec(data: &Arc<SubtaskData>, augment: AugmentConfig) -> LoaderSpec {
    LoaderSpec {
        sources: vec![Arc::clone(data)],
        norms: Arc::new(
            fit_normalizers(
                data,
                &[0, 1, 2],
                GoalStatistics::GoalFrames,
                TrajectoryStatistics::Absolute,
                GripperAction::Delta,
            )
            .unwrap(),
        ),
        image: ImageSource::Fovea,
        batch_size: 16,
        augment,
        max_len: 8,
        goal_relative_trajectory: false,
    }
}

#[test]
fn goal_relative_trajectory_targets_decode_to_the_demonstrated_states_against_the_goal() {
    let tmp = tempfile::tempdir().unwrap();
    let data =
        Arc::new(SubtaskData::load(&collect(tmp.path(), 0), SubtaskId::GraspBanana, 2, &|| {}).unwrap());
    let norms = fit_normalizers(
        &data,
        &[0, 1, 2],
        GoalStatistics::GoalFrames,
        TrajectoryStatistics::GoalRelative,
        GripperAction::Delta,
    )
    .unwrap();
    let table = norms.trajectory.clone().expect("goal-relative statistics");
    let longest = data.episodes.iter().map(|e| e.goal_frame).max().unwrap();
    assert_eq!(table.steps_to_go.len(), longest);
    // The first entry is the spread one step before the goal, over the three episodes.
    let one: Vec<f32> = (0..20)
        .map(|k| {
            data.episodes
                .iter()
                .map(|e| e.states[e.goal_frame - 1][k] - e.states[e.goal_frame][k])
                .sum::<f32>()
                / 3.0
        })
        .collect();
    assert!(
        one.iter()
            .zip(&table.steps_to_go[0].mean)
            .all(|(a, b)| (a - b).abs() < 1e-5)
    );

    let mut relative = spec(&data, AugmentConfig::none());
    relative.norms = Arc::new(norms);
    relative.max_len = longest + 1;
    relative.goal_relative_trajectory = true;
    let absolute = LoaderSpec {
        goal_relative_trajectory: false,
        ..relative.clone()
    };
    let items = acting_items(&data);
    let (rel, abs) = (
        relative.build(&items, None).unwrap(),
        absolute.build(&items, None).unwrap(),
    );
    let mut differ = 0;
    for (row, it) in items.iter().enumerate() {
        let future = data.future(it.index);
        let goal = data.goal(it.index);
        let n = rel.lengths[row];
        assert_eq!(n, future.len());
        for (j, want) in future.iter().enumerate() {
            let at = (row * rel.traj_len + j) * 20;
            let y = &rel.trajectory[at..at + 20];
            let back = relative
                .norms
                .denormalize_trajectory_state(y, Some(&goal[..]), n - 1 - j)
                .unwrap();
            let err = back
                .iter()
                .zip(want)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f32::max);
            assert!(
                err < 1e-5,
                "row {row} step {j}: decoded {back:?}, demonstrated {want:?}"
            );
            differ += usize::from(y != &abs.trajectory[at..at + 20]);
        }
    }
    assert!(differ > 0, "goal-relative targets equal the absolute ones");
}

#[test]
fn the_margin_window_holds_the_crop_and_training_moves_crop_and_gaze_together() {
    let tmp = tempfile::tempdir().unwrap();
    let load = |p: &Path| Arc::new(SubtaskData::load(p, SubtaskId::GraspBanana, 2, &|| {}).unwrap());
    let plain = load(&collect(tmp.path(), 0));
    let margin = 10;
    let wide = load(&collect(tmp.path(), margin as u32));
    assert_eq!(wide.fovea_margin, margin);
    assert_eq!(wide.fovea_wh, plain.fovea_wh);
    assert_eq!(wide.samples.len(), plain.samples.len());
    let items = first_items(&wide, 24);

    // Validation: the centre of the window, the recorded gaze: what the margin-free data holds.
    let val_plain = spec(&plain, AugmentConfig::none()).build(&items, None).unwrap();
    let val_wide = spec(&wide, AugmentConfig::none()).build(&items, None).unwrap();
    assert_eq!(val_wide.image_wh, val_plain.image_wh);
    assert!(
        val_wide.image == val_plain.image,
        "the centre crop differs from the plain fovea"
    );
    assert_eq!(val_wide.gaze_px, val_plain.gaze_px);

    // Training with only the crop shift: each row's crop moved by its drawn shift, the gaze input
    // by the same pixels, never past the margin.
    let shift_only = AugmentConfig {
        crop_shift_px: 6.0,
        ..AugmentConfig::none()
    };
    let (run, epoch) = (3, 1);
    let train = spec(&wide, shift_only).build(&items, Some((run, epoch))).unwrap();
    let [w, h] = wide.fovea_wh;
    let mut moved = 0;
    for (row, it) in items.iter().enumerate() {
        let [dx, dy] = crop_shift(6.0, margin, sample_seed(run, epoch, it.index as u64));
        assert!(dx.abs() <= margin as i64 && dy.abs() <= margin as i64);
        moved += usize::from(dx != 0 || dy != 0);
        let g = &wide.samples[it.index].gaze;
        let want = [
            g[0] + dx as f32,
            g[1] + dy as f32,
            g[2] + dx as f32,
            g[3] + dy as f32,
        ];
        assert_eq!(&train.gaze_px[row * 4..row * 4 + 4], &want, "row {row}");
        // The left eye's red channel of this row against the stored window at the shift.
        let window = &wide.samples[it.index].fovea.left;
        let (x0, y0) = ((margin as i64 + dx) as u32, (margin as i64 + dy) as u32);
        let expect = window.crop(x0, y0, w as u32, h as u32);
        let got = &train.image[row * 6 * w * h..row * 6 * w * h + w * h];
        for p in [0, w * h / 2 + w / 3, w * h - 1] {
            assert_eq!(
                got[p],
                f32::from(expect.data[p * 3]) / 255.0,
                "row {row} pixel {p}"
            );
        }
    }
    assert!(
        moved * 2 > items.len(),
        "only {moved} of {} crops moved",
        items.len()
    );

    // The shift's spread: normal with the asked standard deviation, clamped to the margin.
    let draws: Vec<f64> = (0..4000)
        .flat_map(|k| crop_shift(6.0, 40, sample_seed(1, 2, k)))
        .map(|d| d as f64)
        .collect();
    let n = draws.len() as f64;
    let mean = draws.iter().sum::<f64>() / n;
    let std = (draws.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / n).sqrt();
    assert!(
        mean.abs() < 0.3 && (std - 6.0).abs() < 0.3,
        "mean {mean}, std {std}"
    );
    assert_eq!(crop_shift(6.0, 0, 9), [0, 0]);
    assert_eq!(crop_shift(0.0, 10, 9), [0, 0]);
}

#[test]
fn a_translated_global_image_moves_the_gaze_label_with_it_for_the_gaze_predictor_only() {
    let tmp = tempfile::tempdir().unwrap();
    let data =
        Arc::new(SubtaskData::load(&collect(tmp.path(), 0), SubtaskId::GraspBanana, 2, &|| {}).unwrap());
    let items = first_items(&data, 24);
    let shift = AugmentConfig {
        gaze_shift_px: 5,
        ..AugmentConfig::none()
    };
    let global = |augment| LoaderSpec {
        image: ImageSource::Global,
        ..spec(&data, augment)
    };
    let (run, epoch) = (4, 2);
    let train = global(shift.for_network(true))
        .build(&items, Some((run, epoch)))
        .unwrap();
    let [w, h] = train.image_wh;
    let per_px = [data.raw_wh[0] as f32 / w as f32, data.raw_wh[1] as f32 / h as f32];
    let mut moved = 0;
    for (row, it) in items.iter().enumerate() {
        let [sx, sy] = gaze_shift(5, sample_seed(run, epoch, it.index as u64));
        assert!(sx.abs() <= 5 && sy.abs() <= 5);
        moved += usize::from(sx != 0 || sy != 0);
        let g = &data.samples[it.index].gaze;
        let (fx, fy) = (sx as f32 * per_px[0], sy as f32 * per_px[1]);
        let want = [g[0] + fx, g[1] + fy, g[2] + fx, g[3] + fy];
        assert_eq!(&train.gaze_px[row * 4..row * 4 + 4], &want, "row {row}");
        // The right eye's green channel: the stored image's pixel `shift` up-left, or the edge.
        let stored = &data.samples[it.index].global.right;
        let got = &train.image[row * 6 * w * h + 4 * w * h..row * 6 * w * h + 5 * w * h];
        for (x, y) in [(0, 0), (w / 2, h / 3), (w - 1, h - 1), (7, h - 2)] {
            let src_x = (x as i64 - sx).clamp(0, w as i64 - 1) as u32;
            let src_y = (y as i64 - sy).clamp(0, h as i64 - 1) as u32;
            let want = f32::from(stored.pixel(src_x, src_y).unwrap()[1]) / 255.0;
            assert_eq!(got[y * w + x], want, "row {row} pixel ({x}, {y})");
        }
    }
    assert!(
        moved * 2 > items.len(),
        "only {moved} of {} images moved",
        items.len()
    );
    // Validation, and every network but the gaze predictor: the stored image and gaze.
    let val = global(shift).build(&items, None).unwrap();
    let other = global(shift.for_network(false))
        .build(&items, Some((run, epoch)))
        .unwrap();
    let plain = global(AugmentConfig::none()).build(&items, None).unwrap();
    for b in [&val, &other] {
        assert_eq!(b.gaze_px, plain.gaze_px);
        assert!(b.image == plain.image);
    }
}

#[test]
fn an_absolute_gripper_target_is_the_next_command_of_the_demonstration() {
    let tmp = tempfile::tempdir().unwrap();
    let data =
        Arc::new(SubtaskData::load(&collect(tmp.path(), 0), SubtaskId::GraspBanana, 2, &|| {}).unwrap());
    let fit = |g| {
        fit_normalizers(
            &data,
            &[0, 1, 2],
            GoalStatistics::GoalFrames,
            TrajectoryStatistics::Absolute,
            g,
        )
        .unwrap()
    };
    let mut spec = spec(&data, AugmentConfig::none());
    spec.norms = Arc::new(fit(GripperAction::Absolute));
    assert_eq!(spec.norms.gripper_action, GripperAction::Absolute);
    let items = acting_items(&data);
    let b = spec.build(&items, None).unwrap();
    let mut closing = 0;
    for (row, it) in items.iter().enumerate() {
        let y = spec
            .norms
            .action
            .denormalize_row(&b.action[row * 14..row * 14 + 14])
            .unwrap();
        // GraspBanana's acting hand is the left one: its target is the command of the next frame.
        let next = &data.samples[it.index + 1].state;
        assert!(
            (y[6] - next[9]).abs() < 1e-4,
            "row {row}: {} against {}",
            y[6],
            next[9]
        );
        assert!((y[13] - next[19]).abs() < 1e-4, "row {row}");
        let a = spec
            .norms
            .gripper_action
            .decode(&data.samples[it.index].state, &y);
        assert!((a[6] - data.samples[it.index].action[6]).abs() < 1e-4);
        closing += usize::from(data.samples[it.index].action[6] > 0.1);
    }
    assert!(closing > 0, "no demonstration closes its gripper");
    // The delta form keeps the dataset's action.
    assert_ne!(fit(GripperAction::Delta).action, spec.norms.action);
}
