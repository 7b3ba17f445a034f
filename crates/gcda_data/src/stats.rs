//! `meta/stats.json` in LeRobot's format, and exact, mergeable accumulators to compute it.
//!
//! Per feature: `min`, `max`, `mean`, `std` (population, like `np.std`) with the feature's shape
//! (`[3, 1, 1]` per channel for images, values in `[0, 1]` as LeRobot normalises pixels), and
//! `count` (frames). LeRobot 0.4.4 also writes quantiles (`q01`..`q99`); they are optional for
//! its loader and gcda does not compute them (normalisation uses mean/std or min/max). Accumulators
//! merge exactly (Chan et al.), so appending episodes updates the stats without rescanning old
//! frames.

use crate::error::{DataError, Result};
use crate::meta::{Dtype, Features};
use crate::record::{Record, Value};
use gcda_types::RgbImage;
use serde_json::{Value as Json, json};
use std::collections::BTreeMap;
use std::path::Path;

/// How a feature's stats are laid out in JSON.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StatKind {
    /// Float values, shape `[n]`.
    Float,
    /// Integer values: min/max written as integers.
    Int,
    /// Image: per channel, shape `[3, 1, 1]`, values in `[0, 1]`.
    Image,
}

/// The stats of one feature.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureStats {
    /// JSON layout.
    pub kind: StatKind,
    /// Per-entry minimum.
    pub min: Vec<f64>,
    /// Per-entry maximum.
    pub max: Vec<f64>,
    /// Per-entry mean.
    pub mean: Vec<f64>,
    /// Per-entry population standard deviation.
    pub std: Vec<f64>,
    /// Number of frames.
    pub count: u64,
}

/// Stats of every feature, by name (the content of `meta/stats.json`).
pub type Stats = BTreeMap<String, FeatureStats>;

#[derive(Debug, Clone, Copy)]
struct Moments {
    n: f64,
    mean: f64,
    m2: f64,
    min: f64,
    max: f64,
}

impl Moments {
    const EMPTY: Moments = Moments {
        n: 0.0,
        mean: 0.0,
        m2: 0.0,
        min: f64::INFINITY,
        max: f64::NEG_INFINITY,
    };

    fn push(&mut self, x: f64) {
        self.n += 1.0;
        let d = x - self.mean;
        self.mean += d / self.n;
        self.m2 += d * (x - self.mean);
        self.min = self.min.min(x);
        self.max = self.max.max(x);
    }

    fn merge(&mut self, o: &Moments) {
        if o.n == 0.0 {
            return;
        }
        if self.n == 0.0 {
            *self = *o;
            return;
        }
        let n = self.n + o.n;
        let d = o.mean - self.mean;
        self.mean += d * o.n / n;
        self.m2 += o.m2 + d * d * self.n * o.n / n;
        self.n = n;
        self.min = self.min.min(o.min);
        self.max = self.max.max(o.max);
    }
}

/// A mergeable accumulator of one feature's stats.
#[derive(Debug, Clone)]
pub struct FeatureAcc {
    kind: StatKind,
    entries: Vec<Moments>,
    frames: u64,
}

impl FeatureAcc {
    /// An empty accumulator for `len` entries (3 for images).
    pub fn new(kind: StatKind, len: usize) -> Self {
        Self {
            kind,
            entries: vec![Moments::EMPTY; len],
            frames: 0,
        }
    }

    /// Adds one frame's vector.
    pub fn push_values(&mut self, xs: &[f64]) {
        self.frames += 1;
        for (m, &x) in self.entries.iter_mut().zip(xs) {
            m.push(x);
        }
    }

    /// Adds one frame's image (pixels scaled to `[0, 1]`).
    pub fn push_image(&mut self, img: &RgbImage) {
        self.frames += 1;
        let mut sum = [0u64; 3];
        let mut sq = [0u64; 3];
        let mut lo = [255u8; 3];
        let mut hi = [0u8; 3];
        for px in img.data.chunks_exact(3) {
            for c in 0..3 {
                let v = px[c];
                sum[c] += v as u64;
                sq[c] += (v as u64) * (v as u64);
                lo[c] = lo[c].min(v);
                hi[c] = hi[c].max(v);
            }
        }
        let n = (img.data.len() / 3) as f64;
        if n == 0.0 {
            return;
        }
        for c in 0..3.min(self.entries.len()) {
            let mean = sum[c] as f64 / n;
            let m2 = (sq[c] as f64 - sum[c] as f64 * mean).max(0.0);
            let s = 1.0 / 255.0;
            self.entries[c].merge(&Moments {
                n,
                mean: mean * s,
                m2: m2 * s * s,
                min: lo[c] as f64 * s,
                max: hi[c] as f64 * s,
            });
        }
    }

    /// Merges another accumulator of the same feature.
    pub fn merge(&mut self, o: &FeatureAcc) {
        self.frames += o.frames;
        for (a, b) in self.entries.iter_mut().zip(&o.entries) {
            a.merge(b);
        }
    }

    /// Rebuilds an accumulator from stored stats (`pixels` = pixels per image for images, so the
    /// merge weights stay exact).
    pub fn from_stats(s: &FeatureStats, pixels: usize) -> Self {
        let w = if s.kind == StatKind::Image {
            pixels.max(1) as f64
        } else {
            1.0
        };
        let n = s.count as f64 * w;
        let entries = (0..s.mean.len())
            .map(|i| Moments {
                n,
                mean: s.mean[i],
                m2: s.std.get(i).copied().unwrap_or(0.0).powi(2) * n,
                min: s.min.get(i).copied().unwrap_or(f64::INFINITY),
                max: s.max.get(i).copied().unwrap_or(f64::NEG_INFINITY),
            })
            .collect();
        Self {
            kind: s.kind,
            entries,
            frames: s.count,
        }
    }

    /// The stats so far.
    pub fn finish(&self) -> FeatureStats {
        let e = &self.entries;
        FeatureStats {
            kind: self.kind,
            min: e.iter().map(|m| if m.n > 0.0 { m.min } else { 0.0 }).collect(),
            max: e.iter().map(|m| if m.n > 0.0 { m.max } else { 0.0 }).collect(),
            mean: e.iter().map(|m| m.mean).collect(),
            std: e
                .iter()
                .map(|m| {
                    if m.n > 0.0 {
                        (m.m2 / m.n).max(0.0).sqrt()
                    } else {
                        0.0
                    }
                })
                .collect(),
            count: self.frames,
        }
    }
}

/// Accumulators for every numeric and image feature of a dataset.
#[derive(Debug, Clone)]
pub struct StatsAcc {
    accs: BTreeMap<String, FeatureAcc>,
    pixels: BTreeMap<String, usize>,
}

impl StatsAcc {
    /// Empty accumulators for `features` (strings and videos are skipped).
    pub fn new(features: &Features) -> Self {
        let mut accs = BTreeMap::new();
        let mut pixels = BTreeMap::new();
        for (name, f) in features.iter() {
            let kind = match f.dtype {
                Dtype::Float32 | Dtype::Float64 => StatKind::Float,
                Dtype::Int64 | Dtype::Int32 | Dtype::Bool => StatKind::Int,
                Dtype::Image => StatKind::Image,
                _ => continue,
            };
            let len = if kind == StatKind::Image {
                3
            } else {
                f.numel().max(1)
            };
            if kind == StatKind::Image {
                pixels.insert(name.to_string(), f.shape.iter().take(2).product());
            }
            accs.insert(name.to_string(), FeatureAcc::new(kind, len));
        }
        Self { accs, pixels }
    }

    /// Starts from stored stats (features without stored stats start empty).
    pub fn from_stats(features: &Features, stats: &Stats) -> Self {
        let mut me = Self::new(features);
        for (name, acc) in me.accs.iter_mut() {
            if let Some(s) = stats.get(name)
                && s.mean.len() == acc.entries.len()
            {
                let mut s = s.clone();
                s.kind = acc.kind;
                *acc = FeatureAcc::from_stats(&s, me.pixels.get(name).copied().unwrap_or(1));
            }
        }
        me
    }

    /// Adds one frame.
    pub fn push_record(&mut self, r: &Record) {
        let autos = [
            ("timestamp", r.timestamp),
            ("frame_index", r.frame_index as f64),
            ("episode_index", r.episode_index as f64),
            ("index", r.index as f64),
            ("task_index", r.task_index as f64),
        ];
        for (name, v) in autos {
            if let Some(a) = self.accs.get_mut(name) {
                a.push_values(&[v]);
            }
        }
        for (name, v) in &r.values {
            if let Some(a) = self.accs.get_mut(name) {
                match v {
                    Value::Image(img) => a.push_image(img),
                    other => {
                        if let Some(xs) = other.as_f64s() {
                            a.push_values(&xs)
                        }
                    }
                }
            }
        }
    }

    /// Adds one frame's value of a numeric feature (ignored for unknown names).
    pub fn push_values(&mut self, name: &str, xs: &[f64]) {
        if let Some(a) = self.accs.get_mut(name) {
            a.push_values(xs);
        }
    }

    /// Adds one frame's image of an image feature (ignored for unknown names).
    pub fn push_image(&mut self, name: &str, img: &RgbImage) {
        if let Some(a) = self.accs.get_mut(name) {
            a.push_image(img);
        }
    }

    /// Merges another accumulator set (same features).
    pub fn merge(&mut self, o: &StatsAcc) {
        for (name, a) in self.accs.iter_mut() {
            if let Some(b) = o.accs.get(name) {
                a.merge(b);
            }
        }
    }

    /// The stats so far (features with no frames are left out).
    pub fn finish(&self) -> Stats {
        self.accs
            .iter()
            .filter(|(_, a)| a.frames > 0)
            .map(|(n, a)| (n.clone(), a.finish()))
            .collect()
    }
}

fn num(kind: StatKind, v: f64, int_ok: bool) -> Json {
    if kind == StatKind::Int && int_ok && v.is_finite() && v.fract() == 0.0 && v.abs() < 9.0e15 {
        json!(v as i64)
    } else {
        json!(v)
    }
}

fn arr(kind: StatKind, xs: &[f64], int_ok: bool) -> Json {
    if kind == StatKind::Image {
        Json::Array(xs.iter().map(|&v| json!([[v]])).collect())
    } else {
        Json::Array(xs.iter().map(|&v| num(kind, v, int_ok)).collect())
    }
}

/// Serialises stats to LeRobot's `stats.json` layout.
pub fn stats_to_json(stats: &Stats) -> Json {
    let mut m = serde_json::Map::new();
    for (name, s) in stats {
        m.insert(
            name.clone(),
            json!({
                "min": arr(s.kind, &s.min, true),
                "max": arr(s.kind, &s.max, true),
                "mean": arr(s.kind, &s.mean, false),
                "std": arr(s.kind, &s.std, false),
                "count": [s.count],
            }),
        );
    }
    Json::Object(m)
}

fn flatten(v: &Json, out: &mut Vec<f64>) -> bool {
    match v {
        Json::Number(n) => match n.as_f64() {
            Some(x) => {
                out.push(x);
                true
            }
            None => false,
        },
        Json::Array(a) => a.iter().all(|x| flatten(x, out)),
        _ => false,
    }
}

/// Parses `stats.json` (extra keys such as quantiles are ignored). `features` gives each
/// feature's kind; stats of unknown features are kept as floats.
pub fn stats_from_json(path: &Path, v: &Json, features: &Features) -> Result<Stats> {
    let obj = v
        .as_object()
        .ok_or_else(|| DataError::json(path, "top level is not an object"))?;
    let mut out = Stats::new();
    for (name, s) in obj {
        let get = |k: &str| -> Result<Vec<f64>> {
            let mut xs = Vec::new();
            match s.get(k) {
                Some(j) if flatten(j, &mut xs) => Ok(xs),
                Some(_) => Err(DataError::schema(
                    path,
                    format!("{name}.{k}"),
                    "not a (nested) list of numbers",
                )),
                None => Err(DataError::schema(path, format!("{name}.{k}"), "missing")),
            }
        };
        let kind = match features.get(name).map(|f| &f.dtype) {
            Some(Dtype::Image | Dtype::Video) => StatKind::Image,
            Some(Dtype::Int64 | Dtype::Int32 | Dtype::Bool) => StatKind::Int,
            _ => StatKind::Float,
        };
        let count = get("count")?.first().copied().unwrap_or(0.0);
        out.insert(
            name.clone(),
            FeatureStats {
                kind,
                min: get("min")?,
                max: get("max")?,
                mean: get("mean")?,
                std: get("std")?,
                count: count.max(0.0) as u64,
            },
        );
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merge_equals_one_pass() {
        let xs: Vec<f64> = (0..100).map(|i| ((i * 37) % 17) as f64 * 0.3 - 1.0).collect();
        let mut all = FeatureAcc::new(StatKind::Float, 1);
        let mut a = FeatureAcc::new(StatKind::Float, 1);
        let mut b = FeatureAcc::new(StatKind::Float, 1);
        for (i, &x) in xs.iter().enumerate() {
            all.push_values(&[x]);
            if i < 30 {
                a.push_values(&[x])
            } else {
                b.push_values(&[x])
            }
        }
        a.merge(&b);
        let (s1, s2) = (all.finish(), a.finish());
        assert!((s1.mean[0] - s2.mean[0]).abs() < 1e-12 && (s1.std[0] - s2.std[0]).abs() < 1e-12);
        // And through the JSON form.
        let back = FeatureAcc::from_stats(&s2, 1);
        let mut c = FeatureAcc::new(StatKind::Float, 1);
        c.push_values(&[5.0]);
        let mut d = back.clone();
        d.merge(&c);
        let mut e = all.clone();
        e.push_values(&[5.0]);
        assert!((d.finish().std[0] - e.finish().std[0]).abs() < 1e-9);
        let mean: f64 = xs.iter().sum::<f64>() / 100.0;
        let var: f64 = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 100.0;
        assert!((s1.std[0] - var.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn image_stats_per_channel() {
        let img = RgbImage::from_raw(2, 1, vec![0, 255, 10, 255, 255, 20]).unwrap();
        let mut a = FeatureAcc::new(StatKind::Image, 3);
        a.push_image(&img);
        let s = a.finish();
        assert_eq!(s.count, 1);
        assert!((s.mean[0] - 0.5).abs() < 1e-12 && (s.std[0] - 0.5).abs() < 1e-12);
        assert_eq!(s.std[1], 0.0);
        assert_eq!(s.max[0], 1.0);
        let j = stats_to_json(&[("img".to_string(), s)].into_iter().collect());
        assert_eq!(j["img"]["mean"][0], json!([[0.5]]));
    }
}
