//! Attention rollout (Abnar & Zuidema 2020) and the paper's row normalisation (appendix, "Attention
//! computation", eq. `M_ij = A_ij / max(A_i)`).

use crate::check::check_shape;
use crate::{NnError, Result};
use burn::tensor::Tensor;

/// Attention rollout: per layer, heads are averaged, the residual connection is accounted for as
/// `0.5 W + 0.5 I` (rows re-normalised), and layers are multiplied, last layer on the left:
/// `R = Â_L ... Â_1`. Row `i` of `R` says how much output token `i` draws on each input token.
///
/// # Shapes
/// - `attention`: per layer `[b, heads, s, s]` (as returned by the encoder)
/// - returns `[b, s, s]`
pub fn attention_rollout(attention: &[Tensor<4>]) -> Result<Tensor<3>> {
    let first = attention.first().ok_or_else(|| NnError::Input {
        what: "attention_rollout".into(),
        reason: "no layers".into(),
    })?;
    let [b_sz, _, s, _] = first.dims();
    let device = first.device();
    let eye: Tensor<3> = Tensor::<2>::eye(s, &device).unsqueeze_dim(0);
    let mut rollout: Option<Tensor<3>> = None;
    for (i, weights) in attention.iter().enumerate() {
        check_shape(
            &format!("attention_rollout layer {i}"),
            &weights.dims(),
            &[Some(b_sz), None, Some(s), Some(s)],
        )?;
        let heads = weights.dims()[1];
        let mean = weights.clone().sum_dim(1).reshape([b_sz, s, s]) / heads as f32;
        let a = mean * 0.5 + eye.clone() * 0.5;
        let a = a.clone() / a.sum_dim(2);
        rollout = Some(match rollout {
            None => a,
            Some(r) => a.matmul(r),
        });
    }
    rollout.ok_or_else(|| NnError::Input {
        what: "attention_rollout".into(),
        reason: "no layers".into(),
    })
}

/// Divides every row by its maximum (`M_ij = A_ij / max_j A_ij`).
///
/// # Shapes
/// - `a`: `[b, s, s]`; returns the same shape
pub fn normalise_rows_by_max(a: Tensor<3>) -> Tensor<3> {
    let max = a.clone().max_dim(2);
    a / max.clamp_min(1e-12)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::to_vec;
    use burn::tensor::TensorData;

    #[test]
    fn rollout_of_identity_is_identity_and_of_uniform_is_mixed() {
        let device = crate::cpu_device();
        let eye: Tensor<4> = Tensor::<2>::eye(3, &device).reshape([1, 1, 3, 3]);
        let r = to_vec("r", attention_rollout(&[eye.clone(), eye]).unwrap()).unwrap();
        assert_eq!(r, vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
        // Uniform attention: each layer gives 0.5 I + 0.5/3; two layers compose.
        let u = Tensor::<4>::from_data(TensorData::new(vec![1.0f32 / 3.0; 9], [1, 1, 3, 3]), &device);
        let r = to_vec("r", attention_rollout(&[u.clone(), u]).unwrap()).unwrap();
        let d = 0.5 + 0.5 / 3.0;
        let o = 0.5 / 3.0;
        let want_diag = d * d + 2.0 * o * o;
        assert!((r[0] - want_diag).abs() < 1e-5, "{r:?}");
        let row: f32 = r[0..3].iter().sum();
        assert!((row - 1.0).abs() < 1e-5);
        let m = to_vec(
            "m",
            normalise_rows_by_max(
                attention_rollout(&[Tensor::<2>::eye(3, &device).reshape([1, 1, 3, 3])]).unwrap(),
            ),
        )
        .unwrap();
        assert_eq!(m[0], 1.0);
        assert!(attention_rollout(&[]).is_err());
    }
}
