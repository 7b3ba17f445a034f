//! `meta/info.json` (LeRobot), `meta/gcda.json` (GC-DA) and the feature specs.

use crate::columns;
use crate::digest::sha256_hex;
use crate::error::{DataError, Result};
use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::path::Path;

/// The `dtype` of a feature, as LeRobot spells it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Dtype {
    /// `float32`.
    Float32,
    /// `float64`.
    Float64,
    /// `int64`.
    Int64,
    /// `int32`.
    Int32,
    /// `bool`.
    Bool,
    /// `string`.
    String,
    /// `image`: PNG/JPEG bytes in a `struct<bytes, path>` column.
    Image,
    /// `video`: stored in mp4 files (not readable by gcda; the dataset still opens).
    Video,
    /// Anything else (kept verbatim).
    Other(String),
}

impl Dtype {
    /// Parses LeRobot's spelling.
    pub fn parse(s: &str) -> Self {
        match s {
            "float32" => Dtype::Float32,
            "float64" => Dtype::Float64,
            "int64" => Dtype::Int64,
            "int32" => Dtype::Int32,
            "bool" => Dtype::Bool,
            "string" => Dtype::String,
            "image" => Dtype::Image,
            "video" => Dtype::Video,
            other => Dtype::Other(other.to_string()),
        }
    }

    /// LeRobot's spelling.
    pub fn as_str(&self) -> &str {
        match self {
            Dtype::Float32 => "float32",
            Dtype::Float64 => "float64",
            Dtype::Int64 => "int64",
            Dtype::Int32 => "int32",
            Dtype::Bool => "bool",
            Dtype::String => "string",
            Dtype::Image => "image",
            Dtype::Video => "video",
            Dtype::Other(s) => s,
        }
    }
}

impl Serialize for Dtype {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for Dtype {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        Ok(Dtype::parse(&String::deserialize(d)?))
    }
}

/// One entry of `info.json`'s `features`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureSpec {
    /// The dtype.
    pub dtype: Dtype,
    /// The shape (`[H, W, 3]` for images, `[n]` for vectors, `[1]` for scalars).
    pub shape: Vec<usize>,
    /// Names of the entries: a list, null, or (in some hub datasets) a dict of lists.
    #[serde(default)]
    pub names: serde_json::Value,
    /// Extra keys (e.g. `info` of video features), kept verbatim.
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

impl FeatureSpec {
    /// A float32 vector with names.
    pub fn vector(len: usize, names: Vec<String>) -> Self {
        Self {
            dtype: Dtype::Float32,
            shape: vec![len],
            names: names.into(),
            extra: Default::default(),
        }
    }

    /// An int64 scalar (`shape [1]`, names null).
    pub fn int64() -> Self {
        Self {
            dtype: Dtype::Int64,
            shape: vec![1],
            names: serde_json::Value::Null,
            extra: Default::default(),
        }
    }

    /// A float32 scalar.
    pub fn float32() -> Self {
        Self {
            dtype: Dtype::Float32,
            shape: vec![1],
            names: serde_json::Value::Null,
            extra: Default::default(),
        }
    }

    /// An RGB image of `width x height` (shape `[height, width, 3]`).
    pub fn image(width: u32, height: u32) -> Self {
        Self {
            dtype: Dtype::Image,
            shape: vec![height as usize, width as usize, 3],
            names: serde_json::json!(["height", "width", "channels"]),
            extra: Default::default(),
        }
    }

    /// Number of scalar entries of one value (product of the shape).
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }

    /// `(width, height)` of an image feature (shape `[H, W, C]`), or `None`.
    pub fn image_size(&self) -> Option<(u32, u32)> {
        match (&self.dtype, self.shape.as_slice()) {
            (Dtype::Image | Dtype::Video, [h, w, _c]) => Some((*w as u32, *h as u32)),
            _ => None,
        }
    }

    /// The names as a flat list of strings, when they are one.
    pub fn names_list(&self) -> Option<Vec<String>> {
        self.names
            .as_array()
            .and_then(|a| a.iter().map(|v| v.as_str().map(str::to_string)).collect())
    }
}

/// The ordered `features` map of `info.json` (order is kept: LeRobot's column order).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Features(pub Vec<(String, FeatureSpec)>);

impl Features {
    /// Looks a feature up by name.
    pub fn get(&self, name: &str) -> Option<&FeatureSpec> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, f)| f)
    }

    /// Whether `name` is a feature.
    pub fn contains(&self, name: &str) -> bool {
        self.get(name).is_some()
    }

    /// Feature names in order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.0.iter().map(|(n, _)| n.as_str())
    }

    /// Iterates `(name, spec)`.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &FeatureSpec)> {
        self.0.iter().map(|(n, f)| (n.as_str(), f))
    }

    /// Adds or replaces a feature.
    pub fn insert(&mut self, name: impl Into<String>, spec: FeatureSpec) {
        let name = name.into();
        match self.0.iter_mut().find(|(n, _)| *n == name) {
            Some(slot) => slot.1 = spec,
            None => self.0.push((name, spec)),
        }
    }

    /// The features stored in the data parquet files (everything but videos).
    pub fn data_columns(&self) -> impl Iterator<Item = (&str, &FeatureSpec)> {
        self.iter().filter(|(_, f)| f.dtype != Dtype::Video)
    }
}

impl Serialize for Features {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

impl<'de> Deserialize<'de> for Features {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Features;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a map of feature name to {dtype, shape, names}")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut a: A) -> std::result::Result<Features, A::Error> {
                let mut out = Vec::new();
                while let Some((k, v)) = a.next_entry::<String, FeatureSpec>()? {
                    out.push((k, v));
                }
                Ok(Features(out))
            }
        }
        d.deserialize_map(V)
    }
}

/// `meta/info.json` of a LeRobot v3.0 dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Info {
    /// Must be `"v3.0"`.
    pub codebase_version: String,
    /// Robot type (must be present; may be null).
    pub robot_type: Option<String>,
    /// Number of episodes.
    pub total_episodes: u64,
    /// Number of frames (`len(dataset)` in LeRobot).
    pub total_frames: u64,
    /// Number of tasks.
    pub total_tasks: u64,
    /// Files per chunk directory.
    pub chunks_size: u64,
    /// Target size of one data file, MB.
    #[serde(default = "default_data_mb")]
    pub data_files_size_in_mb: u64,
    /// Target size of one video file, MB.
    #[serde(default = "default_video_mb")]
    pub video_files_size_in_mb: u64,
    /// Frames per second.
    pub fps: u32,
    /// Splits, e.g. `{"train": "0:3"}`.
    #[serde(default)]
    pub splits: serde_json::Map<String, serde_json::Value>,
    /// Data path template.
    pub data_path: String,
    /// Video path template (null without videos).
    #[serde(default)]
    pub video_path: Option<String>,
    /// The features, in column order.
    pub features: Features,
    /// Unknown keys, kept verbatim.
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

fn is_zero(v: &u32) -> bool {
    *v == 0
}

fn default_data_mb() -> u64 {
    100
}
fn default_video_mb() -> u64 {
    200
}

/// What `observation.images.{left,right}` hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImageKind {
    /// The global (downscaled) image per eye.
    Global,
    /// The raw camera image per eye.
    Raw,
}

/// The GC-DA format version written into `meta/gcda.json`.
pub const GCDA_FORMAT_VERSION: u32 = 1;

/// `meta/gcda.json`: dataset-wide GC-DA metadata LeRobot has no place for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GcdaMeta {
    /// Version of this file's layout ([`GCDA_FORMAT_VERSION`]).
    pub format_version: u32,
    /// What the `left`/`right` image columns hold.
    pub image_kind: ImageKind,
    /// The vision preset the data was recorded with (`paper`, `sim`), if known.
    pub preset: Option<String>,
    /// Raw camera resolution `[width, height]` the gaze is expressed in, if known.
    pub raw_size: Option<[u32; 2]>,
    /// Fovea crop `[width, height]` the networks see, when the fovea columns exist.
    pub fovea_size: Option<[u32; 2]>,
    /// Raw pixels recorded around the fovea crop on every side: the fovea columns hold
    /// `(width + 2 margin) x (height + 2 margin)` windows centred where the crop is, so a trainer
    /// can move the crop by up to `margin` (the predicted gaze at run time is never where the
    /// operator looked). 0 (absent in the file): the columns hold the crop itself.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub fovea_margin: u32,
    /// How the episodes were made: the producer and the settings that shape its scenes (`gcda
    /// sim collect`'s backdrop, object, distractors, ...; `gcda run --record`'s rollouts). An
    /// append must bring the same, so one dataset never mixes two scene distributions or
    /// demonstrations with rollouts. Empty (absent in the file): not recorded, not checked.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub collection: std::collections::BTreeMap<String, String>,
    /// Episodes per data file the writer uses (one flush = one data file).
    pub episodes_per_file: usize,
    /// Frames per parquet row group (random access decodes one row group).
    pub rows_per_group: usize,
    /// The crate version that last wrote the dataset.
    pub writer: String,
    /// SHA-256 (hex) of every other file of the dataset, by path relative to the root.
    /// [`crate::Dataset::open`] checks the metadata files, [`crate::validate()`] all of them.
    #[serde(default)]
    pub checksums: std::collections::BTreeMap<String, String>,
    /// SHA-256 of this file's content with this field null (compact JSON): detects corruption of
    /// `gcda.json` itself.
    #[serde(default)]
    pub self_sha256: Option<String>,
    /// Unknown keys, kept verbatim.
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

pub(crate) fn read_json<T: for<'de> Deserialize<'de>>(path: &Path, what: &str) -> Result<T> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(DataError::missing(path, what)),
        Err(e) => return Err(DataError::io(path, "read", e)),
    };
    serde_json::from_slice(&bytes).map_err(|e| DataError::json(path, e))
}

pub(crate) fn to_json_bytes<T: Serialize>(path: &Path, v: &T) -> Result<Vec<u8>> {
    let mut out = serde_json::to_vec_pretty(v).map_err(|e| DataError::json(path, e))?;
    out.push(b'\n');
    Ok(out)
}

impl Info {
    /// Reads `meta/info.json` under `root`.
    pub fn load(root: &Path) -> Result<Self> {
        read_json(&root.join(columns::INFO_PATH), "LeRobot info.json")
    }
}

impl GcdaMeta {
    /// Reads `meta/gcda.json` under `root`; `Ok(None)` when the file does not exist (a foreign
    /// LeRobot dataset).
    pub fn load(root: &Path) -> Result<Option<Self>> {
        let path = root.join(columns::GCDA_META_PATH);
        if !path.exists() {
            return Ok(None);
        }
        let me: Self = read_json(&path, "GC-DA metadata")?;
        // Every gcda writer records the self checksum: a missing one means a damaged key (a
        // flipped bit turned `self_sha256` into an unknown key, found by the corruption proptest).
        let Some(want) = &me.self_sha256 else {
            return Err(DataError::json(
                &path,
                "field 'self_sha256' is missing (every gcda writer records it: the file was corrupted or edited)",
            ));
        };
        if me.content_sha256(&path)? != *want {
            return Err(DataError::json(
                &path,
                "self_sha256 does not match the content (file corrupted or edited)",
            ));
        }
        if me.format_version != GCDA_FORMAT_VERSION {
            return Err(DataError::json(
                &path,
                format!(
                    "field 'format_version' is {}, this gcda reads version {GCDA_FORMAT_VERSION} (a newer gcda wrote it, or the file was edited)",
                    me.format_version
                ),
            ));
        }
        if let Some([w, h]) = me.raw_size
            && (w == 0 || h == 0 || w > 16_384 || h > 16_384)
        {
            return Err(DataError::json(
                &path,
                format!(
                    "field 'raw_size' is {w}x{h} (expected a camera resolution of 1 to 16384 px per side)"
                ),
            ));
        }
        Ok(Some(me))
    }

    /// SHA-256 of the compact JSON of `self` with `self_sha256` null.
    pub fn content_sha256(&self, path: &Path) -> Result<String> {
        let mut c = self.clone();
        c.self_sha256 = None;
        let bytes = serde_json::to_vec(&c).map_err(|e| DataError::json(path, e))?;
        Ok(sha256_hex(&bytes))
    }
}
