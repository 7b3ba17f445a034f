//! `gcda run --trace`: one SVG per trial that shows how the effective hand closed in on its target
//! — the hand's offset from the target per axis (mm) and the predicted goal's offset, with the local
//! ticks shaded, above the gripper state — so a miss can be read at a glance (stopped short, closed
//! early, overshot, drifted after a contact).

use gcda_types::ActionType;
use plotters::prelude::*;
use std::path::Path;

/// One tick of a trial, as plotted.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TracePoint {
    /// Effective hand position, world frame, metres.
    pub hand_m: [f32; 3],
    /// Effective gripper state (0 open, 1 closed).
    pub gripper: f32,
    /// Where the subtask's operator looks this tick ([`gcda_sim::look_point`]), world frame, metres.
    pub target_m: Option<[f32; 3]>,
    /// The effective arm's position in the current predicted goal, metres.
    pub goal_m: Option<[f32; 3]>,
    /// Action type used this tick.
    pub action_type: Option<ActionType>,
    /// Mean distance (both eyes, raw pixels) of the predicted gaze from the target's projection.
    pub gaze_error_px: Option<f32>,
}

const AXES: [(&str, RGBColor); 3] = [
    ("x", RGBColor(214, 39, 40)),
    ("y", RGBColor(44, 160, 44)),
    ("z", RGBColor(31, 119, 180)),
];

/// Writes the trial's plot to `path` (SVG).
pub fn write_trace_svg(
    path: &Path,
    title: &str,
    points: &[TracePoint],
    closed_threshold: f32,
) -> Result<(), String> {
    let root = SVGBackend::new(path, (900, 800)).into_drawing_area();
    let err = |e: &dyn std::fmt::Display| e.to_string();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let (top, bottom) = root.split_vertically(430);
    let (bottom, gaze_area) = bottom.split_vertically(190);
    let n = points.len().max(2) as f64;
    let offset = |p: [f32; 3], t: [f32; 3], k: usize| 1000.0 * f64::from(p[k] - t[k]);
    let mut lo = -10.0f64;
    let mut hi = 10.0f64;
    for p in points {
        if let Some(t) = p.target_m {
            for k in 0..3 {
                let v = offset(p.hand_m, t, k);
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    let (lo, hi) = (lo.max(-300.0) - 5.0, hi.min(300.0) + 5.0);
    let mut chart = ChartBuilder::on(&top)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(56)
        .build_cartesian_2d(0f64..n, lo..hi)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .y_desc("hand - target (mm); dots: predicted goal - target")
        .draw()
        .map_err(|e| err(&e))?;
    // Local ticks shaded.
    chart
        .draw_series(
            points
                .iter()
                .enumerate()
                .filter(|(_, p)| p.action_type == Some(ActionType::Local))
                .map(|(i, _)| {
                    Rectangle::new(
                        [(i as f64, lo), (i as f64 + 1.0, hi)],
                        RGBColor(235, 235, 235).filled(),
                    )
                }),
        )
        .map_err(|e| err(&e))?;
    chart
        .draw_series(LineSeries::new([(0.0, 0.0), (n, 0.0)], BLACK.stroke_width(1)))
        .map_err(|e| err(&e))?;
    for (k, (name, colour)) in AXES.iter().enumerate() {
        let line: Vec<(f64, f64)> = points
            .iter()
            .enumerate()
            .filter_map(|(i, p)| {
                p.target_m
                    .map(|t| (i as f64 + 0.5, offset(p.hand_m, t, k).clamp(lo, hi)))
            })
            .collect();
        chart
            .draw_series(LineSeries::new(line, colour.stroke_width(2)))
            .map_err(|e| err(&e))?
            .label(format!("hand {name}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2)));
        chart
            .draw_series(points.iter().enumerate().filter_map(|(i, p)| {
                let (g, t) = (p.goal_m?, p.target_m?);
                Some(Circle::new(
                    (i as f64 + 0.5, offset(g, t, k).clamp(lo, hi)),
                    3,
                    colour.filled(),
                ))
            }))
            .map_err(|e| err(&e))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;

    let mut grip = ChartBuilder::on(&bottom)
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(56)
        .build_cartesian_2d(0f64..n, -0.05f64..1.05)
        .map_err(|e| err(&e))?;
    grip.configure_mesh()
        .y_desc("gripper")
        .draw()
        .map_err(|e| err(&e))?;
    grip.draw_series(LineSeries::new(
        [
            (0.0, f64::from(closed_threshold)),
            (n, f64::from(closed_threshold)),
        ],
        RGBColor(150, 150, 150).stroke_width(1),
    ))
    .map_err(|e| err(&e))?;
    grip.draw_series(LineSeries::new(
        points
            .iter()
            .enumerate()
            .map(|(i, p)| (i as f64 + 0.5, f64::from(p.gripper))),
        BLACK.stroke_width(2),
    ))
    .map_err(|e| err(&e))?;

    let gaze_hi = points
        .iter()
        .filter_map(|p| p.gaze_error_px)
        .fold(10.0f32, f32::max)
        .min(200.0);
    let mut gaze = ChartBuilder::on(&gaze_area)
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(56)
        .build_cartesian_2d(0f64..n, 0f64..f64::from(gaze_hi) * 1.05)
        .map_err(|e| err(&e))?;
    gaze.configure_mesh()
        .x_desc("tick (5 Hz); shaded: local action")
        .y_desc("gaze - target (px)")
        .draw()
        .map_err(|e| err(&e))?;
    gaze.draw_series(LineSeries::new(
        points.iter().enumerate().filter_map(|(i, p)| {
            p.gaze_error_px
                .map(|e| (i as f64 + 0.5, f64::from(e.min(gaze_hi))))
        }),
        RGBColor(148, 103, 189).stroke_width(2),
    ))
    .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))
}
