//! A training run's networks as the runtime's [`SubtaskPolicy`]: images and vectors in, domain
//! types out, with the run's normalisation applied both ways.
//!
//! [`TrainedPolicy::load`] reads `policy.json`, `normalizers.json` and every network's best
//! checkpoint (see [`crate::bundle`]); each failure names the file and what was expected. Before
//! anything is allocated it checks the statistics (one entry per state/action/... value, finite,
//! std above zero) and every network config (sizes within the limits of `gcda_nn::check`); the
//! weights must be finite. [`TrainedPolicy::load_for`] also refuses a run trained for other image
//! sizes than the camera preset it is asked to run at. [`TrainedProvider`] serves several
//! subtasks' runs to the task sequencer.

use crate::bundle::{
    Architecture, ImageInput, NORMALIZERS_FILE, Normalizers, POLICY_FILE, PolicyManifest, Role, best_weights,
};
use crate::classifier::{ConvClassifier, ConvClassifierConfig};
use crate::gaze::{GazePredictor, GazePredictorConfig};
use crate::global::{GlobalActionConfig, GlobalActionNet};
use crate::local::{LocalActionConfig, LocalActionNet};
use burn::tensor::{Device, Tensor, TensorData};
use gcda_nn::check::to_vec;
use gcda_nn::checkpoint::{load_config, load_weights};
use gcda_nn::norm::{Normalizer, stereo_to_tensor};
use gcda_runtime::{PolicyError, PolicyInput, PolicyOutput, PolicyProvider, SubtaskPolicy};
use gcda_types::{
    Action, ActionType, ArmAction, ArmPose, ArmState, Bimanual, BimanualState, Gaze, HardToReachCase,
    StereoImage, SubtaskId, VisionPreset,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Why a run could not be loaded.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct LoadError {
    /// The file.
    pub path: PathBuf,
    /// What was wrong.
    pub message: String,
}

fn load_err(path: &Path, message: impl Into<String>) -> LoadError {
    LoadError {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, LoadError> {
    let bytes = std::fs::read(path).map_err(|e| load_err(path, format!("cannot read: {e}")))?;
    serde_json::from_slice(&bytes).map_err(|e| load_err(path, format!("invalid JSON: {e}")))
}

enum Net {
    Gaze(Box<GazePredictor>),
    Global(Box<GlobalActionNet>, ImageInput),
    Local(Box<LocalActionNet>),
    Classifier(Box<ConvClassifier>),
}

fn load_net(
    run: &Path,
    name: &str,
    arch: Architecture,
    image: ImageInput,
    device: &Device,
) -> Result<Net, LoadError> {
    let weights = best_weights(run, name);
    if !weights.is_file() {
        let dir = weights.parent().unwrap_or(run);
        let why = if weights.is_dir() {
            format!("network `{name}`'s best checkpoint is a folder, expected a safetensors file")
        } else if let (Ok(_), Err(e)) = (weights.symlink_metadata(), weights.metadata()) {
            format!("network `{name}`'s best checkpoint is a link that cannot be followed: {e}")
        } else if dir.is_dir() {
            format!(
                "network `{name}` has no best checkpoint: its training has not finished an epoch, or it diverged in its first (train it again)"
            )
        } else {
            format!(
                "policy.json lists network `{name}`, but its folder {} is missing",
                dir.display()
            )
        };
        return Err(load_err(&weights, why));
    }
    let wrap = |e: gcda_nn::NnError| load_err(&weights, e.to_string());
    // Config errors name the config file; `validate` runs before `init` allocates anything.
    let config = gcda_nn::checkpoint::config_path(&weights);
    let invalid = |e: crate::PolicyError| load_err(&config, e.to_string());
    // The image policy.json feeds a network must be the one its architecture reads (at the `sim`
    // preset both are 128x72, so no size check would catch a swap).
    let reads = |wanted: ImageInput| -> Result<(), LoadError> {
        if image == wanted {
            return Ok(());
        }
        let show = |i: ImageInput| match i {
            ImageInput::Fovea => "fovea",
            ImageInput::Global => "global",
        };
        Err(load_err(
            &run.join(crate::bundle::POLICY_FILE),
            format!(
                "network `{name}`: field `image` is `{}`, but this network reads the {} image",
                show(image),
                show(wanted)
            ),
        ))
    };
    Ok(match arch {
        Architecture::Gaze => {
            reads(ImageInput::Global)?;
            let cfg: GazePredictorConfig = load_config(&weights).map_err(wrap)?;
            cfg.validate().map_err(invalid)?;
            Net::Gaze(Box::new(
                load_weights(cfg.init(device).map_err(invalid)?, &weights).map_err(wrap)?,
            ))
        }
        Architecture::Global => {
            let cfg: GlobalActionConfig = load_config(&weights).map_err(wrap)?;
            cfg.validate().map_err(invalid)?;
            reads(cfg.image_input())?;
            Net::Global(
                Box::new(load_weights(cfg.init(device).map_err(invalid)?, &weights).map_err(wrap)?),
                image,
            )
        }
        Architecture::Local => {
            reads(ImageInput::Fovea)?;
            let cfg: LocalActionConfig = load_config(&weights).map_err(wrap)?;
            cfg.validate().map_err(invalid)?;
            Net::Local(Box::new(
                load_weights(cfg.init(device).map_err(invalid)?, &weights).map_err(wrap)?,
            ))
        }
        Architecture::Classifier => {
            reads(ImageInput::Fovea)?;
            let cfg: ConvClassifierConfig = load_config(&weights).map_err(wrap)?;
            cfg.validate().map_err(invalid)?;
            Net::Classifier(Box::new(
                load_weights(cfg.init(device).map_err(invalid)?, &weights).map_err(wrap)?,
            ))
        }
    })
}

/// The trained networks of one subtask.
pub struct TrainedPolicy {
    manifest: PolicyManifest,
    norms: Normalizers,
    device: Device,
    gaze: Option<GazePredictor>,
    global: Option<(GlobalActionNet, ImageInput)>,
    local: BTreeMap<usize, Net>,
    atc: Option<ConvClassifier>,
    nsc: Option<ConvClassifier>,
    case: Option<ConvClassifier>,
}

impl std::fmt::Debug for TrainedPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TrainedPolicy")
            .field("manifest", &self.manifest)
            .finish_non_exhaustive()
    }
}

fn image_tensor(img: &StereoImage, device: &Device) -> Result<Tensor<4>, String> {
    let (w, h) = (img.left.width as usize, img.left.height as usize);
    if (img.right.width as usize, img.right.height as usize) != (w, h) {
        return Err("left and right images differ in size".into());
    }
    stereo_to_tensor(&img.left.data, &img.right.data, w, h, device).map_err(|e| e.to_string())
}

fn row(norm: &Normalizer, xs: &[f32], device: &Device) -> Result<Tensor<2>, String> {
    let v = norm.normalize_row(xs).map_err(|e| e.to_string())?;
    let n = v.len();
    Ok(Tensor::from_data(TensorData::new(v, [1, n]), device))
}

fn host(what: &str, t: Tensor<2>) -> Result<Vec<f32>, String> {
    to_vec(what, t).map_err(|e| e.to_string())
}

fn argmax(xs: &[f32]) -> usize {
    xs.iter()
        .enumerate()
        .fold(
            (0, f32::NEG_INFINITY),
            |acc, (i, &v)| if v > acc.1 { (i, v) } else { acc },
        )
        .0
}

/// Decodes a (denormalised) 20-d state. A non-finite output becomes a state holding NaN, not an
/// error, so that the runtime's safety filter sees it, holds and reports it.
fn state_of(xs: &[f32]) -> BimanualState {
    BimanualState::decode(xs).unwrap_or_else(|_| {
        let arm = ArmState {
            pose: ArmPose {
                position_m: [f32::NAN; 3],
                euler_rad: [0.0; 3],
            },
            gripper: f32::NAN,
        };
        Bimanual::new(arm, arm)
    })
}

/// Decodes a (denormalised) 14-d action; non-finite values become a NaN action (see [`state_of`]).
fn action_of(xs: &[f32]) -> Action {
    Action::decode(xs).unwrap_or_else(|_| {
        let arm = ArmAction {
            delta_position_m: [f32::NAN; 3],
            delta_euler_rad: [0.0; 3],
            delta_gripper: f32::NAN,
        };
        Bimanual::new(arm, arm)
    })
}

impl TrainedPolicy {
    /// Loads the run directory `run` (one subtask's `gcda train` output) on `device`.
    pub fn load(run: &Path, device: &Device) -> Result<Self, LoadError> {
        Self::load_networks(run, device, true)
    }

    /// [`Self::load_for`] of a run that may hold the gaze predictor alone (`gcda train --only
    /// gaze`): what evaluating a gaze predictor needs. Every network it holds is checked as
    /// [`Self::load_for`] checks it; the policy is not for running a subtask.
    pub fn load_gaze_for(run: &Path, preset: &VisionPreset, device: &Device) -> Result<Self, LoadError> {
        let p = Self::load_networks(run, device, false)?;
        p.check_preset(run, preset)
    }

    /// Loads `run`'s networks; with `complete`, refuses a run that lacks a network its subtask
    /// needs (the gaze predictor is always needed).
    fn load_networks(run: &Path, device: &Device, complete: bool) -> Result<Self, LoadError> {
        let manifest: PolicyManifest = read_json(&run.join(POLICY_FILE))?;
        let norms_path = run.join(NORMALIZERS_FILE);
        let norms: Normalizers = read_json(&norms_path)?;
        norms.validate().map_err(|m| load_err(&norms_path, m))?;
        normalizers_match_training(run, &norms).map_err(|m| load_err(&norms_path, m))?;
        let mut p = Self {
            manifest: manifest.clone(),
            norms,
            device: device.clone(),
            gaze: None,
            global: None,
            local: BTreeMap::new(),
            atc: None,
            nsc: None,
            case: None,
        };
        for (i, n) in manifest.networks.iter().enumerate() {
            // A checkpoint name is one folder under `models/`, never a path out of the run.
            let plain =
                !n.name.is_empty() && n.name != ".." && n.name != "." && !n.name.contains(['/', '\\']);
            if !plain {
                return Err(load_err(
                    &run.join(POLICY_FILE),
                    format!(
                        "networks[{i}].name `{}` is not a folder name under models/",
                        n.name
                    ),
                ));
            }
            let net = load_net(run, &n.name, n.architecture, n.image, device)?;
            let mismatch = || {
                load_err(
                    &best_weights(run, &n.name),
                    format!("role {:?} does not fit architecture {:?}", n.role, n.architecture),
                )
            };
            match (n.role, net) {
                (Role::Gaze, Net::Gaze(g)) => p.gaze = Some(*g),
                (Role::Global, Net::Global(g, img)) => p.global = Some((*g, img)),
                (Role::Local(case), net @ (Net::Local(_) | Net::Global(..))) => {
                    p.local.insert(case.index(), net);
                }
                (Role::Atc, Net::Classifier(c)) => p.atc = Some(*c),
                (Role::Nsc, Net::Classifier(c)) => p.nsc = Some(*c),
                (Role::Case, Net::Classifier(c)) => p.case = Some(*c),
                _ => return Err(mismatch()),
            }
        }
        let spec = manifest.subtask.spec();
        let missing = |what: &str| {
            load_err(
                &run.join(POLICY_FILE),
                format!(
                    "subtask `{}` needs a {what} network; the run has none (trained with --only?)",
                    manifest.subtask.name()
                ),
            )
        };
        let Some(gaze) = &p.gaze else {
            return Err(missing("gaze"));
        };
        // The gaze enters the networks as pixels over half the raw image (what training
        // writes): any other statistics move every gaze input.
        let want = Normalizers::gaze_for_raw(gaze.raw_wh);
        if p.norms.gaze != want {
            return Err(load_err(
                &norms_path,
                format!(
                    "gaze: mean {:?} and std {:?}, expected both {:?} (half the gaze predictor's {}x{} raw image)",
                    p.norms.gaze.mean, p.norms.gaze.std, want.mean, gaze.raw_wh[0], gaze.raw_wh[1]
                ),
            ));
        }
        if !complete {
            return Ok(p);
        }
        if spec.has_global() && p.global.is_none() {
            return Err(missing("global-action"));
        }
        if spec.has_local() && p.local.is_empty() {
            return Err(missing("local-action"));
        }
        if spec.needs_atc && p.atc.is_none() {
            return Err(missing("ATC"));
        }
        if spec.needs_nsc && p.nsc.is_none() {
            return Err(missing("NSC"));
        }
        Ok(p)
    }

    /// [`Self::load`], refusing a run whose networks were built for other image sizes than the
    /// camera preset `preset` gives them (raw image, global image, fovea): a run trained at `sim`
    /// cannot run at `paper`. The error names the run directory, the preset it was trained at
    /// (from its `manifest.json`) and the one asked for.
    pub fn load_for(run: &Path, preset: &VisionPreset, device: &Device) -> Result<Self, LoadError> {
        Self::load(run, device)?.check_preset(run, preset)
    }

    /// `self` (loaded from `run`) if its networks fit `preset`'s image sizes ([`Self::load_for`]).
    fn check_preset(self, run: &Path, preset: &VisionPreset) -> Result<Self, LoadError> {
        if let Some(detail) = self.preset_mismatch(preset) {
            let trained = trained_preset(run);
            // A manifest that names the asked-for preset while a checkpoint disagrees with it
            // means a checkpoint does not belong to this run.
            let message = if trained == preset.name {
                format!(
                    "its manifest.json says preset `{trained}`, but {detail}: a checkpoint of another preset is in this run directory"
                )
            } else {
                format!(
                    "trained at preset `{trained}` but asked to run at preset `{}`: {detail}; run it with the preset it was trained at or train at `{}`",
                    preset.name, preset.name
                )
            };
            return Err(load_err(run, message));
        }
        Ok(self)
    }

    /// The first image size a network expects that `preset` does not give it, as text.
    fn preset_mismatch(&self, preset: &VisionPreset) -> Option<String> {
        let wh = |r: gcda_types::Resolution| [r.width as usize, r.height as usize];
        let input = |image: ImageInput| match image {
            ImageInput::Fovea => ("fovea", wh(preset.fovea)),
            ImageInput::Global => ("global image", wh(preset.global)),
        };
        let mut checks = Vec::new();
        if let Some(g) = &self.gaze {
            checks.push(("gaze predictor", "raw image", g.raw_wh, wh(preset.raw)));
            checks.push(("gaze predictor", "global image", g.image_wh, wh(preset.global)));
        }
        if let Some((g, image)) = &self.global {
            let (what, want) = input(*image);
            checks.push(("global-action network", what, g.image_wh, want));
        }
        for net in self.local.values() {
            match net {
                Net::Local(l) => checks.push(("local-action network", "fovea", l.fovea_wh, wh(preset.fovea))),
                Net::Global(g, image) => {
                    let (what, want) = input(*image);
                    checks.push(("local-action network", what, g.image_wh, want));
                }
                _ => {}
            }
        }
        for c in [&self.atc, &self.nsc, &self.case].into_iter().flatten() {
            checks.push(("classifier", "fovea", c.fovea_wh, wh(preset.fovea)));
        }
        checks
            .into_iter()
            .find(|(_, _, trained, want)| trained != want)
            .map(|(net, what, trained, want)| {
                format!(
                    "its {net} takes a {what} of {}x{}, preset `{}` gives {}x{}",
                    trained[0], trained[1], preset.name, want[0], want[1]
                )
            })
    }

    /// Untrained networks of `subtask` for `method` at `preset` (freshly initialised, identity
    /// normalisation): what latency benchmarks run, since the weights do not change the cost.
    pub fn fresh(
        subtask: SubtaskId,
        method: crate::Method,
        preset: crate::method::Preset,
        device: &Device,
    ) -> Result<Self, crate::PolicyError> {
        use crate::method::{LocalNetConfig, NetworkPlan};
        let plan = NetworkPlan::new(subtask, method, preset, subtask.spec().uses_force_torque);
        let id = Normalizer::identity;
        let norms = Normalizers {
            state: id(20),
            goal: None,
            action: id(14),
            relative_goal: id(20),
            force_torque: id(6),
            gaze: Normalizers::gaze_for_raw(plan.gaze.raw_wh),
            trajectory: None,
            gripper_action: Default::default(),
        };
        let mut local = BTreeMap::new();
        if let Some(cfg) = plan.local {
            let net = match cfg {
                LocalNetConfig::Reactive(c) => Net::Local(Box::new(c.init(device)?)),
                LocalNetConfig::Trajectory(c) => Net::Global(Box::new(c.init(device)?), ImageInput::Fovea),
            };
            local.insert(HardToReachCase::Normal.index(), net);
        }
        let global = plan
            .global
            .map(|cfg| cfg.init(device).map(|g| (g, cfg.image_input())))
            .transpose()?;
        Ok(Self {
            manifest: PolicyManifest {
                task: String::new(),
                subtask,
                method,
                networks: vec![],
            },
            norms,
            device: device.clone(),
            gaze: Some(plan.gaze.init(device)?),
            global,
            local,
            atc: plan.atc.map(|c| c.init(device)).transpose()?,
            nsc: plan.nsc.map(|c| c.init(device)).transpose()?,
            case: None,
        })
    }

    /// The subtask these networks were trained for.
    pub fn subtask(&self) -> SubtaskId {
        self.manifest.subtask
    }

    /// The run's manifest.
    pub fn manifest(&self) -> &PolicyManifest {
        &self.manifest
    }

    fn classify(&self, net: &ConvClassifier, fovea: &StereoImage) -> Result<usize, String> {
        let logits = net
            .forward(image_tensor(fovea, &self.device)?)
            .map_err(|e| e.to_string())?;
        Ok(argmax(&host("logits", logits)?))
    }

    fn run_global(
        &self,
        net: &GlobalActionNet,
        image: ImageInput,
        input: &PolicyInput<'_>,
    ) -> Result<PolicyOutput, String> {
        let img = match image {
            ImageInput::Fovea => input.fovea,
            ImageInput::Global => input.global,
        };
        let state = input.state.encode();
        let state_t = net
            .use_state
            .then(|| row(&self.norms.state, &state, &self.device))
            .transpose()?;
        let gaze_t = net
            .use_gaze
            .then(|| row(&self.norms.gaze, &input.gaze.encode(), &self.device))
            .transpose()?;
        let out = net
            .forward(image_tensor(img, &self.device)?, state_t, gaze_t, None)
            .map_err(|e| e.to_string())?;
        let goal_raw = match &out.goal {
            Some(g) => Some(
                self.norms
                    .goal()
                    .denormalize_row(&host("goal", g.clone())?)
                    .map_err(|e| e.to_string())?,
            ),
            None => None,
        };
        let goal = goal_raw.as_deref().map(state_of);
        if let Some(action) = out.action {
            let target = self
                .norms
                .action
                .denormalize_row(&host("action", action)?)
                .map_err(|e| e.to_string())?;
            let a = self.norms.gripper_action.decode(&state, &target);
            return Ok(PolicyOutput::Step {
                goal,
                action: action_of(&a),
            });
        }
        let (Some(traj), Some(&n)) = (out.trajectory, out.layout_lengths.first()) else {
            return Err("the network returned neither a trajectory nor an action".into());
        };
        let [_, l, d] = traj.dims();
        let flat = to_vec("trajectory", traj.reshape([l, d])).map_err(|e| e.to_string())?;
        // Goal-conditioned: rows 0 .. n-1 are s_{t+1} .. s_{T-1} (row j is n-1-j steps before the
        // goal), the goal is s_T. NoGC: rows 0 .. n are s_{t+1} .. s_T and the last stands in for
        // the goal.
        let rows = if goal.is_some() { n.saturating_sub(1) } else { n };
        let mut states = Vec::with_capacity(n);
        for (j, r) in flat.chunks(d).take(rows).enumerate() {
            let s = self
                .norms
                .denormalize_trajectory_state(r, goal_raw.as_deref(), n - 1 - j)?;
            states.push(state_of(&s));
        }
        let goal = match goal {
            Some(g) => {
                states.push(g);
                g
            }
            None => *states.last().ok_or("empty trajectory")?,
        };
        Ok(PolicyOutput::Trajectory { goal, states })
    }
}

/// The training configuration `gcda train` recorded in the run's `manifest.json` (`config`), or
/// `None` where the run has none (a run assembled by hand).
fn training_config(run: &Path) -> Option<serde_json::Value> {
    std::fs::read(run.join("manifest.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .map(|v| v["config"].clone())
}

/// The normalizers' choices must be those the run's training configuration (`manifest.json`'s
/// `config`) records: another gripper form, goal or trajectory statistics would decode every
/// output differently. Settings the manifest does not record (older runs, runs assembled by
/// hand) are not compared.
fn normalizers_match_training(run: &Path, norms: &Normalizers) -> Result<(), String> {
    let Some(config) = training_config(run) else {
        return Ok(());
    };
    let gripper = serde_json::to_value(norms.gripper_action).map_err(|e| e.to_string())?;
    let checks = [
        (
            "gripper_action",
            "gripper_action",
            gripper.as_str().unwrap_or("").to_string(),
        ),
        (
            "goal_statistics",
            "goal",
            if norms.goal.is_some() {
                "goal-frames"
            } else {
                "all-frames"
            }
            .to_string(),
        ),
        (
            "trajectory_statistics",
            "trajectory",
            if norms.trajectory.is_some() {
                "goal-relative"
            } else {
                "absolute"
            }
            .to_string(),
        ),
    ];
    for (key, field, have) in checks {
        if let Some(want) = config[key].as_str()
            && want != have
        {
            return Err(format!(
                "field `{field}` means `{have}`, but manifest.json's `config.{key}` is `{want}`: these normalizers are not this run's"
            ));
        }
    }
    Ok(())
}

/// The network preset `gcda train` recorded in the run's `manifest.json` (`config.preset`), or
/// `unknown` where the run has none.
fn trained_preset(run: &Path) -> String {
    training_config(run)
        .and_then(|c| c["preset"].as_str().map(str::to_string))
        .unwrap_or_else(|| "unknown".into())
}

fn fail(stage: &'static str) -> impl Fn(String) -> PolicyError {
    move |m| PolicyError::new(stage, m)
}

impl SubtaskPolicy for TrainedPolicy {
    fn gaze(&mut self, global: &StereoImage) -> Result<Gaze, PolicyError> {
        let net = self
            .gaze
            .as_ref()
            .ok_or_else(|| PolicyError::new("gaze", "no gaze predictor"))?;
        let t = image_tensor(global, &self.device).map_err(fail("gaze"))?;
        let g = net
            .predict_px(t)
            .map_err(|e| PolicyError::new("gaze", e.to_string()))?;
        g.into_iter()
            .next()
            .ok_or_else(|| PolicyError::new("gaze", "empty output"))
    }

    fn action_type(&mut self, fovea: &StereoImage) -> Result<ActionType, PolicyError> {
        let net = self
            .atc
            .as_ref()
            .ok_or_else(|| PolicyError::new("atc", "no ATC"))?;
        Ok(match self.classify(net, fovea).map_err(fail("atc"))? {
            0 => ActionType::Global,
            _ => ActionType::Local,
        })
    }

    fn global(&mut self, input: &PolicyInput<'_>) -> Result<PolicyOutput, PolicyError> {
        let (net, image) = self
            .global
            .as_ref()
            .ok_or_else(|| PolicyError::new("global", "no global-action network"))?;
        self.run_global(net, *image, input).map_err(fail("global"))
    }

    fn local(&mut self, case: HardToReachCase, input: &PolicyInput<'_>) -> Result<PolicyOutput, PolicyError> {
        let net = self
            .local
            .get(&case.index())
            .or_else(|| self.local.get(&HardToReachCase::Normal.index()))
            .ok_or_else(|| PolicyError::new("local", format!("no local-action network for {case:?}")))?;
        match net {
            Net::Local(net) => {
                let ft = net
                    .force_torque
                    .then(|| {
                        row(
                            &self.norms.force_torque,
                            &input.force_torque.encode(),
                            &self.device,
                        )
                    })
                    .transpose()
                    .map_err(fail("local"))?;
                let out = net
                    .forward(
                        image_tensor(input.fovea, &self.device).map_err(fail("local"))?,
                        ft,
                    )
                    .map_err(|e| PolicyError::new("local", e.to_string()))?;
                let target = host("action", out.action)
                    .and_then(|v| self.norms.action.denormalize_row(&v).map_err(|e| e.to_string()))
                    .map_err(fail("local"))?;
                let a = self.norms.gripper_action.decode(&input.state.encode(), &target);
                let goal = match out.relative_goal {
                    Some(g) => {
                        let rel = host("relative goal", g)
                            .and_then(|v| {
                                self.norms
                                    .relative_goal
                                    .denormalize_row(&v)
                                    .map_err(|e| e.to_string())
                            })
                            .map_err(fail("local"))?;
                        let s: Vec<f32> = input
                            .state
                            .encode()
                            .iter()
                            .zip(&rel)
                            .map(|(a, b)| a + b)
                            .collect();
                        Some(state_of(&s))
                    }
                    None => None,
                };
                Ok(PolicyOutput::Step {
                    goal,
                    action: action_of(&a),
                })
            }
            Net::Global(net, image) => self.run_global(net, *image, input).map_err(fail("local")),
            _ => Err(PolicyError::new("local", "not an action network")),
        }
    }

    fn next_step(&mut self, fovea: &StereoImage) -> Result<bool, PolicyError> {
        let net = self
            .nsc
            .as_ref()
            .ok_or_else(|| PolicyError::new("nsc", "no NSC"))?;
        Ok(self.classify(net, fovea).map_err(fail("nsc"))? == 1)
    }

    fn hard_to_reach_case(&mut self, fovea: &StereoImage) -> Result<HardToReachCase, PolicyError> {
        let Some(net) = self.case.as_ref() else {
            return Ok(HardToReachCase::Normal);
        };
        let i = self.classify(net, fovea).map_err(fail("case"))?;
        Ok(HardToReachCase::ALL
            .get(i)
            .copied()
            .unwrap_or(HardToReachCase::Normal))
    }
}

/// Several subtasks' trained policies for the task sequencer.
#[derive(Debug, Default)]
pub struct TrainedProvider {
    policies: BTreeMap<SubtaskId, TrainedPolicy>,
}

impl TrainedProvider {
    /// A provider of already-built policies.
    pub fn from_policies(policies: Vec<TrainedPolicy>) -> Self {
        Self {
            policies: policies.into_iter().map(|p| (p.subtask(), p)).collect(),
        }
    }

    /// Loads every run directory in `runs`; two runs of the same subtask are an error.
    pub fn load(runs: &[PathBuf], device: &Device) -> Result<Self, LoadError> {
        Self::load_runs(runs, None, device)
    }

    /// [`Self::load`], refusing a run trained for other image sizes than `preset`'s (see
    /// [`TrainedPolicy::load_for`]).
    pub fn load_for(runs: &[PathBuf], preset: &VisionPreset, device: &Device) -> Result<Self, LoadError> {
        Self::load_runs(runs, Some(preset), device)
    }

    fn load_runs(
        runs: &[PathBuf],
        preset: Option<&VisionPreset>,
        device: &Device,
    ) -> Result<Self, LoadError> {
        let mut policies = BTreeMap::new();
        for run in runs {
            let p = match preset {
                Some(preset) => TrainedPolicy::load_for(run, preset, device)?,
                None => TrainedPolicy::load(run, device)?,
            };
            if policies.insert(p.subtask(), p).is_some() {
                return Err(load_err(run, "a second run of the same subtask"));
            }
        }
        Ok(Self { policies })
    }

    /// The subtasks it can run.
    pub fn subtasks(&self) -> Vec<SubtaskId> {
        self.policies.keys().copied().collect()
    }
}

impl PolicyProvider for TrainedProvider {
    fn policy(&mut self, subtask: SubtaskId) -> Result<&mut dyn SubtaskPolicy, PolicyError> {
        self.policies
            .get_mut(&subtask)
            .map(|p| p as &mut dyn SubtaskPolicy)
            .ok_or_else(|| {
                PolicyError::new(
                    "provider",
                    format!("no trained models for subtask `{}`", subtask.name()),
                )
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bundle::NetworkEntry;
    use crate::method::{LocalNetConfig, Preset};
    use crate::{Method, STATE_DIM};
    use gcda_nn::checkpoint::{config_path, save};

    fn put<M: burn::module::Module, C: serde::Serialize>(run: &Path, name: &str, module: M, config: &C) {
        let weights = best_weights(run, name);
        std::fs::create_dir_all(weights.parent().unwrap()).unwrap();
        save(&module, config, &weights).unwrap();
    }

    /// Untrained sim-preset PickCoin networks (gaze, global, local, ATC) written as a run directory.
    fn write_run(run: &Path) {
        let device = gcda_nn::cpu_device();
        let gaze = GazePredictorConfig::sim();
        put(run, "gaze", gaze.init(&device).unwrap(), &gaze);
        let global = Method::GcDa.global_config(Preset::Sim);
        put(run, "global", global.init(&device).unwrap(), &global);
        let LocalNetConfig::Reactive(local) = Method::GcDa.local_config(Preset::Sim, false) else {
            panic!("GC-DA's local network is reactive");
        };
        put(run, "local", local.init(&device).unwrap(), &local);
        let atc = ConvClassifierConfig::sim(2);
        put(run, "atc", atc.init(&device).unwrap(), &atc);
        let entry = |name: &str, role, architecture, image| NetworkEntry {
            name: name.into(),
            role,
            architecture,
            image,
        };
        let manifest = PolicyManifest {
            task: "pick-coin".into(),
            subtask: SubtaskId::PickCoin,
            method: Method::GcDa,
            networks: vec![
                entry("gaze", Role::Gaze, Architecture::Gaze, ImageInput::Global),
                entry("global", Role::Global, Architecture::Global, ImageInput::Fovea),
                entry(
                    "local",
                    Role::Local(HardToReachCase::Normal),
                    Architecture::Local,
                    ImageInput::Fovea,
                ),
                entry("atc", Role::Atc, Architecture::Classifier, ImageInput::Fovea),
            ],
        };
        let id = Normalizer::identity;
        let norms = Normalizers {
            state: id(STATE_DIM),
            goal: None,
            action: id(14),
            relative_goal: id(STATE_DIM),
            force_torque: id(6),
            // Half the sim raw image (512x288), as training writes it.
            gaze: Normalizer::from_stats(
                vec![256.0, 144.0, 256.0, 144.0],
                vec![256.0, 144.0, 256.0, 144.0],
                1e-3,
            )
            .unwrap(),
            trajectory: None,
            gripper_action: Default::default(),
        };
        std::fs::write(run.join(POLICY_FILE), serde_json::to_vec(&manifest).unwrap()).unwrap();
        std::fs::write(run.join(NORMALIZERS_FILE), serde_json::to_vec(&norms).unwrap()).unwrap();
        std::fs::write(run.join("manifest.json"), br#"{"config": {"preset": "sim"}}"#).unwrap();
    }

    fn edit_json(path: &Path, f: impl FnOnce(&mut serde_json::Value)) {
        let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
        f(&mut v);
        std::fs::write(path, serde_json::to_vec(&v).unwrap()).unwrap();
    }

    fn load_error(run: &Path) -> String {
        match TrainedPolicy::load_for(run, &VisionPreset::SIM, &gcda_nn::cpu_device()) {
            Ok(_) => panic!("{} loaded", run.display()),
            Err(e) => e.to_string(),
        }
    }

    /// A run trained at `sim` is refused at `paper`, naming the run and both presets.
    #[test]
    fn a_run_is_refused_at_another_preset_than_it_was_trained_at() {
        let tmp = tempfile::tempdir().unwrap();
        let run = tmp.path().join("coin-run");
        write_run(&run);
        let device = gcda_nn::cpu_device();
        TrainedPolicy::load_for(&run, &VisionPreset::SIM, &device).unwrap();
        let err = TrainedProvider::load_for(std::slice::from_ref(&run), &VisionPreset::PAPER, &device)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("coin-run")
                && err.contains("trained at preset `sim`")
                && err.contains("preset `paper`")
                && err.contains("1280x720"),
            "{err}"
        );
    }

    /// normalizers.json whose gripper form or statistics differ from what manifest.json records
    /// is refused, naming the field and the setting.
    #[test]
    fn normalizers_of_another_training_configuration_are_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let run = tmp.path().join("run");
        write_run(&run);
        std::fs::write(
            run.join("manifest.json"),
            br#"{"config": {"preset": "sim", "gripper_action": "delta", "goal_statistics": "all-frames", "trajectory_statistics": "absolute"}}"#,
        )
        .unwrap();
        TrainedPolicy::load_for(&run, &VisionPreset::SIM, &gcda_nn::cpu_device()).unwrap();
        edit_json(&run.join(NORMALIZERS_FILE), |v| {
            v["gripper_action"] = "absolute".into()
        });
        let e = load_error(&run);
        assert!(
            e.contains("normalizers.json") && e.contains("`config.gripper_action` is `delta`"),
            "{e}"
        );
        edit_json(&run.join(NORMALIZERS_FILE), |v| {
            v.as_object_mut().unwrap().remove("gripper_action");
            v["goal"] = v["state"].clone();
        });
        let e = load_error(&run);
        assert!(e.contains("field `goal` means `goal-frames`"), "{e}");
    }

    /// policy.json feeding a network the other image (both 128x72 at `sim`) is refused, naming
    /// the network and the field.
    #[test]
    fn a_network_fed_the_other_image_is_refused() {
        let tmp = tempfile::tempdir().unwrap();
        for (index, name) in [(1, "global"), (3, "atc"), (0, "gaze")] {
            let run = tmp.path().join(name);
            write_run(&run);
            edit_json(&run.join(POLICY_FILE), |v| {
                let flipped = if v["networks"][index]["image"] == "fovea" {
                    "global"
                } else {
                    "fovea"
                };
                v["networks"][index]["image"] = flipped.into();
            });
            let e = load_error(&run);
            assert!(
                e.contains("policy.json") && e.contains(&format!("network `{name}`: field `image`")),
                "{e}"
            );
        }
    }

    /// `normalizers.json` entries that do not fit the state/action widths, or whose std is
    /// not a positive finite number, are refused naming the file and field.
    #[test]
    fn normalizers_that_do_not_fit_the_networks_are_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let base = tmp.path().join("base");
        write_run(&base);
        type Edit = fn(&mut serde_json::Value);
        let cases: [(&str, Edit, &str); 6] = [
            (
                "state",
                |v| drop(v["state"]["mean"].as_array_mut().unwrap().pop()),
                "state",
            ),
            (
                "action",
                |v| {
                    v["action"]["std"]
                        .as_array_mut()
                        .unwrap()
                        .extend([1.0.into(), 1.0.into()])
                },
                "action",
            ),
            (
                "negative",
                |v| v["action"]["std"][3] = (-1.0).into(),
                "std[3] is -1",
            ),
            ("zero", |v| v["gaze"]["std"][0] = 0.0.into(), "std[0] is 0"),
            (
                "gaze-mean",
                |v| v["gaze"]["mean"] = serde_json::json!([0.0, 0.0, 0.0, 0.0]),
                "half the gaze predictor's 512x288 raw image",
            ),
            (
                "goal",
                |v| v["goal"] = serde_json::json!({"mean": vec![0.0; 19], "std": vec![1.0; 19]}),
                "goal",
            ),
        ];
        for (name, edit, want) in cases {
            let run = tmp.path().join(name);
            copy_dir(&base, &run);
            edit_json(&run.join(NORMALIZERS_FILE), edit);
            let err = load_error(&run);
            assert!(
                err.contains(NORMALIZERS_FILE) && err.contains(want),
                "{name}: {err}"
            );
        }
    }

    /// A NaN weight is refused naming the file and tensor; a hidden width of 10^9 is
    /// refused naming the config file and field before anything is allocated.
    #[test]
    fn non_finite_weights_and_oversized_configs_are_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let run = tmp.path().join("nan");
        write_run(&run);
        let weights = best_weights(&run, "atc");
        let mut bytes = std::fs::read(&weights).unwrap();
        let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
        let (tensor, info) = header
            .as_object()
            .unwrap()
            .iter()
            .find(|(k, _)| *k != "__metadata__")
            .unwrap();
        let start = 8 + n + info["data_offsets"][0].as_u64().unwrap() as usize;
        bytes[start..start + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        std::fs::write(&weights, bytes).unwrap();
        let err = load_error(&run);
        assert!(
            err.contains("atc") && err.contains(tensor.as_str()) && err.contains("NaN"),
            "{err}"
        );

        let run = tmp.path().join("wide");
        write_run(&run);
        edit_json(&config_path(&best_weights(&run, "global")), |v| {
            v["mlp"]["d_hidden"] = 1_000_000_000u64.into();
        });
        let err = load_error(&run);
        assert!(
            err.contains("best.json") && err.contains("d_hidden") && err.contains("1000000000"),
            "{err}"
        );
    }

    fn copy_dir(src: &Path, dst: &Path) {
        std::fs::create_dir_all(dst).unwrap();
        for e in std::fs::read_dir(src).unwrap() {
            let e = e.unwrap();
            if e.file_type().unwrap().is_dir() {
                copy_dir(&e.path(), &dst.join(e.file_name()));
            } else {
                std::fs::copy(e.path(), dst.join(e.file_name())).unwrap();
            }
        }
    }
}
