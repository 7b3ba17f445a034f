//! Parquet/Arrow plumbing: the data-file schema of a feature set, writing batches with the right
//! properties, reading small tables, and typed column access with file/field-named errors.

use crate::digest::hex;
use crate::error::{DataError, Result, guard};
use crate::meta::{Dtype, FeatureSpec, Features};
use arrow_array::builder::{BinaryBuilder, StringBuilder};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, Int32Type, Int64Type};
use arrow_array::{
    Array, ArrayRef, FixedSizeListArray, Float32Array, Int64Array, ListArray, RecordBatch, StringArray,
    StructArray,
};
use arrow_buffer::OffsetBuffer;
use arrow_schema::{DataType, Field, Fields, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::schema::types::ColumnPath;
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

/// Child field of list columns (the name pyarrow gives parquet list elements).
pub(crate) fn element_field(dt: DataType) -> Arc<Field> {
    Arc::new(Field::new("element", dt, true))
}

pub(crate) fn image_fields() -> Fields {
    Fields::from(vec![
        Field::new("bytes", DataType::Binary, true),
        Field::new("path", DataType::Utf8, true),
    ])
}

/// The Arrow type a feature is written with (LeRobot/HF `datasets` conventions: shape `[1]` is a
/// scalar `Value`, shape `[n]` a fixed-length `List`).
pub(crate) fn arrow_type(f: &FeatureSpec) -> DataType {
    let scalar = match f.dtype {
        Dtype::Float32 => DataType::Float32,
        Dtype::Float64 => DataType::Float64,
        Dtype::Int64 => DataType::Int64,
        Dtype::Int32 => DataType::Int32,
        Dtype::Bool => DataType::Boolean,
        Dtype::String => DataType::Utf8,
        Dtype::Image => return DataType::Struct(image_fields()),
        Dtype::Video | Dtype::Other(_) => DataType::Null,
    };
    if f.shape == [1] {
        scalar
    } else {
        DataType::FixedSizeList(element_field(scalar), f.numel() as i32)
    }
}

fn hf_feature(f: &FeatureSpec) -> serde_json::Value {
    use serde_json::json;
    if f.dtype == Dtype::Image {
        return json!({"_type": "Image"});
    }
    let v = json!({"_type": "Value", "dtype": f.dtype.as_str()});
    if f.shape == [1] {
        v
    } else {
        json!({"_type": "List", "feature": v, "length": f.numel()})
    }
}

/// The data-file schema of `features` (videos excluded), with the `huggingface` metadata that
/// LeRobot's own writer embeds.
pub(crate) fn data_schema(features: &Features) -> SchemaRef {
    let fields: Vec<Field> = features
        .data_columns()
        .map(|(n, f)| Field::new(n, arrow_type(f), true))
        .collect();
    let mut hf = serde_json::Map::new();
    for (n, f) in features.data_columns() {
        hf.insert(n.to_string(), hf_feature(f));
    }
    let meta = serde_json::json!({"info": {"features": hf}}).to_string();
    Arc::new(Schema::new_with_metadata(
        fields,
        HashMap::from([("huggingface".to_string(), meta)]),
    ))
}

/// Values of one data column for a batch of frames, before conversion to Arrow.
pub(crate) enum ColumnData {
    F32Scalar(Vec<f32>),
    I64Scalar(Vec<i64>),
    F32Vec { dim: usize, data: Vec<f32> },
    Image { bytes: Vec<Vec<u8>>, paths: Vec<String> },
}

pub(crate) fn column_array(col: ColumnData) -> Result<ArrayRef> {
    let err = |e: arrow_schema::ArrowError| DataError::OutOfRange {
        what: "arrow column".into(),
        detail: e.to_string(),
    };
    Ok(match col {
        ColumnData::F32Scalar(v) => Arc::new(Float32Array::from(v)),
        ColumnData::I64Scalar(v) => Arc::new(Int64Array::from(v)),
        ColumnData::F32Vec { dim, data } => Arc::new(
            FixedSizeListArray::try_new(
                element_field(DataType::Float32),
                dim as i32,
                Arc::new(Float32Array::from(data)),
                None,
            )
            .map_err(err)?,
        ),
        ColumnData::Image { bytes, paths } => {
            let total: usize = bytes.iter().map(|b| b.len()).sum();
            let mut bb = BinaryBuilder::with_capacity(bytes.len(), total);
            for b in &bytes {
                bb.append_value(b);
            }
            let mut pb = StringBuilder::new();
            for p in &paths {
                pb.append_value(p);
            }
            Arc::new(
                StructArray::try_new(
                    image_fields(),
                    vec![Arc::new(bb.finish()), Arc::new(pb.finish())],
                    None,
                )
                .map_err(err)?,
            )
        }
    })
}

/// Writer properties for data files: row groups of `rows_per_group`, snappy for numeric columns,
/// no compression/dictionary/statistics for PNG bytes (already compressed; saves decode time),
/// one PNG per data page (the offset index then lets a single-row read skip the other images).
pub(crate) fn data_props(features: &Features, rows_per_group: usize) -> WriterProperties {
    let mut b = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_max_row_group_row_count(Some(rows_per_group.max(1)))
        // Mini-batches of one row so the page row limit below is exact.
        .set_write_batch_size(1)
        .set_created_by(format!("gcda_data {}", env!("CARGO_PKG_VERSION")));
    for (n, f) in features.data_columns() {
        if f.dtype == Dtype::Image {
            let p = ColumnPath::new(vec![n.to_string(), "bytes".to_string()]);
            b = b
                .set_column_compression(p.clone(), Compression::UNCOMPRESSED)
                .set_column_dictionary_enabled(p.clone(), false)
                // One image per page: with the offset index, a random read fetches only its page.
                .set_column_data_page_row_count_limit(p.clone(), 1)
                .set_column_statistics_enabled(p, EnabledStatistics::None);
        }
    }
    b.build()
}

/// A writer that hashes (SHA-256) what passes through it.
pub(crate) struct HashingWriter<W> {
    pub(crate) inner: W,
    pub(crate) hasher: sha2::Sha256,
}

impl<W: std::io::Write> std::io::Write for HashingWriter<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        use sha2::Digest;
        let n = self.inner.write(buf)?;
        self.hasher.update(&buf[..n]);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// Writes batches to `path` (a new file), fsyncs it, and returns its SHA-256 (hex).
pub(crate) fn write_batches(
    path: &Path,
    schema: SchemaRef,
    batches: &[RecordBatch],
    props: WriterProperties,
) -> Result<String> {
    use sha2::Digest;
    let file = std::fs::File::create(path).map_err(|e| DataError::io(path, "create", e))?;
    let hw = HashingWriter {
        inner: std::io::BufWriter::with_capacity(1 << 20, file),
        hasher: sha2::Sha256::new(),
    };
    let mut w = ArrowWriter::try_new(hw, schema, Some(props)).map_err(|e| DataError::parquet(path, e))?;
    for b in batches {
        w.write(b).map_err(|e| DataError::parquet(path, e))?;
    }
    let hw = w.into_inner().map_err(|e| DataError::parquet(path, e))?;
    let file = hw
        .inner
        .into_inner()
        .map_err(|e| DataError::io(path, "write", e.into_error()))?;
    file.sync_all().map_err(|e| DataError::io(path, "fsync", e))?;
    Ok(hex(&hw.hasher.finalize()))
}

/// Reads a whole (small) parquet file.
pub(crate) fn read_table(path: &Path, what: &str) -> Result<Vec<RecordBatch>> {
    let file = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(DataError::missing(path, what)),
        Err(e) => return Err(DataError::io(path, "open", e)),
    };
    guard(path, "read table", || {
        let reader = ParquetRecordBatchReaderBuilder::try_new(file)
            .and_then(|b| b.build())
            .map_err(|e| DataError::parquet(path, e))?;
        reader
            .map(|b| b.map_err(|e| DataError::parquet(path, e)))
            .collect()
    })
}

/// A column of a batch by name, or a schema error.
pub(crate) fn column<'a>(batch: &'a RecordBatch, name: &str, path: &Path) -> Result<&'a ArrayRef> {
    batch
        .column_by_name(name)
        .ok_or_else(|| DataError::schema(path, name, "column is missing"))
}

fn no_nulls(a: &dyn Array, name: &str, path: &Path) -> Result<()> {
    if a.null_count() > 0 {
        return Err(DataError::schema(
            path,
            name,
            format!("{} null value(s)", a.null_count()),
        ));
    }
    Ok(())
}

/// An integer column as i64 (int64/int32/uint32 accepted).
pub(crate) fn i64_column(batch: &RecordBatch, name: &str, path: &Path) -> Result<Vec<i64>> {
    let a = column(batch, name, path)?;
    no_nulls(a.as_ref(), name, path)?;
    match a.data_type() {
        DataType::Int64 => Ok(a.as_primitive::<Int64Type>().values().to_vec()),
        DataType::Int32 => Ok(a
            .as_primitive::<Int32Type>()
            .values()
            .iter()
            .map(|&v| v as i64)
            .collect()),
        DataType::UInt32 => Ok(a
            .as_primitive::<arrow_array::types::UInt32Type>()
            .values()
            .iter()
            .map(|&v| v as i64)
            .collect()),
        dt => Err(DataError::schema(
            path,
            name,
            format!("expected an integer column, found {dt}"),
        )),
    }
}

/// An optional nullable integer column.
pub(crate) fn opt_i64_column(
    batch: &RecordBatch,
    name: &str,
    path: &Path,
) -> Result<Option<Vec<Option<i64>>>> {
    let Some(a) = batch.column_by_name(name) else {
        return Ok(None);
    };
    match a.data_type() {
        DataType::Int64 => Ok(Some(a.as_primitive::<Int64Type>().iter().collect())),
        DataType::Int32 => Ok(Some(
            a.as_primitive::<Int32Type>()
                .iter()
                .map(|v| v.map(i64::from))
                .collect(),
        )),
        DataType::UInt64 => Ok(Some(
            a.as_primitive::<arrow_array::types::UInt64Type>()
                .iter()
                .map(|v| v.map(|x| x as i64))
                .collect(),
        )),
        DataType::Null => Ok(Some(vec![None; a.len()])),
        dt => Err(DataError::schema(
            path,
            name,
            format!("expected an integer column, found {dt}"),
        )),
    }
}

/// A string column (utf8 or large utf8).
pub(crate) fn str_column(batch: &RecordBatch, name: &str, path: &Path) -> Result<Vec<String>> {
    let a = column(batch, name, path)?;
    no_nulls(a.as_ref(), name, path)?;
    str_values(a.as_ref(), name, path)
}

fn str_values(a: &dyn Array, name: &str, path: &Path) -> Result<Vec<String>> {
    match a.data_type() {
        DataType::Utf8 => Ok(a
            .as_string::<i32>()
            .iter()
            .map(|s| s.unwrap_or_default().to_string())
            .collect()),
        DataType::LargeUtf8 => Ok(a
            .as_string::<i64>()
            .iter()
            .map(|s| s.unwrap_or_default().to_string())
            .collect()),
        DataType::Utf8View => Ok(a
            .as_string_view()
            .iter()
            .map(|s| s.unwrap_or_default().to_string())
            .collect()),
        dt => Err(DataError::schema(
            path,
            name,
            format!("expected a string column, found {dt}"),
        )),
    }
}

/// An optional string column.
pub(crate) fn opt_str_column(batch: &RecordBatch, name: &str, path: &Path) -> Result<Option<Vec<String>>> {
    match batch.column_by_name(name) {
        None => Ok(None),
        Some(a) => str_values(a.as_ref(), name, path).map(Some),
    }
}

/// A `list<string>` column (episodes' `tasks`).
pub(crate) fn list_str_column(batch: &RecordBatch, name: &str, path: &Path) -> Result<Vec<Vec<String>>> {
    let a = column(batch, name, path)?;
    no_nulls(a.as_ref(), name, path)?;
    let mut out = Vec::with_capacity(a.len());
    match a.data_type() {
        DataType::List(_) => {
            let l = a.as_list::<i32>();
            for i in 0..l.len() {
                out.push(str_values(l.value(i).as_ref(), name, path)?);
            }
        }
        DataType::LargeList(_) => {
            let l = a.as_list::<i64>();
            for i in 0..l.len() {
                out.push(str_values(l.value(i).as_ref(), name, path)?);
            }
        }
        dt => {
            return Err(DataError::schema(
                path,
                name,
                format!("expected list<string>, found {dt}"),
            ));
        }
    }
    Ok(out)
}

/// A `list<string>` array with one list per row.
pub(crate) fn list_str_array(rows: &[Vec<String>]) -> ArrayRef {
    let mut values = StringBuilder::new();
    let mut lens = Vec::with_capacity(rows.len());
    for r in rows {
        for s in r {
            values.append_value(s);
        }
        lens.push(r.len());
    }
    Arc::new(ListArray::new(
        element_field(DataType::Utf8),
        OffsetBuffer::from_lengths(lens),
        Arc::new(values.finish()),
        None,
    ))
}

/// A string array.
pub(crate) fn str_array(rows: &[String]) -> ArrayRef {
    Arc::new(StringArray::from_iter_values(rows))
}

/// Whether an Arrow type can hold a feature (what gcda's reader accepts; LeRobot's loader is
/// at least as lenient for these: lists instead of fixed lists, float64, int32).
pub(crate) fn check_type(f: &FeatureSpec, dt: &DataType) -> std::result::Result<(), String> {
    let float = |d: &DataType| matches!(d, DataType::Float32 | DataType::Float64);
    let int = |d: &DataType| {
        matches!(
            d,
            DataType::Int64 | DataType::Int32 | DataType::UInt32 | DataType::Int16
        )
    };
    let elem_ok = |d: &DataType| match f.dtype {
        Dtype::Float32 | Dtype::Float64 => float(d),
        Dtype::Int64 | Dtype::Int32 => int(d),
        Dtype::Bool => matches!(d, DataType::Boolean),
        _ => false,
    };
    let ok = match (&f.dtype, dt) {
        (Dtype::Image, DataType::Struct(fs)) => fs.iter().any(|c| {
            c.name() == "bytes" && matches!(c.data_type(), DataType::Binary | DataType::LargeBinary)
        }),
        (Dtype::String, d) => matches!(d, DataType::Utf8 | DataType::LargeUtf8 | DataType::Utf8View),
        (_, DataType::FixedSizeList(c, n)) => elem_ok(c.data_type()) && *n as usize == f.numel(),
        (_, DataType::List(c) | DataType::LargeList(c)) => elem_ok(c.data_type()),
        (_, d) => f.numel() == 1 && elem_ok(d),
    };
    if ok {
        Ok(())
    } else {
        Err(format!(
            "column type {dt} cannot hold dtype {} shape {:?}",
            f.dtype.as_str(),
            f.shape
        ))
    }
}

/// Row `row` of a float column (scalar, fixed list or list; float32 or float64) as f64 values
/// (exact for float32).
pub(crate) fn row_floats(a: &dyn Array, row: usize) -> std::result::Result<Vec<f64>, String> {
    if a.is_null(row) {
        return Err("null value".into());
    }
    match a.data_type() {
        DataType::Float32 => Ok(vec![a.as_primitive::<Float32Type>().value(row) as f64]),
        DataType::Float64 => Ok(vec![a.as_primitive::<Float64Type>().value(row)]),
        DataType::FixedSizeList(_, n) => {
            let l = a.as_fixed_size_list();
            let n = *n as usize;
            let off = l.value_offset_at(row);
            slice_floats(l.values().as_ref(), off, n)
        }
        DataType::List(_) => {
            let l = a.as_list::<i32>();
            let (s, e) = (
                l.value_offsets()[row] as usize,
                l.value_offsets()[row + 1] as usize,
            );
            slice_floats(l.values().as_ref(), s, e.saturating_sub(s))
        }
        DataType::LargeList(_) => {
            let l = a.as_list::<i64>();
            let (s, e) = (
                l.value_offsets()[row] as usize,
                l.value_offsets()[row + 1] as usize,
            );
            slice_floats(l.values().as_ref(), s, e.saturating_sub(s))
        }
        dt => Err(format!("not a float column ({dt})")),
    }
}

fn slice_floats(v: &dyn Array, off: usize, n: usize) -> std::result::Result<Vec<f64>, String> {
    if off + n > v.len() {
        return Err("list offsets out of bounds".into());
    }
    if v.null_count() > 0 && (off..off + n).any(|i| v.is_null(i)) {
        return Err("null element".into());
    }
    match v.data_type() {
        DataType::Float32 => Ok(v.as_primitive::<Float32Type>().values()[off..off + n]
            .iter()
            .map(|&x| x as f64)
            .collect()),
        DataType::Float64 => Ok(v.as_primitive::<Float64Type>().values()[off..off + n].to_vec()),
        dt => Err(format!("list elements are {dt}, not floats")),
    }
}

/// Row `row` of an integer column as i64 values.
pub(crate) fn row_ints(a: &dyn Array, row: usize) -> std::result::Result<Vec<i64>, String> {
    if a.is_null(row) {
        return Err("null value".into());
    }
    let one = |v: &dyn Array, i: usize| -> std::result::Result<i64, String> {
        if v.is_null(i) {
            return Err("null element".into());
        }
        match v.data_type() {
            DataType::Int64 => Ok(v.as_primitive::<Int64Type>().value(i)),
            DataType::Int32 => Ok(v.as_primitive::<Int32Type>().value(i) as i64),
            DataType::Int16 => Ok(v.as_primitive::<arrow_array::types::Int16Type>().value(i) as i64),
            DataType::UInt32 => Ok(v.as_primitive::<arrow_array::types::UInt32Type>().value(i) as i64),
            DataType::Boolean => Ok(v.as_boolean().value(i) as i64),
            dt => Err(format!("not an integer column ({dt})")),
        }
    };
    match a.data_type() {
        DataType::FixedSizeList(_, n) => {
            let l = a.as_fixed_size_list();
            let off = l.value_offset_at(row);
            (off..off + *n as usize)
                .map(|i| one(l.values().as_ref(), i))
                .collect()
        }
        DataType::List(_) => {
            let l = a.as_list::<i32>();
            let (s, e) = (
                l.value_offsets()[row] as usize,
                l.value_offsets()[row + 1] as usize,
            );
            (s..e).map(|i| one(l.values().as_ref(), i)).collect()
        }
        _ => Ok(vec![one(a, row)?]),
    }
}

/// Row `row` of an image column: the PNG bytes.
pub(crate) fn row_image_bytes(a: &dyn Array, row: usize) -> std::result::Result<&[u8], String> {
    if a.is_null(row) {
        return Err("null image".into());
    }
    let s = a.as_struct_opt().ok_or("image column is not a struct")?;
    let b = s.column_by_name("bytes").ok_or("image struct has no 'bytes'")?;
    if b.is_null(row) {
        return Err("image has no embedded bytes (stored by path: not supported, embed the images)".into());
    }
    match b.data_type() {
        DataType::Binary => Ok(b.as_binary::<i32>().value(row)),
        DataType::LargeBinary => Ok(b.as_binary::<i64>().value(row)),
        dt => Err(format!("image bytes are {dt}, not binary")),
    }
}
