//! Bad input gives a clear error naming the file and field, never a panic; a property test
//! corrupts bytes of every file of a small dataset.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use arrow_array::{Array, ArrayRef, FixedSizeListArray, Float32Array, RecordBatch};
use common::*;
use gcda_data::columns as col;
use gcda_data::{DataError, Dataset, WriterOptions, validate};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use proptest::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

/// A small GC-DA dataset, written once per test process.
fn base() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, p) = DIR.get_or_init(|| {
        let t = tempfile::tempdir().unwrap();
        let p = t.path().join("ds");
        write(
            &p,
            &episodes(2, 3),
            WriterOptions {
                rows_per_group: 2,
                ..Default::default()
            },
        );
        (t, p)
    });
    p
}

/// A fresh writable copy of the base dataset; `foreign` drops gcda.json (no checksums), so
/// field-level checks are reached instead of the checksum check.
fn copy(foreign: bool) -> (tempfile::TempDir, PathBuf) {
    let t = tempfile::tempdir().unwrap();
    let p = t.path().join("ds");
    copy_dir(base(), &p);
    if foreign {
        std::fs::remove_file(p.join(col::GCDA_META_PATH)).unwrap();
    }
    (t, p)
}

fn data0() -> &'static str {
    "data/chunk-000/file-000.parquet"
}

fn err_of(root: &Path) -> String {
    match validate(root) {
        Ok(r) => panic!("expected an error, validate passed: {r}"),
        Err(e) => e.to_string(),
    }
}

fn rewrite_parquet(path: &Path, f: impl FnOnce(RecordBatch) -> RecordBatch) {
    let file = std::fs::File::open(path).unwrap();
    let batches: Vec<RecordBatch> = ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap()
        .map(|b| b.unwrap())
        .collect();
    assert_eq!(batches.len(), 1, "test files hold one batch");
    let out = f(batches[0].clone());
    let file = std::fs::File::create(path).unwrap();
    let mut w = ArrowWriter::try_new(file, out.schema(), None).unwrap();
    w.write(&out).unwrap();
    w.close().unwrap();
}

fn replace_column(b: RecordBatch, name: &str, a: ArrayRef) -> RecordBatch {
    let i = b.schema().index_of(name).unwrap();
    let mut cols = b.columns().to_vec();
    cols[i] = a;
    RecordBatch::try_new(b.schema(), cols).unwrap()
}

#[test]
fn missing_files_are_named() {
    for (rel, needle) in [
        (col::INFO_PATH, "meta/info.json"),
        (col::TASKS_PATH, "meta/tasks.parquet"),
        (
            "meta/episodes/chunk-000/file-000.parquet",
            "meta/episodes/chunk-000/file-000.parquet",
        ),
        (data0(), data0()),
    ] {
        for foreign in [false, true] {
            let (_t, root) = copy(foreign);
            std::fs::remove_file(root.join(rel)).unwrap();
            let e = Dataset::open(&root).unwrap_err();
            let s = e.to_string();
            assert!(
                s.contains(needle) || s.contains("are missing"),
                "{rel} (foreign {foreign}): {s}"
            );
            assert!(
                matches!(e, DataError::Missing { .. } | DataError::Order { .. }),
                "{rel}: {e:?}"
            );
        }
    }
    let (_t, root) = copy(true);
    std::fs::remove_dir_all(root.join("meta/episodes")).unwrap();
    assert!(Dataset::open(&root).unwrap_err().to_string().contains("episodes"));
    assert!(
        Dataset::open(root.join("nope"))
            .unwrap_err()
            .to_string()
            .contains("nope")
    );
}

#[test]
fn truncated_files_are_named() {
    for foreign in [false, true] {
        let (_t, root) = copy(foreign);
        for rel in files(&root) {
            let (_t2, r2) = {
                let t = tempfile::tempdir().unwrap();
                let p = t.path().join("ds");
                copy_dir(&root, &p);
                (t, p)
            };
            let p = r2.join(&rel);
            let len = std::fs::metadata(&p).unwrap().len();
            std::fs::OpenOptions::new()
                .write(true)
                .open(&p)
                .unwrap()
                .set_len(len / 2)
                .unwrap();
            let e = err_of(&r2);
            assert!(e.contains(&rel), "truncated {rel} (foreign {foreign}): {e}");
        }
    }
}

#[test]
fn checksums_catch_any_byte_change_in_values() {
    // Flip one byte of a float in a data file: only the checksum can see it.
    let (_t, root) = copy(false);
    let p = root.join(data0());
    let mut b = std::fs::read(&p).unwrap();
    let k = b.len() / 2;
    b[k] ^= 0x10;
    std::fs::write(&p, b).unwrap();
    let e = err_of(&root);
    assert!(e.contains("checksum mismatch") && e.contains(data0()), "{e}");
}

/// Without meta/gcda.json (no checksums), fps 0 and an fps that contradicts the
/// timestamps are errors naming info.json's `fps` and the data file's `timestamp`.
#[test]
fn fps_zero_or_contradicting_the_timestamps_is_an_error() {
    let set_fps = |root: &Path, fps: u64| {
        let path = root.join(col::INFO_PATH);
        let mut info: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        info["fps"] = fps.into();
        std::fs::write(&path, serde_json::to_vec_pretty(&info).unwrap()).unwrap();
    };
    let (_t, root) = copy(true);
    validate(&root).unwrap();
    set_fps(&root, 0);
    let e = err_of(&root);
    assert!(
        e.contains("info.json") && e.contains("fps") && e.contains("is 0"),
        "{e}"
    );
    set_fps(&root, 7);
    let e = err_of(&root);
    assert!(
        e.contains(data0()) && e.contains("timestamp") && e.contains("fps 7"),
        "{e}"
    );
    // The fixture written by LeRobot's conventions (no gcda.json) still validates at its fps.
    validate(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/lerobot-v3-dual-ur5")).unwrap();
}

/// `verify_checksums` (what `gcda train` runs first) sees a flipped byte of a data
/// file, and says when a dataset has no checksums to verify.
#[test]
fn verify_checksums_sees_a_changed_data_file() {
    let (_t, root) = copy(false);
    assert!(gcda_data::verify_checksums(&root).unwrap());
    let p = root.join(data0());
    let mut b = std::fs::read(&p).unwrap();
    let k = b.len() / 2;
    b[k] ^= 0x10;
    std::fs::write(&p, b).unwrap();
    let e = gcda_data::verify_checksums(&root).unwrap_err().to_string();
    assert!(e.contains("checksum mismatch") && e.contains(data0()), "{e}");
    let (_t, foreign) = copy(true);
    assert!(!gcda_data::verify_checksums(&foreign).unwrap());
}

#[test]
fn wrong_shapes_and_dtypes_are_named() {
    let edit_info = |f: &dyn Fn(&mut serde_json::Value)| {
        let (t, root) = copy(true);
        let p = root.join(col::INFO_PATH);
        let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
        f(&mut v);
        std::fs::write(&p, serde_json::to_vec(&v).unwrap()).unwrap();
        (t, root)
    };
    let (_t, root) = edit_info(&|v| v["features"][col::STATE]["shape"] = serde_json::json!([21]));
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(
        e.contains(data0()) && e.contains(col::STATE) && e.contains("[21]"),
        "{e}"
    );
    let (_t, root) = edit_info(&|v| v["features"][col::ACTION]["dtype"] = serde_json::json!("int64"));
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(e.contains(col::ACTION) && e.contains("int64"), "{e}");
    let (_t, root) = edit_info(&|v| v["features"][col::IMAGE_LEFT]["shape"] = serde_json::json!([18, 33, 3]));
    let e = err_of(&root);
    assert!(
        e.contains(col::IMAGE_LEFT) && e.contains("32x18") && e.contains("33x18"),
        "{e}"
    );
    let (_t, root) = edit_info(&|v| v["codebase_version"] = serde_json::json!("v2.1"));
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(e.contains("codebase_version") && e.contains("v2.1"), "{e}");
    let (_t, root) = edit_info(&|v| {
        v["features"].as_object_mut().unwrap().remove(col::FRAME_INDEX);
    });
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(e.contains("frame_index"), "{e}");
    let (_t, root) = edit_info(&|v| v["total_frames"] = serde_json::json!(99));
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(e.contains("total_frames") && e.contains("99"), "{e}");
    let (_t, root) = edit_info(&|v| {
        v["features"].as_object_mut().unwrap().remove(col::GAZE);
    });
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(e.contains(col::GAZE) && e.contains("extra columns"), "{e}");
    let (_t, root) = copy(true);
    std::fs::write(root.join(col::INFO_PATH), b"{\"codebase_version\": ").unwrap();
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(e.contains("info.json") && e.contains("JSON"), "{e}");
}

#[test]
fn a_frame_of_another_subtask_inside_an_episode_is_named() {
    let (_t, root) = copy(true);
    let p = root.join(data0());
    rewrite_parquet(&p, |b| {
        let a = b
            .column_by_name(col::SUBTASK_INDEX)
            .unwrap()
            .as_any()
            .downcast_ref::<arrow_array::Int64Array>()
            .unwrap()
            .clone();
        let mut v: Vec<i64> = a.values().to_vec();
        v[1] = if v[1] == 0 { 1 } else { 0 };
        replace_column(b, col::SUBTASK_INDEX, Arc::new(arrow_array::Int64Array::from(v)))
    });
    let ds = Dataset::open(&root).unwrap();
    let e = ds.read_episode(0).unwrap_err();
    assert!(matches!(e, DataError::Value { index: 1, .. }), "{e:?}");
    assert!(e.to_string().contains(col::SUBTASK_INDEX), "{e}");
}

#[test]
fn nan_values_are_named_with_file_field_and_index() {
    let (_t, root) = copy(true);
    rewrite_floats(&root.join(data0()), col::GAZE, |v| v[4 * 3 + 1] = f32::NAN); // row 3, entry 1
    let ds = Dataset::open(&root).unwrap();
    let e = ds.record(3).unwrap_err();
    let s = e.to_string();
    assert!(matches!(e, DataError::Value { index: 3, .. }), "{e:?}");
    assert!(
        s.contains(data0()) && s.contains(col::GAZE) && s.contains("NaN"),
        "{s}"
    );
    assert!(ds.record(2).is_ok());
    assert!(err_of(&root).contains("NaN"));
}

#[test]
fn out_of_order_episodes_and_rows_are_named() {
    // Episodes table rows swapped.
    let (_t, root) = copy(true);
    let ep = "meta/episodes/chunk-000/file-000.parquet";
    // Merge both episodes files into one with the rows in the wrong order.
    let read = |p: &Path| -> RecordBatch {
        let f = std::fs::File::open(p).unwrap();
        ParquetRecordBatchReaderBuilder::try_new(f)
            .unwrap()
            .build()
            .unwrap()
            .next()
            .unwrap()
            .unwrap()
    };
    let e0 = read(&root.join(ep));
    let e1 = read(&root.join("meta/episodes/chunk-000/file-001.parquet"));
    std::fs::remove_file(root.join(ep)).unwrap();
    let file = std::fs::File::create(root.join(ep)).unwrap();
    let mut w = ArrowWriter::try_new(file, e1.schema(), None).unwrap();
    w.write(&e1).unwrap();
    w.close().unwrap();
    let file = std::fs::File::create(root.join("meta/episodes/chunk-000/file-001.parquet")).unwrap();
    let mut w = ArrowWriter::try_new(file, e0.schema(), None).unwrap();
    w.write(&e0).unwrap();
    w.close().unwrap();
    let e = Dataset::open(&root).unwrap_err();
    assert!(matches!(e, DataError::Order { .. }), "{e}");
    assert!(
        e.to_string()
            .contains("episode_index 1 at position 0: episodes out of order"),
        "{e}"
    );

    // An episode that does not start where the one before it ended.
    let (_t, root) = copy(true);
    rewrite_parquet(&root.join("meta/episodes/chunk-000/file-001.parquet"), |b| {
        let from = b
            .column_by_name("dataset_from_index")
            .unwrap()
            .as_any()
            .downcast_ref::<arrow_array::Int64Array>()
            .unwrap()
            .clone();
        let shifted: arrow_array::Int64Array = from.values().iter().map(|v| Some(v + 1)).collect();
        replace_column(b, "dataset_from_index", Arc::new(shifted))
    });
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(
        e.contains("episode 1: dataset_from_index is") && e.contains("(episode 0 ends at frame"),
        "{e}"
    );

    // A data row whose `index` is wrong.
    let (_t, root) = copy(true);
    rewrite_parquet(&root.join(data0()), |b| {
        let mut v: Vec<i64> = b
            .column_by_name(col::INDEX)
            .unwrap()
            .as_any()
            .downcast_ref::<arrow_array::Int64Array>()
            .unwrap()
            .values()
            .to_vec();
        v.swap(0, 1);
        replace_column(b, col::INDEX, Arc::new(arrow_array::Int64Array::from(v)))
    });
    let e = err_of(&root);
    assert!(
        e.contains(data0()) && e.contains("'index'") && e.contains("frame index 0"),
        "{e}"
    );

    // An extra column fails (as in LeRobot's loader).
    let (_t, root) = copy(true);
    rewrite_parquet(&root.join(data0()), |b| {
        let mut fields: Vec<arrow_schema::Field> =
            b.schema().fields().iter().map(|f| f.as_ref().clone()).collect();
        fields.push(arrow_schema::Field::new(
            "extra",
            arrow_schema::DataType::Float32,
            true,
        ));
        let mut cols = b.columns().to_vec();
        cols.push(Arc::new(Float32Array::from(vec![0.0; b.num_rows()])));
        RecordBatch::try_new(Arc::new(arrow_schema::Schema::new(fields)), cols).unwrap()
    });
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(e.contains("'extra'") && e.contains(data0()), "{e}");
}

#[derive(Debug, Clone)]
enum Corruption {
    Truncate(f64),
    Xor { at: f64, mask: u8 },
    Overwrite { at: f64, bytes: Vec<u8> },
}

fn corruption() -> impl Strategy<Value = Corruption> {
    prop_oneof![
        (0.0f64..1.0).prop_map(Corruption::Truncate),
        (0.0f64..1.0, 1u8..=255).prop_map(|(at, mask)| Corruption::Xor { at, mask }),
        (0.0f64..1.0, prop::collection::vec(any::<u8>(), 1..16))
            .prop_map(|(at, bytes)| Corruption::Overwrite { at, bytes }),
    ]
}

fn apply(path: &Path, c: &Corruption) -> bool {
    let mut b = std::fs::read(path).unwrap();
    let orig = b.clone();
    let pos = |at: f64, len: usize| ((at * len as f64) as usize).min(len.saturating_sub(1));
    match c {
        Corruption::Truncate(f) => b.truncate((*f * orig.len() as f64) as usize),
        Corruption::Xor { at, mask } => {
            let k = pos(*at, b.len());
            b[k] ^= mask;
        }
        Corruption::Overwrite { at, bytes } => {
            let k = pos(*at, b.len());
            for (i, x) in bytes.iter().enumerate() {
                if k + i < b.len() {
                    b[k + i] = *x;
                }
            }
        }
    }
    std::fs::write(path, &b).unwrap();
    b != orig
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 192, failure_persistence: None, ..ProptestConfig::default() })]

    /// Any corruption of any file: open/read never panics, and validate fails, naming the file,
    /// unless the bytes did not change the file's meaning (e.g. JSON whitespace).
    #[test]
    fn corrupting_any_file_is_an_error_never_a_panic(file_pick in 0usize..64, c in corruption(), foreign in any::<bool>()) {
        let (_t, root) = copy(foreign);
        let all = files(&root);
        let rel = all[file_pick % all.len()].clone();
        let path = root.join(&rel);
        let original = std::fs::read(&path).unwrap();
        let changed = apply(&path, &c);
        // Reading everything must not panic (errors are fine).
        let read = std::panic::catch_unwind(|| {
            if let Ok(ds) = Dataset::open(&root) {
                let mut r = ds.reader();
                for i in 0..ds.len() {
                    let _ = r.record(i);
                }
                let _ = ds.read_episode(0);
            }
        });
        prop_assert!(read.is_ok(), "panic reading {} after {:?}", rel, c);
        let v = std::panic::catch_unwind(|| validate(&root));
        prop_assert!(v.is_ok(), "validate panicked on {} after {:?}", rel, c);
        let Ok(result) = v else { unreachable!() };
        if !changed {
            return Ok(());
        }
        match result {
            Err(e) => {
                let s = e.to_string();
                let names_file = s.contains(&rel) || s.contains(root.to_str().unwrap());
                prop_assert!(names_file, "error does not name {}: {}", rel, s);
            }
            Ok(_) => {
                // Only acceptable if the content is unchanged in meaning, or if the file has no
                // checksum (foreign datasets) and the change is in values gcda cannot know.
                let now = std::fs::read(&path).unwrap();
                let same_json = rel.ends_with(".json")
                    && serde_json::from_slice::<serde_json::Value>(&now).ok()
                        == serde_json::from_slice::<serde_json::Value>(&original).ok();
                prop_assert!(same_json || foreign, "corrupted {} ({:?}) passed validation", rel, c);
            }
        }
    }
}

/// Found by the proptest below (one case in ~10^4): a flipped bit in the footer made a column
/// chunk's offset negative, and parquet's `byte_range` panics on that instead of erroring.
#[test]
fn a_negative_column_offset_in_the_footer_is_an_error() {
    for foreign in [true, false] {
        let (_t, root) = copy(foreign);
        let path = root.join(data0());
        assert!(apply(
            &path,
            &Corruption::Xor {
                at: 0.8450162545202573,
                mask: 129
            }
        ));
        let opened = std::panic::catch_unwind(|| Dataset::open(&root).map(|_| ()));
        let Ok(opened) = opened else {
            panic!("open panicked")
        };
        let e = opened.unwrap_err().to_string();
        assert!(e.contains(data0()), "{e}");
    }
}

/// Found by the proptest (one case in ~10^4): one flipped bit renamed `self_sha256` to an
/// unknown key, and the self check was skipped.
#[test]
fn a_damaged_self_checksum_key_is_an_error() {
    let (_t, root) = copy(false);
    let path = root.join(col::GCDA_META_PATH);
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, text.replace("\"self_sha256\"", "\"self_sha356\"")).unwrap();
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(e.contains("gcda.json") && e.contains("self_sha256"), "{e}");
}

/// One byte of a data page header changed (offset 5995 of the fixture's first data file,
/// 0x03 -> 0xC9; the proptest reaches such a case about once in 10^5) makes parquet 60's
/// `skip_records` loop forever when a read skips rows, which is why the reader never skips rows.
/// Reading must end (in an error or not) and validation must fail.
#[test]
fn a_corrupt_page_header_ends_in_an_error_not_a_hang() {
    let (t, root) = copy(false);
    let path = root.join(data0());
    let mut b = std::fs::read(&path).unwrap();
    assert_eq!(
        b[5995], 0x03,
        "the fixture's bytes changed: find a page-header byte again"
    );
    b[5995] = 0xC9;
    std::fs::write(&path, &b).unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let r = root.clone();
    std::thread::spawn(move || {
        if let Ok(ds) = Dataset::open(&r) {
            let mut reader = ds.reader();
            for i in (0..ds.len()).rev() {
                let _ = reader.record(i);
            }
        }
        let _ = tx.send(());
    });
    rx.recv_timeout(std::time::Duration::from_secs(120))
        .expect("reading the corrupt dataset did not end within 120 s");
    let e = validate(&root).unwrap_err().to_string();
    assert!(e.contains(data0()), "{e}");
    drop(t);
}

/// `path`'s float vector column `name` with `f` applied to its flat values.
fn rewrite_floats(path: &Path, name: &str, f: impl FnOnce(&mut Vec<f32>)) {
    rewrite_parquet(path, |b| {
        let a = b
            .column_by_name(name)
            .unwrap()
            .as_any()
            .downcast_ref::<FixedSizeListArray>()
            .unwrap()
            .clone();
        let vals = a.values().as_any().downcast_ref::<Float32Array>().unwrap();
        let mut v: Vec<f32> = vals.values().to_vec();
        f(&mut v);
        let (field, dim) = match a.data_type() {
            arrow_schema::DataType::FixedSizeList(f, d) => (f.clone(), *d),
            _ => unreachable!(),
        };
        let na = FixedSizeListArray::try_new(field, dim, Arc::new(Float32Array::from(v)), None).unwrap();
        replace_column(b, name, Arc::new(na))
    });
}

/// Finite values that cannot be what they claim are refused by every typed reader: a gaze
/// outside the raw image, a state off the unit circle, a gripper beyond closed.
#[test]
fn values_out_of_their_range_are_named() {
    type Edit = fn(&mut Vec<f32>);
    let cases: [(&str, Edit, &str); 3] = [
        (col::GAZE, |v| v[4 * 2] = 1e9, "outside the"),
        (col::STATE, |v| v[20 * 2 + 3] = 5.0, "cosine/sine pair"),
        (col::STATE, |v| v[20 * 2 + 9] = 3.0, "gripper 3 outside [0, 1]"),
    ];
    for (name, edit, want) in cases {
        // Data files are covered by checksums only in `validate`: `read_episode` meets the value.
        let (_t, root) = copy(false);
        rewrite_floats(&root.join(data0()), name, edit);
        let ds = Dataset::open(&root).unwrap();
        let e = ds.read_episode(0).unwrap_err();
        assert!(matches!(e, DataError::Value { index: 2, .. }), "{name}: {e:?}");
        let s = e.to_string();
        assert!(s.contains(name) && s.contains(want), "{s}");
    }
}

/// A format version this gcda does not read, a split beyond the episodes and stats that do not
/// fit their feature are refused naming the file and field.
#[test]
fn metadata_out_of_range_is_named() {
    // format_version 99, with the self checksum recomputed (as a newer writer would leave it).
    let (_t, root) = copy(false);
    let path = root.join(col::GCDA_META_PATH);
    let mut meta: gcda_data::GcdaMeta = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    meta.format_version = 99;
    meta.self_sha256 = None;
    meta.self_sha256 = Some(meta.content_sha256(&path).unwrap());
    std::fs::write(&path, serde_json::to_vec_pretty(&meta).unwrap()).unwrap();
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(e.contains("format_version") && e.contains("99"), "{e}");

    let edit_json = |root: &Path, rel: &str, f: &dyn Fn(&mut serde_json::Value)| {
        let p = root.join(rel);
        let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
        f(&mut v);
        std::fs::write(&p, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
    };
    let (_t, root) = copy(true);
    edit_json(&root, col::INFO_PATH, &|v| v["splits"]["train"] = "0:99".into());
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(e.contains("splits") && e.contains("0:99"), "{e}");

    let (_t, root) = copy(true);
    edit_json(&root, col::STATS_PATH, &|v| {
        v[col::STATE]["mean"] = serde_json::json!([0.0, 0.0, 0.0]);
    });
    let e = err_of(&root);
    assert!(
        e.contains(col::STATE) && e.contains("'mean' has 3 entries"),
        "{e}"
    );

    let (_t, root) = copy(true);
    edit_json(&root, col::STATS_PATH, &|v| {
        v[col::ACTION]["std"][0] = (-1.0).into()
    });
    let e = err_of(&root);
    assert!(e.contains(col::ACTION) && e.contains("at least 0"), "{e}");
}
