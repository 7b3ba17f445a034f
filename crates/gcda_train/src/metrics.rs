//! Per-epoch metrics: kept in memory, written as `metrics.csv`, drawn as PNG/SVG curves.

use crate::error::{Result, TrainError};
use crate::rundir::write_atomic;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// One measurement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricRow {
    /// Network the metric belongs to (`gaze`, `global`, `local`, `atc`, ...).
    pub network: String,
    /// Epoch (1-based: the metrics after the first epoch are epoch 1).
    pub epoch: usize,
    /// Optimiser steps taken so far.
    pub step: u64,
    /// `train` or `val`.
    pub split: String,
    /// Metric name (`loss`, `accuracy`, `goal_error_mm`, `gaze_error_px`, ...).
    pub metric: String,
    /// Value.
    pub value: f64,
}

/// All metrics of a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MetricsLog {
    /// Rows in the order they were recorded.
    pub rows: Vec<MetricRow>,
}

const HEADER: &str = "network,epoch,step,split,metric,value";

impl MetricsLog {
    /// Records one value.
    pub fn push(&mut self, network: &str, epoch: usize, step: u64, split: &str, metric: &str, value: f64) {
        self.rows.push(MetricRow {
            network: network.into(),
            epoch,
            step,
            split: split.into(),
            metric: metric.into(),
            value,
        });
    }

    /// The CSV text (`network,epoch,step,split,metric,value`).
    pub fn to_csv(&self) -> String {
        let mut s = String::from(HEADER);
        s.push('\n');
        for r in &self.rows {
            s.push_str(&format!(
                "{},{},{},{},{},{}\n",
                r.network, r.epoch, r.step, r.split, r.metric, r.value
            ));
        }
        s
    }

    /// Parses what [`MetricsLog::to_csv`] wrote (used on `--resume`).
    pub fn from_csv(path: &Path, text: &str) -> Result<Self> {
        let mut lines = text.lines();
        if lines.next() != Some(HEADER) {
            return Err(TrainError::Invalid {
                path: path.into(),
                field: "header".into(),
                message: format!("expected `{HEADER}`"),
            });
        }
        let mut rows = Vec::new();
        for (i, line) in lines.enumerate() {
            let bad = |what: &str| TrainError::Invalid {
                path: path.into(),
                field: format!("line {} {what}", i + 2),
                message: "expected network,epoch,step,split,metric,value".into(),
            };
            let f: Vec<&str> = line.split(',').collect();
            if f.len() != 6 {
                return Err(bad("column count"));
            }
            rows.push(MetricRow {
                network: f[0].into(),
                epoch: f[1].parse().map_err(|_| bad("epoch"))?,
                step: f[2].parse().map_err(|_| bad("step"))?,
                split: f[3].into(),
                metric: f[4].into(),
                value: f[5].parse().map_err(|_| bad("value"))?,
            });
        }
        Ok(Self { rows })
    }

    /// Writes `metrics.csv` atomically.
    pub fn write_csv(&self, path: &Path) -> Result<()> {
        write_atomic(path, self.to_csv().as_bytes())
    }

    /// The `(epoch, value)` series of one network's metric on one split.
    pub fn series(&self, network: &str, split: &str, metric: &str) -> Vec<(usize, f64)> {
        self.rows
            .iter()
            .filter(|r| r.network == network && r.split == split && r.metric == metric)
            .map(|r| (r.epoch, r.value))
            .collect()
    }

    /// The last value of a series, if any.
    pub fn last(&self, network: &str, split: &str, metric: &str) -> Option<f64> {
        self.series(network, split, metric).last().map(|p| p.1)
    }

    /// Draws one metric of one network, train and validation, against epochs, to `path`
    /// (`.png` or `.svg`). Losses (metric names containing `loss`) use a log scale.
    pub fn plot(&self, network: &str, metric: &str, path: &Path) -> Result<()> {
        let mut series: BTreeMap<&str, Vec<(usize, f64)>> = BTreeMap::new();
        for split in ["train", "val"] {
            let s: Vec<_> = self
                .series(network, split, metric)
                .into_iter()
                .filter(|p| p.1.is_finite())
                .collect();
            if !s.is_empty() {
                series.insert(split, s);
            }
        }
        let title = format!("{network}: {metric}");
        let is_png = path.extension().is_some_and(|e| e == "png");
        let size = (720, 420);
        let res = if is_png {
            let root = BitMapBackend::new(path, size).into_drawing_area();
            draw(&root, &title, metric.contains("loss"), &series)
        } else {
            let root = SVGBackend::new(path, size).into_drawing_area();
            draw(&root, &title, metric.contains("loss"), &series)
        };
        res.map_err(|message| TrainError::Plot {
            path: path.into(),
            message,
        })
    }
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    log_y: bool,
    series: &BTreeMap<&str, Vec<(usize, f64)>>,
) -> std::result::Result<(), String> {
    let err = |e: &dyn std::fmt::Display| e.to_string();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let max_x = series.values().flatten().map(|p| p.0).max().unwrap_or(0).max(1) as f64;
    let ys = series.values().flatten().map(|p| p.1);
    let (mut lo, mut hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    let mut builder = ChartBuilder::on(root);
    builder
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(64);
    if log_y && lo > 0.0 {
        let chart = builder
            .build_cartesian_2d(0f64..max_x, (lo * 0.9..hi * 1.1).log_scale())
            .map_err(|e| err(&e))?;
        draw_lines(chart, series)?;
    } else {
        let pad = ((hi - lo) * 0.05).max(1e-9);
        let chart = builder
            .build_cartesian_2d(0f64..max_x, lo - pad..hi + pad)
            .map_err(|e| err(&e))?;
        draw_lines(chart, series)?;
    }
    root.present().map_err(|e| err(&e))
}

/// Mesh, one line per split (train blue, val orange) and the legend, on a linear or log y axis.
fn draw_lines<'a, DB, Y>(
    mut chart: ChartContext<'a, DB, Cartesian2d<RangedCoordf64, Y>>,
    series: &BTreeMap<&str, Vec<(usize, f64)>>,
) -> std::result::Result<(), String>
where
    DB: DrawingBackend + 'a,
    Y: Ranged<ValueType = f64> + plotters::coord::ranged1d::ValueFormatter<f64>,
{
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let colours = [RGBColor(31, 119, 180), RGBColor(255, 127, 14)];
    chart
        .configure_mesh()
        .x_desc("epoch")
        .draw()
        .map_err(|e| err(&e))?;
    for ((name, pts), colour) in series.iter().zip(colours) {
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|p| (p.0 as f64, p.1)),
                colour.stroke_width(2),
            ))
            .map_err(|e| err(&e))?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .draw()
        .map_err(|e| err(&e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log() -> MetricsLog {
        let mut m = MetricsLog::default();
        for e in 0..5 {
            m.push(
                "atc",
                e,
                (e as u64 + 1) * 10,
                "train",
                "loss",
                1.0 / (e as f64 + 1.0),
            );
            m.push(
                "atc",
                e,
                (e as u64 + 1) * 10,
                "val",
                "loss",
                1.2 / (e as f64 + 1.0),
            );
            m.push(
                "atc",
                e,
                (e as u64 + 1) * 10,
                "val",
                "accuracy",
                0.5 + 0.1 * e as f64,
            );
        }
        m
    }

    #[test]
    fn csv_roundtrip_and_bad_csv_is_named() {
        let m = log();
        let p = Path::new("metrics.csv");
        assert_eq!(MetricsLog::from_csv(p, &m.to_csv()).unwrap(), m);
        assert_eq!(m.last("atc", "val", "accuracy"), Some(0.9));
        let err = MetricsLog::from_csv(p, "network,epoch,step,split,metric,value\natc,x,1,train,loss,1\n")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("metrics.csv") && err.contains("line 2 epoch"),
            "{err}"
        );
    }

    #[test]
    fn plots_png_and_svg() {
        let dir = tempfile::tempdir().unwrap();
        let m = log();
        for f in ["loss.png", "loss.svg", "acc.png"] {
            let metric = if f.starts_with("acc") { "accuracy" } else { "loss" };
            m.plot("atc", metric, &dir.path().join(f)).unwrap();
            let len = std::fs::metadata(dir.path().join(f)).unwrap().len();
            if let Ok(keep) = std::env::var("GCDA_KEEP_PLOTS") {
                std::fs::copy(dir.path().join(f), std::path::Path::new(&keep).join(f)).unwrap();
            }
            assert!(len > 1000, "{f}: {len} bytes");
        }
    }
}
