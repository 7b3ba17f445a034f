//! Helpers for the golden, gradient and overfit tests of this crate and of `gcda_policy`.

use crate::check::to_vec;
use crate::{NnError, Result};
use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::Tensor;
use std::collections::BTreeMap;
use std::path::Path;

/// Paths of the float parameters of `module` whose gradient in `grads` is missing or all zeros.
pub fn params_without_gradient<M: Module>(module: &M, grads: &GradientsParams) -> Vec<String> {
    struct Check<'a> {
        grads: &'a GradientsParams,
        path: Vec<String>,
        missing: Vec<String>,
    }
    impl ModuleVisitor for Check<'_> {
        fn enter_module(&mut self, name: &str, _container_type: &str) {
            self.path.push(name.to_string());
        }
        fn exit_module(&mut self, _name: &str, _container_type: &str) {
            self.path.pop();
        }
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let nonzero = self
                .grads
                .get::<D>(param.id)
                .and_then(|g| to_vec("grad", g.abs().max()).ok())
                .is_some_and(|m| m.first().is_some_and(|v| *v > 0.0 && v.is_finite()));
            if !nonzero {
                self.missing.push(self.path.join("."));
            }
        }
    }
    let mut c = Check {
        grads,
        path: vec![],
        missing: vec![],
    };
    module.visit(&mut c);
    c.missing
}

/// Golden values: named flat `f32` vectors stored as JSON (`{"name": [..]}`).
pub type Golden = BTreeMap<String, Vec<f32>>;

/// Compares `actual` with the golden file at `path`, or (re)writes it when the environment variable
/// `GCDA_BLESS=1` is set. Values must agree within `atol + rtol * |golden|`.
pub fn check_golden(path: &Path, actual: &Golden, atol: f32, rtol: f32) -> Result<()> {
    if std::env::var("GCDA_BLESS").is_ok_and(|v| v == "1") {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|source| NnError::Io {
                path: dir.to_path_buf(),
                source,
            })?;
        }
        let json = serde_json::to_vec_pretty(actual).map_err(|source| NnError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        return crate::checkpoint::write_atomic(path, &json);
    }
    let text = std::fs::read(path).map_err(|source| NnError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let golden: Golden = serde_json::from_slice(&text).map_err(|source| NnError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    for (name, want) in &golden {
        let got = actual.get(name).ok_or_else(|| NnError::Input {
            what: format!("golden {}", path.display()),
            reason: format!("output `{name}` was not produced"),
        })?;
        if got.len() != want.len() {
            return Err(NnError::Input {
                what: format!("golden {} `{name}`", path.display()),
                reason: format!("{} values, golden has {}", got.len(), want.len()),
            });
        }
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            let close = (g - w).abs() <= atol + rtol * w.abs();
            if !close {
                return Err(NnError::Input {
                    what: format!("golden {} `{name}`[{i}]", path.display()),
                    reason: format!("got {g}, golden {w}"),
                });
            }
        }
    }
    if let Some(extra) = actual.keys().find(|k| !golden.contains_key(*k)) {
        return Err(NnError::Input {
            what: format!("golden {}", path.display()),
            reason: format!("output `{extra}` missing from the golden file (re-bless with GCDA_BLESS=1)"),
        });
    }
    Ok(())
}

/// Summary statistics `[mean, std, min, max, sum of |x|]` of a tensor plus its first `n_head`
/// values, for golden files that stay small.
pub fn fingerprint<const D: usize>(xs: Tensor<D>, n_head: usize) -> Result<Vec<f32>> {
    let v = to_vec("fingerprint", xs)?;
    let n = v.len().max(1) as f32;
    let mean = v.iter().sum::<f32>() / n;
    let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / n).sqrt();
    let min = v.iter().copied().fold(f32::INFINITY, f32::min);
    let max = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let l1 = v.iter().map(|x| x.abs()).sum::<f32>();
    let mut out = vec![mean, std, min, max, l1];
    out.extend(v.iter().take(n_head));
    Ok(out)
}
