//! [`Record`]: one frame as stored, column by column, for any LeRobot v3.0 dataset; and the typed
//! conversion to a GC-DA [`Frame`].

use crate::columns as col;
use crate::error::{DataError, Result};
use crate::frame::Frame;
use gcda_types::{Action, ActionTypeLabel, BimanualState, ForceTorque, Gaze, RgbImage, StereoImage};
use std::collections::BTreeMap;
use std::path::Path;

/// One column's value in one frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// float32 feature (scalars are length 1).
    F32(Vec<f32>),
    /// float64 feature.
    F64(Vec<f64>),
    /// int64/int32 feature.
    I64(Vec<i64>),
    /// bool feature.
    Bool(Vec<bool>),
    /// string feature.
    Str(String),
    /// decoded image.
    Image(RgbImage),
}

impl Value {
    /// The value as floats (ints and bools converted), for stats; `None` for images and strings.
    pub fn as_f64s(&self) -> Option<Vec<f64>> {
        match self {
            Value::F32(v) => Some(v.iter().map(|&x| x as f64).collect()),
            Value::F64(v) => Some(v.clone()),
            Value::I64(v) => Some(v.iter().map(|&x| x as f64).collect()),
            Value::Bool(v) => Some(v.iter().map(|&x| if x { 1.0 } else { 0.0 }).collect()),
            Value::Str(_) | Value::Image(_) => None,
        }
    }
}

/// One frame of a dataset as stored: the automatic columns and every other data column by name.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// `index`: position across the dataset.
    pub index: u64,
    /// `episode_index`.
    pub episode_index: u64,
    /// `frame_index` inside the episode.
    pub frame_index: u64,
    /// `timestamp`, seconds.
    pub timestamp: f64,
    /// `task_index`.
    pub task_index: u64,
    /// Every other (non-automatic, non-video) column that was read, by name.
    pub values: BTreeMap<String, Value>,
}

impl Record {
    /// A column's value.
    pub fn get(&self, name: &str) -> Option<&Value> {
        self.values.get(name)
    }

    /// A float32 vector column.
    pub fn f32s(&self, name: &str) -> Option<&[f32]> {
        match self.values.get(name) {
            Some(Value::F32(v)) => Some(v),
            _ => None,
        }
    }

    /// An integer scalar column.
    pub fn i64(&self, name: &str) -> Option<i64> {
        match self.values.get(name) {
            Some(Value::I64(v)) if v.len() == 1 => Some(v[0]),
            _ => None,
        }
    }

    /// An image column.
    pub fn image(&self, name: &str) -> Option<&RgbImage> {
        match self.values.get(name) {
            Some(Value::Image(v)) => Some(v),
            _ => None,
        }
    }

    /// Refuses GC-DA values that are finite but cannot be what they claim (the checks that
    /// `gcda dataset validate` and every reader of typed episodes share; `file` is named in the
    /// error): a gaze outside the `raw_size` image it is expressed in (when the dataset records
    /// it), a state whose cosine/sine pairs are off the unit circle by more than 1 %, or a
    /// gripper outside [0, 1]. Columns that are absent are not checked.
    pub fn check_values(&self, file: &Path, raw_size: Option<[u32; 2]>) -> Result<()> {
        let err = |field: &str, detail: String| DataError::value(file, field, self.index, detail);
        if let (Some(g), Some([w, h])) = (self.f32s(col::GAZE), raw_size)
            && let Some(k) = g
                .iter()
                .enumerate()
                .position(|(k, v)| !(0.0..=[w, h][k % 2] as f32).contains(v))
        {
            return Err(err(
                col::GAZE,
                format!(
                    "value {k} is {} px, outside the {w}x{h} raw image the gaze is expressed in (meta/gcda.json raw_size)",
                    g[k]
                ),
            ));
        }
        if let Some(st) = self.f32s(col::STATE)
            && st.len() == BimanualState::DIM
        {
            for arm in 0..2 {
                let a = &st[arm * 10..arm * 10 + 10];
                for pair in 0..3 {
                    let (c, s) = (a[3 + 2 * pair], a[4 + 2 * pair]);
                    let norm = (c * c + s * s).sqrt();
                    if !(0.99..=1.01).contains(&norm) {
                        return Err(err(
                            col::STATE,
                            format!(
                                "value {} and {}: a cosine/sine pair of norm {norm} (expected 1)",
                                arm * 10 + 3 + 2 * pair,
                                arm * 10 + 4 + 2 * pair
                            ),
                        ));
                    }
                }
                if !(0.0..=1.0).contains(&a[9]) {
                    return Err(err(
                        col::STATE,
                        format!(
                            "value {}: gripper {} outside [0, 1] (0 open, 1 closed)",
                            arm * 10 + 9,
                            a[9]
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Converts to a typed GC-DA [`Frame`]. `root` names the dataset in errors. Required columns:
    /// both images, state (20), action (14), gaze (4), force/torque (6). Optional: fovea (both or
    /// none), `action_type` (unlabelled when absent).
    ///
    /// Note: the state is decoded to Euler angles, so `frame.state.encode()` equals the stored
    /// vector to ~1e-7, not bit for bit; the stored vector is [`Record::f32s`]`("observation.state")`.
    pub fn to_frame(&self, root: &Path) -> Result<Frame> {
        let not = |field: &str, detail: String| DataError::NotGcda {
            path: root.to_path_buf(),
            field: field.to_string(),
            detail: format!("{detail} (frame index {})", self.index),
        };
        let image = |name: &str| -> Result<RgbImage> {
            self.image(name)
                .cloned()
                .ok_or_else(|| not(name, "no such image column".into()))
        };
        let vector = |name: &str, dim: usize| -> Result<&[f32]> {
            let v = self
                .f32s(name)
                .ok_or_else(|| not(name, "no such float32 column".into()))?;
            if v.len() != dim {
                return Err(not(name, format!("has {} values, GC-DA needs {dim}", v.len())));
            }
            Ok(v)
        };
        let images = StereoImage::new(image(col::IMAGE_LEFT)?, image(col::IMAGE_RIGHT)?);
        let fovea = match (self.image(col::FOVEA_LEFT), self.image(col::FOVEA_RIGHT)) {
            (Some(l), Some(r)) => Some(StereoImage::new(l.clone(), r.clone())),
            (None, None) => None,
            _ => {
                return Err(not(
                    col::FOVEA_LEFT,
                    "only one of the two fovea columns exists".into(),
                ));
            }
        };
        let state = BimanualState::decode(vector(col::STATE, BimanualState::DIM)?)
            .map_err(|e| not(col::STATE, e.to_string()))?;
        let action =
            Action::decode(vector(col::ACTION, Action::DIM)?).map_err(|e| not(col::ACTION, e.to_string()))?;
        let gaze = Gaze::decode(vector(col::GAZE, Gaze::DIM)?).map_err(|e| not(col::GAZE, e.to_string()))?;
        let force_torque = ForceTorque::decode(vector(col::FORCE_TORQUE, ForceTorque::DIM)?)
            .map_err(|e| not(col::FORCE_TORQUE, e.to_string()))?;
        let action_type = match self.values.get(col::ACTION_TYPE) {
            None => ActionTypeLabel::Unlabelled,
            Some(_) => {
                let v = self
                    .i64(col::ACTION_TYPE)
                    .ok_or_else(|| not(col::ACTION_TYPE, "not an int".into()))?;
                ActionTypeLabel::from_i64(v)
                    .ok_or_else(|| not(col::ACTION_TYPE, format!("{v} is not -1, 0 or 1")))?
            }
        };
        Ok(Frame {
            images,
            fovea,
            state,
            action,
            gaze,
            force_torque,
            action_type,
        })
    }
}
