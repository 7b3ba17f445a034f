//! Write 3 episodes with images, read them back bit-identical; validate; stats; sampler; view.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::*;
use gcda_data::columns as col;
use gcda_data::{
    DataError, Dataset, Order, Sampler, SamplerConfig, ViewOptions, WriterOptions, validate, visiting_order,
};

#[test]
fn three_episodes_roundtrip_bit_identical() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    let eps = episodes(3, 10);
    write(
        &root,
        &eps,
        WriterOptions {
            rows_per_group: 4,
            ..Default::default()
        },
    );

    let ds = Dataset::open(&root).unwrap();
    assert_eq!(ds.num_episodes(), 3);
    assert_eq!(ds.len(), eps.iter().map(|e| e.frames.len() as u64).sum::<u64>());
    assert_eq!(ds.tasks(), ["peel a banana with two arms"]);
    assert_eq!(
        ds.data_files().len(),
        3,
        "one data file per committed episode by default"
    );
    let mut reader = ds.reader();
    let mut index = 0u64;
    for (e, ep) in eps.iter().enumerate() {
        assert_eq!(ds.episode_meta(e).unwrap(), ep.meta);
        for (f, fr) in ep.frames.iter().enumerate() {
            let r = reader.record(index).unwrap();
            assert_eq!(
                (r.index, r.episode_index, r.frame_index),
                (index, e as u64, f as u64)
            );
            assert_eq!(r.timestamp, (f as f64 / 5.0) as f32 as f64);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(r.f32s(col::STATE).unwrap()), bits(&fr.state.encode()));
            assert_eq!(bits(r.f32s(col::ACTION).unwrap()), bits(&fr.action.encode()));
            assert_eq!(bits(r.f32s(col::GAZE).unwrap()), bits(&fr.gaze.encode()));
            assert_eq!(
                bits(r.f32s(col::FORCE_TORQUE).unwrap()),
                bits(&fr.force_torque.encode())
            );
            assert_eq!(r.i64(col::ACTION_TYPE), Some(fr.action_type.to_i64()));
            assert_eq!(r.image(col::IMAGE_LEFT).unwrap(), &fr.images.left);
            assert_eq!(r.image(col::IMAGE_RIGHT).unwrap(), &fr.images.right);
            let fv = fr.fovea.as_ref().unwrap();
            assert_eq!(r.image(col::FOVEA_LEFT).unwrap(), &fv.left);
            assert_eq!(r.image(col::FOVEA_RIGHT).unwrap(), &fv.right);
            let sub = r.i64(col::SUBTASK_INDEX).unwrap() as usize;
            assert_eq!(ds.subtasks()[sub], ep.meta.subtask.name());
            // Typed frame: everything exact but the state, which goes through Euler angles.
            let typed = r.to_frame(ds.root()).unwrap();
            assert_eq!(typed.images, fr.images);
            assert_eq!(typed.fovea, fr.fovea);
            assert_eq!(
                (typed.action, typed.gaze, typed.force_torque, typed.action_type),
                (fr.action, fr.gaze, fr.force_torque, fr.action_type)
            );
            for (a, b) in typed.state.encode().iter().zip(fr.state.encode()) {
                assert!((a - b).abs() < 1e-6);
            }
            index += 1;
        }
    }
    let back = ds.read_episode(1).unwrap();
    assert_eq!(back.meta, eps[1].meta);
    assert_eq!(back.frames.len(), eps[1].frames.len());
    assert!(matches!(reader.record(index), Err(DataError::OutOfRange { .. })));

    // Feature names are the gcda_types names.
    let st = ds.info().features.get(col::STATE).unwrap();
    assert_eq!(st.names_list().unwrap(), gcda_types::BimanualState::names());
    assert!(
        gcda_data::gcda_compat(&ds).is_compatible(),
        "{:?}",
        gcda_data::gcda_compat(&ds)
    );

    let report = validate(&root).unwrap();
    assert_eq!(report.frames, ds.len());
    assert_eq!(report.images, ds.len() * 4);
    assert!(report.warnings.is_empty(), "{:?}", report.warnings);
    assert!(report.gcda_issues.is_empty());
}

#[test]
fn stats_match_a_direct_computation_and_survive_appends() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    let eps = episodes(3, 1);
    write(&root, &eps[..2], WriterOptions::default());
    let mut w = gcda_data::DatasetWriter::open_append(&root, WriterOptions::default()).unwrap();
    w.append_episode(&eps[2]).unwrap();
    w.finish().unwrap();

    let stored = gcda_data::stats(&root).unwrap();
    let computed = gcda_data::compute_stats(&root).unwrap();
    let all: Vec<[f32; 20]> = eps
        .iter()
        .flat_map(|e| e.frames.iter().map(|f| f.state.encode()))
        .collect();
    let n = all.len() as f64;
    for j in [0usize, 7, 19] {
        let mean = all.iter().map(|s| s[j] as f64).sum::<f64>() / n;
        let var = all.iter().map(|s| (s[j] as f64 - mean).powi(2)).sum::<f64>() / n;
        let s = &stored[col::STATE];
        assert_eq!(s.count, n as u64);
        assert!((s.mean[j] - mean).abs() < 1e-9 && (s.std[j] - var.sqrt()).abs() < 1e-9);
        assert!((computed[col::STATE].std[j] - var.sqrt()).abs() < 1e-9);
    }
    for name in [col::IMAGE_LEFT, col::FOVEA_RIGHT, col::INDEX, col::ACTION_TYPE] {
        let (a, b) = (&stored[name], &computed[name]);
        for k in 0..a.mean.len() {
            assert!(
                (a.mean[k] - b.mean[k]).abs() < 1e-9 && (a.std[k] - b.std[k]).abs() < 1e-9,
                "{name}"
            );
            assert_eq!((a.min[k], a.max[k]), (b.min[k], b.max[k]), "{name}");
        }
    }
    let img = &stored[col::IMAGE_LEFT];
    assert!(img.mean.iter().chain(&img.max).all(|v| (0.0..=1.0).contains(v)));
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(root.join(col::STATS_PATH)).unwrap()).unwrap();
    assert_eq!(json[col::IMAGE_LEFT]["mean"].as_array().unwrap().len(), 3);
    assert!(json[col::IMAGE_LEFT]["mean"][0][0][0].is_f64());
    assert!(json[col::INDEX]["max"][0].is_i64());
}

#[test]
fn sampler_is_deterministic_complete_and_worker_independent() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    write(
        &root,
        &episodes(3, 5),
        WriterOptions {
            rows_per_group: 3,
            ..Default::default()
        },
    );
    let ds = Dataset::open(&root).unwrap();
    let run = |order: Order, workers: usize, seed: u64| -> Vec<u64> {
        let cfg = SamplerConfig {
            order,
            workers,
            seed,
            capacity: 2,
            block: 2,
            ..Default::default()
        };
        Sampler::new(&ds, cfg)
            .unwrap()
            .map(|r| r.unwrap().index)
            .collect()
    };
    let a = run(Order::ShuffleFrames, 1, 7);
    assert_eq!(a, run(Order::ShuffleFrames, 3, 7));
    assert_ne!(a, run(Order::ShuffleFrames, 2, 8));
    let mut sorted = a.clone();
    sorted.sort();
    assert_eq!(sorted, (0..ds.len()).collect::<Vec<_>>());
    assert_eq!(run(Order::Sequential, 2, 0), (0..ds.len()).collect::<Vec<_>>());
    let by_ep = run(Order::ShuffleEpisodes, 2, 3);
    for w in by_ep.windows(2) {
        let (e0, e1) = (ds.episode_of(w[0]).unwrap(), ds.episode_of(w[1]).unwrap());
        if e0.episode_index == e1.episode_index {
            assert_eq!(w[1], w[0] + 1);
        }
    }
    assert_eq!(run(Order::Indices(vec![4, 0, 4]), 2, 0), vec![4, 0, 4]);
    assert!(
        visiting_order(
            &ds,
            &SamplerConfig {
                order: Order::Indices(vec![999]),
                ..Default::default()
            }
        )
        .is_err()
    );
    // Projection: only the state is decoded.
    let cfg = SamplerConfig {
        columns: Some(vec![col::STATE.into()]),
        ..Default::default()
    };
    let r = Sampler::new(&ds, cfg).unwrap().next().unwrap().unwrap();
    assert!(r.f32s(col::STATE).is_some() && r.image(col::IMAGE_LEFT).is_none());
    // Dropping a sampler mid-way stops its threads.
    let mut s = Sampler::new(
        &ds,
        SamplerConfig {
            capacity: 1,
            ..Default::default()
        },
    )
    .unwrap();
    s.next();
    drop(s);
}

#[test]
fn view_draws_a_contact_sheet() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    write(&root, &episodes(1, 2), WriterOptions::default());
    let opts = ViewOptions {
        columns: 3,
        scale: 2,
        ..Default::default()
    };
    let sheet = gcda_data::view(&root, 0, &opts).unwrap();
    // 5 frames -> 3 x 2 tiles of (32*2 + 6) x (18*2 + 6 + 14).
    assert_eq!((sheet.width, sheet.height), (3 * 70, 2 * 56));
    assert_eq!(sheet.pixel(0, 0), Some(gcda_data::view::GLOBAL_RGB));
    assert_eq!(sheet.pixel(70, 0), Some(gcda_data::view::GLOBAL_RGB));
    assert_eq!(
        sheet.pixel(2 * 70, 0),
        Some(gcda_data::view::LOCAL_RGB),
        "frames 2.. of 5 are local"
    );
    assert_eq!(sheet.pixel(70, 56), Some(gcda_data::view::LOCAL_RGB));
    assert!(sheet.data.chunks(3).any(|p| p == gcda_data::view::GAZE_RGB));
    let out = tmp.path().join("sheet.png");
    gcda_data::write_png(&out, &sheet).unwrap();
    assert_eq!(gcda_data::read_png(&out).unwrap(), sheet);
    assert!(gcda_data::view(&root, 5, &opts).is_err());
}

#[test]
fn writer_rejects_bad_episodes_with_named_fields() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    let mut w = gcda_data::DatasetWriter::create(&root, small_config(), WriterOptions::default()).unwrap();
    let mut ep = episodes(1, 0).remove(0);
    ep.frames[2].gaze.left_px[1] = f32::NAN;
    let e = w.append_episode(&ep).unwrap_err().to_string();
    assert!(e.contains(col::GAZE) && e.contains("frame 2"), "{e}");
    let mut ep = episodes(1, 0).remove(0);
    ep.frames[1].images.right = gcda_types::RgbImage::black(31, 18);
    let e = w.append_episode(&ep).unwrap_err().to_string();
    assert!(e.contains(col::IMAGE_RIGHT) && e.contains("31x18"), "{e}");
    let mut ep = episodes(1, 0).remove(0);
    ep.frames[0].fovea = None;
    assert!(w.append_episode(&ep).unwrap_err().to_string().contains("fovea"));
    let mut ep = episodes(1, 0).remove(0);
    ep.meta.goal_frame = 99;
    assert!(
        w.append_episode(&ep)
            .unwrap_err()
            .to_string()
            .contains(col::EP_GOAL_FRAME)
    );
    w.finish().unwrap();
    assert!(!root.exists(), "nothing valid was appended, nothing written");
    // An existing dataset is not overwritten by create.
    write(&root, &episodes(1, 0), WriterOptions::default());
    assert!(matches!(
        gcda_data::DatasetWriter::create(&root, small_config(), WriterOptions::default()),
        Err(DataError::Conflict { .. })
    ));
}

/// A fovea margin: the fovea columns hold the crop with the margin around it, `meta/gcda.json`
/// the crop size and the margin; frames of the crop's size alone are refused, and so is appending
/// with another margin.
#[test]
fn a_fovea_margin_is_stored_around_the_crop_and_kept_on_append() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    let margin = 4;
    let mut config = small_config();
    config.fovea_margin = margin;
    let crop = config.fovea_size.unwrap();
    let stored = gcda_types::Resolution::new(crop.width + 2 * margin, crop.height + 2 * margin);
    assert_eq!(config.fovea_stored_size(), Some(stored));
    let synth = gcda_data::synth::SynthConfig {
        fovea: Some(stored),
        ..small_synth()
    };
    let ep = gcda_data::synth::episode(3, 6, &synth);
    let mut w = gcda_data::DatasetWriter::create(&root, config.clone(), WriterOptions::default()).unwrap();
    let e = w
        .append_episode(&episodes(1, 0).remove(0))
        .unwrap_err()
        .to_string();
    assert!(e.contains(col::FOVEA_LEFT) && e.contains("16x12"), "{e}");
    w.append_episode(&ep).unwrap();
    w.finish().unwrap();

    let ds = Dataset::open(&root).unwrap();
    let meta = ds.gcda_meta().unwrap();
    assert_eq!(meta.fovea_size, Some([crop.width, crop.height]));
    assert_eq!(meta.fovea_margin, margin);
    assert_eq!(
        ds.info()
            .features
            .get(col::FOVEA_LEFT)
            .and_then(|f| f.image_size()),
        Some((stored.width, stored.height))
    );
    assert_eq!(ds.read_episode(0).unwrap().frames[2].fovea, ep.frames[2].fovea);
    let report = validate(&root).unwrap();
    assert!(report.gcda_issues.is_empty(), "{:?}", report.gcda_issues);
    assert_eq!(
        gcda_data::DatasetConfig::from_dataset(&ds).unwrap().fovea_margin,
        margin
    );

    let mut other = config;
    other.fovea_margin = 0;
    assert!(matches!(
        gcda_data::DatasetWriter::create_or_append(&root, other, WriterOptions::default()),
        Err(DataError::Conflict { .. })
    ));
}

/// The collection settings are stored in `meta/gcda.json`; an append with other settings (or
/// from another producer: rollouts into demonstrations) is refused naming the setting, and a
/// dataset that recorded none is not checked.
#[test]
fn collection_settings_are_kept_and_checked_on_append() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    let settings = |pairs: &[(&str, &str)]| {
        let mut c = small_config();
        c.collection = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        c
    };
    let experts = settings(&[("producer", "experts"), ("backdrop", "known")]);
    let mut w = gcda_data::DatasetWriter::create(&root, experts.clone(), WriterOptions::default()).unwrap();
    w.append_episode(&episodes(1, 0).remove(0)).unwrap();
    w.finish().unwrap();
    let ds = Dataset::open(&root).unwrap();
    assert_eq!(ds.gcda_meta().unwrap().collection, experts.collection);
    assert!(validate(&root).unwrap().gcda_issues.is_empty());

    let refused = |c: gcda_data::DatasetConfig| match gcda_data::DatasetWriter::create_or_append(
        &root,
        c,
        WriterOptions::default(),
    ) {
        Err(e @ DataError::Conflict { .. }) => e.to_string(),
        Err(e) => panic!("expected a conflict, got {e}"),
        Ok(_) => panic!("appended"),
    };
    let e = refused(settings(&[("producer", "experts"), ("backdrop", "novel")]));
    assert!(
        e.contains("backdrop known") && e.contains("backdrop novel"),
        "{e}"
    );
    // The producer is named first, whatever else differs.
    let e = refused(settings(&[("producer", "rollouts")]));
    assert!(
        e.contains("producer experts") && e.contains("producer rollouts"),
        "{e}"
    );
    let mut w = gcda_data::DatasetWriter::create_or_append(&root, experts, WriterOptions::default()).unwrap();
    w.append_episode(&episodes(2, 1).remove(1)).unwrap();
    w.finish().unwrap();
    assert_eq!(Dataset::open(&root).unwrap().num_episodes(), 2);

    // A dataset without recorded settings is appended to unchecked, and stays without.
    let bare = tmp.path().join("bare");
    let mut w = gcda_data::DatasetWriter::create(&bare, small_config(), WriterOptions::default()).unwrap();
    w.append_episode(&episodes(1, 0).remove(0)).unwrap();
    w.finish().unwrap();
    let mut w = gcda_data::DatasetWriter::create_or_append(
        &bare,
        settings(&[("producer", "experts")]),
        WriterOptions::default(),
    )
    .unwrap();
    w.append_episode(&episodes(2, 1).remove(1)).unwrap();
    w.finish().unwrap();
    assert!(
        Dataset::open(&bare)
            .unwrap()
            .gcda_meta()
            .unwrap()
            .collection
            .is_empty()
    );
}
