//! Checkpoints: safetensors weights (keys = module paths, e.g. `goal_transformer.layers.0.ff_1.weight`)
//! plus the network config as JSON beside them (`net.safetensors` + `net.json`).
//!
//! Writes are atomic (temporary file in the same directory, fsync, rename). Loading checks every
//! tensor: a missing tensor, an unexpected one or a shape mismatch is an error naming the tensor and
//! both shapes, and a tensor holding a NaN or an infinity is an error naming it.

use crate::{NnError, Result};
use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::store::{ApplyError, ModuleSnapshot, SafetensorsStore};
use burn::tensor::Tensor;
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Writes `bytes` to `path` atomically: temp file beside it, fsync, rename, fsync of the directory.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let io = |source| NnError::Io {
        path: path.to_path_buf(),
        source,
    };
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    {
        let mut file = std::fs::File::create(&tmp).map_err(io)?;
        file.write_all(bytes).map_err(io)?;
        file.sync_all().map_err(io)?;
    }
    std::fs::rename(&tmp, path).map_err(io)?;
    if let Ok(d) = std::fs::File::open(dir) {
        // Directory fsync is best effort (not supported everywhere).
        let _ = d.sync_all();
    }
    Ok(())
}

/// The JSON config path beside a weights file (`x.safetensors` -> `x.json`).
pub fn config_path(weights: &Path) -> PathBuf {
    weights.with_extension("json")
}

/// Saves `module`'s weights to `weights` and `config` as JSON beside it (see [`config_path`]).
pub fn save<M: Module, C: Serialize>(module: &M, config: &C, weights: &Path) -> Result<()> {
    let mut store = SafetensorsStore::from_bytes(None);
    module.save_into(&mut store).map_err(|e| NnError::Store {
        path: weights.to_path_buf(),
        message: e.to_string(),
    })?;
    let bytes = store.get_bytes().map_err(|e| NnError::Store {
        path: weights.to_path_buf(),
        message: e.to_string(),
    })?;
    let json_path = config_path(weights);
    let json = serde_json::to_vec_pretty(config).map_err(|source| NnError::Json {
        path: json_path.clone(),
        source,
    })?;
    write_atomic(weights, &bytes)?;
    write_atomic(&json_path, &json)
}

/// Reads the JSON config beside `weights`.
pub fn load_config<C: DeserializeOwned>(weights: &Path) -> Result<C> {
    let path = config_path(weights);
    let text = std::fs::read(&path).map_err(|source| NnError::Io {
        path: path.clone(),
        source,
    })?;
    serde_json::from_slice(&text).map_err(|source| NnError::Json { path, source })
}

/// Loads `weights` into `module` (built from the matching config), checking every tensor.
pub fn load_weights<M: Module>(mut module: M, weights: &Path) -> Result<M> {
    let path = weights.to_path_buf();
    let bytes = std::fs::read(weights).map_err(|source| NnError::Io {
        path: path.clone(),
        source,
    })?;
    let expected = param_shapes(&module);
    let mut store = SafetensorsStore::from_bytes(Some(bytes))
        .validate(false)
        .allow_partial(true);
    let result = module.load_from(&mut store).map_err(|e| NnError::Store {
        path: path.clone(),
        message: e.to_string(),
    })?;
    if let Some(err) = result.errors.first() {
        return Err(match err {
            ApplyError::ShapeMismatch {
                path: tensor,
                expected,
                found,
            } => NnError::TensorShape {
                path,
                tensor: tensor.clone(),
                expected: expected.to_vec(),
                found: found.to_vec(),
            },
            other => NnError::Store {
                path,
                message: format!("{other:?}"),
            },
        });
    }
    if let Some((tensor, _)) = result.missing.first() {
        return Err(NnError::MissingTensor {
            path,
            tensor: tensor.clone(),
            expected: expected.get(tensor).cloned().unwrap_or_default(),
        });
    }
    if let Some(tensor) = result.unused.first() {
        return Err(NnError::UnexpectedTensor {
            path,
            tensor: tensor.clone(),
        });
    }
    if let Some(tensor) = first_non_finite(&module) {
        return Err(NnError::NonFinite { path, tensor });
    }
    Ok(module)
}

/// Calls `f(path, param)` for every float parameter of `module`, `path` being its checkpoint key
/// (the module names from the root, joined by dots), with the parameter flattened to one axis.
fn for_each_float<M: Module>(module: &M, f: impl FnMut(&str, &[usize], Tensor<1>)) {
    struct Floats<F> {
        path: Vec<String>,
        f: F,
    }
    impl<F: FnMut(&str, &[usize], Tensor<1>)> ModuleVisitor for Floats<F> {
        fn enter_module(&mut self, name: &str, _container_type: &str) {
            self.path.push(name.to_string());
        }
        fn exit_module(&mut self, _name: &str, _container_type: &str) {
            self.path.pop();
        }
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let t = param.val();
            let dims = t.dims();
            let n = dims.iter().product::<usize>();
            (self.f)(&self.path.join("."), &dims, t.reshape([n]));
        }
    }
    module.visit(&mut Floats { path: vec![], f });
}

/// The path (checkpoint key) of the first float parameter of `module` that holds a NaN or an
/// infinity.
pub fn first_non_finite<M: Module>(module: &M) -> Option<String> {
    let mut bad = None;
    for_each_float(module, |path, _, values| {
        if bad.is_some() {
            return;
        }
        let finite = values
            .into_data()
            .try_to_vec::<f32>()
            .is_ok_and(|v| v.iter().all(|x| x.is_finite()));
        if !finite {
            bad = Some(path.to_string());
        }
    });
    bad
}

/// Every float parameter of `module` by its path (the checkpoint key) with its shape.
pub fn param_shapes<M: Module>(module: &M) -> BTreeMap<String, Vec<usize>> {
    let mut out = BTreeMap::new();
    for_each_float(module, |path, dims, _| {
        out.insert(path.to_string(), dims.to_vec());
    });
    out
}

/// Gives every float parameter of `module` an id derived from `salt` and its path (FNV-1a), instead
/// of burn's random per-process ids.
///
/// burn keys optimizer state by parameter id, so a network rebuilt in another process (a resumed
/// training run) must get the same ids for its saved RAdam moments to apply to it again.
pub fn with_path_param_ids<M: Module>(module: M, salt: u64) -> M {
    struct Ids {
        path: Vec<String>,
        salt: u64,
    }
    impl ModuleMapper for Ids {
        fn enter_module(&mut self, name: &str, _container_type: &str) {
            self.path.push(name.to_string());
        }
        fn exit_module(&mut self, _name: &str, _container_type: &str) {
            self.path.pop();
        }
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ self.salt;
            for b in self.path.join(".").bytes() {
                h ^= u64::from(b);
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
            let (_, value, _) = param.consume();
            Param::initialized(ParamId::from(h), value)
        }
    }
    module.map(&mut Ids { path: vec![], salt })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::init::{ParamRng, linear};
    use crate::mlp::MlpConfig;

    #[test]
    fn a_non_finite_weight_is_refused_naming_the_tensor() {
        let device = crate::cpu_device();
        let dir = tempfile::tempdir().unwrap();
        let cfg = MlpConfig {
            d_in: 3,
            d_hidden: 5,
            d_out: 2,
            n_layers: 2,
        };
        for bad in [f32::NAN, f32::INFINITY] {
            let path = dir.path().join("mlp.safetensors");
            let mut mlp = cfg.init(&mut ParamRng::new(1), &device);
            let mut w = crate::check::to_vec("w", mlp.layers[1].weight.val()).unwrap();
            w[3] = bad;
            mlp.layers[1].weight = Param::from_tensor(Tensor::from_data(
                burn::tensor::TensorData::new(w, [5, 2]),
                &device,
            ));
            save(&mlp, &cfg, &path).unwrap();
            let err = load_weights(cfg.init(&mut ParamRng::new(1), &device), &path).unwrap_err();
            let msg = err.to_string();
            assert!(
                matches!(err, NnError::NonFinite { .. })
                    && msg.contains("layers.1.weight")
                    && msg.contains("mlp.safetensors"),
                "{msg}"
            );
        }
    }

    #[test]
    fn round_trip_and_clear_errors() {
        let device = crate::cpu_device();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("mlp.safetensors");
        let cfg = MlpConfig {
            d_in: 3,
            d_hidden: 5,
            d_out: 2,
            n_layers: 2,
        };
        let mlp = cfg.init(&mut ParamRng::new(1), &device);
        save(&mlp, &cfg, &path).unwrap();
        let cfg2: MlpConfig = load_config(&path).unwrap();
        assert_eq!(cfg2, cfg);
        let loaded = load_weights(cfg2.init(&mut ParamRng::new(99), &device), &path).unwrap();
        let x = ParamRng::new(2).normal_tensor([4, 3], 1.0, &device);
        let a = crate::check::to_vec("a", mlp.forward(x.clone()).unwrap()).unwrap();
        let b = crate::check::to_vec("b", loaded.forward(x).unwrap()).unwrap();
        assert_eq!(a, b);
        let shapes = param_shapes(&mlp);
        assert_eq!(shapes.get("layers.0.weight"), Some(&vec![3, 5]), "{shapes:?}");

        // Mismatched config: hidden width 6.
        let other = MlpConfig {
            d_hidden: 6,
            ..cfg.clone()
        }
        .init(&mut ParamRng::new(1), &device);
        let err = load_weights(other, &path).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, NnError::TensorShape { .. }), "{msg}");
        assert!(
            msg.contains("layers.") && msg.contains("[3, 5]") && msg.contains("[3, 6]"),
            "{msg}"
        );

        // Missing tensor: the model has a third layer the file lacks.
        let square = MlpConfig {
            d_in: 3,
            d_hidden: 5,
            d_out: 5,
            n_layers: 2,
        };
        let path_sq = dir.path().join("square.safetensors");
        save(&square.init(&mut ParamRng::new(1), &device), &square, &path_sq).unwrap();
        let deeper = MlpConfig {
            n_layers: 3,
            ..square
        }
        .init(&mut ParamRng::new(1), &device);
        let err = load_weights(deeper, &path_sq).unwrap_err();
        let msg = err.to_string();
        assert!(
            matches!(err, NnError::MissingTensor { .. }) && msg.contains("layers.2"),
            "{msg}"
        );

        // Unexpected tensor: the file has more than the model.
        let lin = linear(&mut ParamRng::new(3), 3, 5, &device);
        let shallow = crate::mlp::Mlp {
            layers: vec![lin],
            d_in: 3,
        };
        let err = load_weights(shallow, &path).unwrap_err();
        assert!(matches!(err, NnError::UnexpectedTensor { .. }), "{err}");

        // No temp files left behind.
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 4, "{names:?}");
    }
}
