//! Shape checks at the door of every public forward: return an error, never panic; size limits
//! of every config, checked before a network is allocated.

use crate::{NnError, Result};

/// Largest width a config may ask for (hidden nodes, `d_model`, `d_ff`, channels, mixture
/// components): 8x the paper's widest layer (256). A config read from a file is checked against
/// it before anything is allocated, so a corrupt width fails with its field named instead of
/// aborting on the allocation.
pub const MAX_WIDTH: usize = 2048;

/// Most layers a config may ask for (FC layers, encoder layers, residual blocks, convolutions;
/// the paper uses 2 to 5).
pub const MAX_LAYERS: usize = 16;

/// Largest convolution kernel side (the paper's are 3x3).
pub const MAX_KERNEL: usize = 7;

/// Largest convolution stride.
pub const MAX_STRIDE: usize = 8;

/// Checks `1 <= value <= max` for config field `field`.
pub fn check_size(field: &str, value: usize, max: usize) -> Result<()> {
    if value == 0 || value > max {
        return Err(NnError::Config {
            field: field.to_string(),
            reason: format!("{value} is outside 1..={max}"),
        });
    }
    Ok(())
}

/// Checks `found` against `expected` (`None` = any size) and names `what` in the error.
pub fn check_shape(what: &str, found: &[usize], expected: &[Option<usize>]) -> Result<()> {
    let ok =
        found.len() == expected.len() && found.iter().zip(expected).all(|(f, e)| e.is_none_or(|e| e == *f));
    if ok {
        Ok(())
    } else {
        Err(NnError::Shape {
            what: what.to_string(),
            expected: format_shape(expected),
            found: found.to_vec(),
        })
    }
}

/// Formats an expected shape as `[_, 6, 72, 128]`.
pub fn format_shape(expected: &[Option<usize>]) -> String {
    let parts: Vec<String> = expected
        .iter()
        .map(|e| e.map_or_else(|| "_".to_string(), |v| v.to_string()))
        .collect();
    format!("[{}]", parts.join(", "))
}

/// Checks that the leading (batch) dimension of `found` equals `b_sz`.
pub fn check_batch(what: &str, found: &[usize], b_sz: usize) -> Result<()> {
    match found.first() {
        Some(&b) if b == b_sz => Ok(()),
        _ => Err(NnError::Shape {
            what: what.to_string(),
            expected: format!("[{b_sz}, ..]"),
            found: found.to_vec(),
        }),
    }
}

/// Reads a float tensor back to the host as `Vec<f32>`.
pub fn to_vec<const D: usize>(what: &str, xs: burn::tensor::Tensor<D>) -> Result<Vec<f32>> {
    xs.into_data().try_to_vec::<f32>().map_err(|e| NnError::Data {
        what: what.to_string(),
        message: format!("{e:?}"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_outside_the_limits_name_their_field() {
        assert!(check_size("mlp.d_hidden", 200, MAX_WIDTH).is_ok());
        for v in [0, MAX_WIDTH + 1, 1_000_000_000] {
            let err = check_size("mlp.d_hidden", v, MAX_WIDTH).unwrap_err().to_string();
            assert!(
                err.contains("mlp.d_hidden") && err.contains(&v.to_string()),
                "{err}"
            );
        }
    }

    #[test]
    fn shape_check_names_the_input() {
        assert!(check_shape("x", &[2, 3], &[None, Some(3)]).is_ok());
        let err = check_shape("image", &[2, 4], &[None, Some(3)])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("image") && err.contains("[_, 3]") && err.contains("[2, 4]"),
            "{err}"
        );
        assert!(check_shape("x", &[2], &[None, Some(3)]).is_err());
    }
}
