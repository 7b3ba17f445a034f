//! Shape checks at the door of every public forward: return an error, never panic.

use crate::{NnError, Result};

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
