//! Contact sheets of an episode: a grid of frames of one image column with the gaze drawn as a
//! cross in a circle, a border coloured by the action type (blue global, orange local, grey
//! unlabelled) and the frame index (plus G/L/?) written under each tile.

use crate::columns as col;
use crate::error::{DataError, Result};
use crate::meta::ImageKind;
use crate::reader::Dataset;
use gcda_types::{ActionTypeLabel, RgbImage};

/// Border colour of globally labelled frames.
pub const GLOBAL_RGB: [u8; 3] = [30, 100, 255];
/// Border colour of locally labelled frames.
pub const LOCAL_RGB: [u8; 3] = [255, 140, 0];
/// Border colour of unlabelled frames.
pub const UNLABELLED_RGB: [u8; 3] = [128, 128, 128];
/// Colour of the gaze marker.
pub const GAZE_RGB: [u8; 3] = [255, 0, 200];

/// Contact-sheet settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewOptions {
    /// Image column to show.
    pub column: String,
    /// At most this many tiles (frames are subsampled evenly when the episode is longer).
    pub max_frames: usize,
    /// Tiles per row.
    pub columns: usize,
    /// Integer upscaling of each tile.
    pub scale: u32,
}

impl Default for ViewOptions {
    fn default() -> Self {
        Self {
            column: col::IMAGE_LEFT.into(),
            max_frames: 30,
            columns: 6,
            scale: 2,
        }
    }
}

const BORDER: u32 = 3;

/// Text scale for a tile scale (labels stay readable on upscaled tiles).
fn text_scale(s: u32) -> u32 {
    if s >= 2 { 2 } else { 1 }
}

fn label_h(s: u32) -> u32 {
    5 * text_scale(s) + 4
}

/// 3x5 glyphs, one row per `u8`'s low 3 bits, top row first.
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        'G' => [7, 4, 5, 5, 7],
        'L' => [4, 4, 4, 4, 7],
        '?' => [7, 1, 2, 0, 2],
        _ => [0; 5],
    }
}

fn draw_text(img: &mut RgbImage, x0: i64, y0: i64, text: &str, rgb: [u8; 3], ts: i64) {
    for (k, c) in text.chars().enumerate() {
        let g = glyph(c);
        for (dy, row) in g.iter().enumerate() {
            for dx in 0..3 {
                if row & (4 >> dx) != 0 {
                    for (u, v) in (0..ts).flat_map(|u| (0..ts).map(move |v| (u, v))) {
                        img.put_pixel(x0 + ((k as i64) * 4 + dx) * ts + u, y0 + dy as i64 * ts + v, rgb);
                    }
                }
            }
        }
    }
}

fn draw_gaze(img: &mut RgbImage, cx: f32, cy: f32, r: f32) {
    let (cxi, cyi) = (cx.round() as i64, cy.round() as i64);
    let ri = r.round() as i64;
    for d in -ri..=ri {
        img.put_pixel(cxi + d, cyi, GAZE_RGB);
        img.put_pixel(cxi, cyi + d, GAZE_RGB);
    }
    let steps = (r * 8.0).max(16.0) as usize;
    for s in 0..steps {
        let a = s as f32 / steps as f32 * std::f32::consts::TAU;
        img.put_pixel(
            (cx + r * a.cos()).round() as i64,
            (cy + r * a.sin()).round() as i64,
            GAZE_RGB,
        );
    }
}

/// Renders episode `episode` as a contact sheet.
pub fn contact_sheet(ds: &Dataset, episode: usize, opts: &ViewOptions) -> Result<RgbImage> {
    let info = ds.episodes().get(episode).ok_or_else(|| DataError::OutOfRange {
        what: format!("episode {episode}"),
        detail: format!("dataset has {} episodes", ds.num_episodes()),
    })?;
    let feat =
        ds.info().features.get(&opts.column).ok_or_else(|| {
            DataError::schema(ds.root().join(col::INFO_PATH), &opts.column, "no such feature")
        })?;
    let (w, h) = feat
        .image_size()
        .filter(|_| feat.dtype == crate::meta::Dtype::Image)
        .ok_or_else(|| {
            DataError::schema(
                ds.root().join(col::INFO_PATH),
                &opts.column,
                "not a PNG image feature",
            )
        })?;
    let len = info.length as usize;
    let max = opts.max_frames.max(1);
    let step = len.div_ceil(max).max(1);
    let frames: Vec<usize> = (0..len).step_by(step).collect();
    let ncol = opts.columns.max(1).min(frames.len().max(1));
    let nrow = frames.len().div_ceil(ncol);
    let s = opts.scale.max(1);
    let tile_w = w * s + 2 * BORDER;
    let tile_h = h * s + 2 * BORDER + label_h(s);
    let mut sheet = RgbImage::from_raw(
        ncol as u32 * tile_w,
        nrow as u32 * tile_h,
        vec![24; (ncol as u32 * tile_w * nrow as u32 * tile_h * 3) as usize],
    )
    .map_err(|e| DataError::OutOfRange {
        what: "contact sheet".into(),
        detail: e.to_string(),
    })?;

    // Gaze is stored in raw-image pixels; map it into the shown image.
    let gaze_scale = match (opts.column.as_str(), ds.gcda_meta()) {
        (col::IMAGE_LEFT | col::IMAGE_RIGHT, Some(g)) => match (g.image_kind, g.raw_size) {
            (ImageKind::Raw, _) => Some(1.0),
            (ImageKind::Global, Some([rw, _])) => Some(w as f32 / rw as f32),
            (ImageKind::Global, None) => None,
        },
        (col::IMAGE_LEFT | col::IMAGE_RIGHT, None) => Some(1.0),
        _ => None,
    };
    let gaze_off = if opts.column == col::IMAGE_RIGHT { 2 } else { 0 };

    let mut reader = ds.reader();
    let wanted: Vec<&str> = [opts.column.as_str(), col::GAZE, col::ACTION_TYPE]
        .into_iter()
        .filter(|c| ds.info().features.contains(c))
        .collect();
    for (k, &f) in frames.iter().enumerate() {
        let rec = reader.record_with(info.from_index + f as u64, &wanted)?;
        let img = rec
            .image(&opts.column)
            .ok_or_else(|| DataError::schema(ds.root(), &opts.column, "image not decoded"))?;
        let label = rec
            .i64(col::ACTION_TYPE)
            .and_then(ActionTypeLabel::from_i64)
            .unwrap_or(ActionTypeLabel::Unlabelled);
        let (border, letter) = match label {
            ActionTypeLabel::Global => (GLOBAL_RGB, "G"),
            ActionTypeLabel::Local => (LOCAL_RGB, "L"),
            ActionTypeLabel::Unlabelled => (UNLABELLED_RGB, "?"),
        };
        let (tx, ty) = ((k % ncol) as u32 * tile_w, (k / ncol) as u32 * tile_h);
        for y in 0..(h * s + 2 * BORDER) {
            for x in 0..tile_w {
                sheet.put_pixel((tx + x) as i64, (ty + y) as i64, border);
            }
        }
        let mut tile = RgbImage::black(w * s, h * s);
        for y in 0..h * s {
            for x in 0..w * s {
                if let Some(p) = img.pixel(x / s, y / s) {
                    tile.put_pixel(x as i64, y as i64, p);
                }
            }
        }
        if let (Some(gs), Some(g)) = (gaze_scale, rec.f32s(col::GAZE))
            && g.len() >= gaze_off + 2
        {
            let (gx, gy) = (g[gaze_off] * gs * s as f32, g[gaze_off + 1] * gs * s as f32);
            draw_gaze(&mut tile, gx, gy, 4.0 * s as f32);
        }
        for y in 0..h * s {
            for x in 0..w * s {
                if let Some(p) = tile.pixel(x, y) {
                    sheet.put_pixel((tx + BORDER + x) as i64, (ty + BORDER + y) as i64, p);
                }
            }
        }
        let text = format!("{f} {letter}");
        let ts = text_scale(s) as i64;
        draw_text(
            &mut sheet,
            (tx + BORDER) as i64,
            (ty + h * s + 2 * BORDER + 2) as i64,
            &text,
            [235, 235, 235],
            ts,
        );
    }
    Ok(sheet)
}
