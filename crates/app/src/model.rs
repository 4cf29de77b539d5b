//! The learned simulator: features, normalisation and the GNS, with everything a rollout
//! needs saved in a run directory (`model.json` + weights), and one rollout step.
//!
//! A step (Sanchez-Gonzalez et al. 2020, sec. 2): build the graph of the last
//! `input_frames` positions, predict the normalised acceleration, denormalise it and
//! integrate with semi-implicit Euler in frame units, `v' = v + a`, `x' = x + v'`
//! (minimum-image velocity, positions wrapped back into a periodic box).

use std::path::Path;

use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::prelude::*;
use serde::{Deserialize, Serialize};

use mrflow_graphs::{Capacity, GraphsTuple, HostGraph, PeriodicBox};
use mrflow_layers::featurize::{Features, Normaliser};
use mrflow_layers::{
    DecoderKind, FusedGns, Gns, GnsConfig, GnsOutput, fused, gaussian_nll, masked_mse,
};

use crate::data::loader::rollout_graph;
use crate::data::window::periodic_box;
use crate::data::{DatasetMeta, Normalisation};
use crate::dataset::write_atomic;

/// Name of the model description in a run directory.
pub const MODEL_JSON: &str = "model.json";
/// Format tag of `model.json`.
pub const MODEL_FORMAT: &str = "mrflow-model-v1";

/// What a rollout needs besides the weights (`model.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// Always [`MODEL_FORMAT`].
    pub format: String,
    /// The network.
    pub gns: GnsConfig,
    /// The input features.
    pub features: Features,
    /// The normalisation the network was trained with.
    pub normaliser: Normaliser,
    /// The training split's statistics (before combining with the noise).
    pub stats: Normalisation,
    /// Training noise (frame units).
    pub noise_std: f64,
    /// Input frames per prediction.
    pub input_frames: usize,
    /// The dataset's metadata (box, frame time, radius, force).
    pub meta: DatasetMeta,
    /// Edges per real node seen in training (sizes rollout capacities).
    pub edges_per_node: f64,
}

impl ModelSpec {
    /// Reads `model.json` from a run directory.
    ///
    /// # Errors
    /// When the file is missing, malformed or of another format (naming it).
    pub fn read(run: &Path) -> Result<Self> {
        let path = run.join(MODEL_JSON);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let spec: Self =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        if spec.format != MODEL_FORMAT {
            bail!(
                "{}: format {:?}, expected {MODEL_FORMAT:?}",
                path.display(),
                spec.format
            );
        }
        Ok(spec)
    }

    /// Writes `model.json` atomically.
    ///
    /// # Errors
    /// I/O errors, naming the file.
    pub fn write(&self, run: &Path) -> Result<()> {
        let path = run.join(MODEL_JSON);
        let text = serde_json::to_string_pretty(self)?;
        write_atomic(&path, |w| {
            std::io::Write::write_all(w, text.as_bytes())?;
            Ok(())
        })
    }
}

/// How a rollout evaluates the network.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Engine {
    /// `fused` on the flex CPU device, `burn` elsewhere.
    #[default]
    Auto,
    /// Burn's tensor operations, on any device.
    Burn,
    /// The encoder and processor fused tile by tile on the CPU
    /// ([`mrflow_layers::fused`]); the flex device only.
    Fused,
}

impl Engine {
    /// Whether a rollout on `device` takes the fused path.
    ///
    /// # Errors
    /// `fused` on a device other than flex.
    pub fn fused_on(self, device: &Device) -> Result<bool> {
        match self {
            Self::Auto => Ok(fused::supports(device)),
            Self::Burn => Ok(false),
            Self::Fused if fused::supports(device) => Ok(true),
            Self::Fused => bail!("the fused engine runs on the flex CPU device, not on {device:?}"),
        }
    }
}

/// A model with its features and normalisation.
#[derive(Debug)]
pub struct LearnedSimulator {
    /// The description.
    pub spec: ModelSpec,
    /// The network.
    pub model: Gns,
    /// How rollouts evaluate the network (default: [`Engine::Auto`]).
    pub engine: Engine,
    bx: PeriodicBox,
}

impl LearnedSimulator {
    /// Fresh weights on `device` (seeded by the caller through `device.seed`).
    ///
    /// # Errors
    /// When the configuration or the box is invalid.
    pub fn new(spec: ModelSpec, device: &Device) -> Result<Self> {
        spec.gns.validate().context("model configuration")?;
        let bx = periodic_box(&spec.meta)?;
        let model = spec.gns.init(
            spec.features.node_width(),
            spec.features.edge_width(),
            spec.meta.dim,
            device,
        );
        Ok(Self {
            spec,
            model,
            engine: Engine::default(),
            bx,
        })
    }

    /// The model of a run directory: `model.json` and the weights in `weights`.
    ///
    /// # Errors
    /// When a file is missing or does not match the description.
    pub fn load(run: &Path, weights: &Path, device: &Device) -> Result<Self> {
        let spec = ModelSpec::read(run)?;
        let mut sim = Self::new(spec, device)?;
        let bytes =
            std::fs::read(weights).with_context(|| format!("reading {}", weights.display()))?;
        let record =
            burn::store::ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
                .map_err(|e| anyhow::anyhow!("{}: not a weights file: {e:?}", weights.display()))?;
        sim.model = sim.model.try_load_record(record).map_err(|e| {
            anyhow::anyhow!(
                "{}: weights do not fit model.json: {e:?}",
                weights.display()
            )
        })?;
        Ok(sim)
    }

    /// The box.
    pub fn periodic_box(&self) -> &PeriodicBox {
        &self.bx
    }

    /// The network's output for a graph (normalised acceleration).
    pub fn predict(&self, g: &GraphsTuple) -> GnsOutput {
        self.predict_with(&self.model, g)
    }

    /// [`LearnedSimulator::predict`] with other weights of the same network (the
    /// inference copy a rollout takes with `valid()`).
    fn predict_with(&self, model: &Gns, g: &GraphsTuple) -> GnsOutput {
        let f = &self.spec.features;
        let nodes = f.nodes(g, &self.spec.normaliser);
        let edges = f.edges(g);
        model.forward(nodes, edges, g.senders.clone(), g.receivers.clone())
    }

    /// Training loss of a graph with a target: masked MSE of the normalised acceleration
    /// (mean decoder) or the masked Gaussian negative log-likelihood.
    ///
    /// # Panics
    /// When the graph has no target acceleration (a programming error).
    pub fn loss(&self, g: &GraphsTuple) -> Tensor<1> {
        let out = self.predict(g);
        let target = self.spec.normaliser.normalise_acceleration(
            g.target_acceleration
                .clone()
                .expect("a training graph carries its target"),
        );
        match (self.spec.gns.decoder, out.cholesky) {
            (DecoderKind::Gaussian, Some(raw)) => {
                gaussian_nll(out.mean, raw, target, g.node_mask.clone())
            }
            _ => masked_mse(out.mean, target, g.node_mask.clone()),
        }
    }

    /// A node and edge capacity for `n` particles with room for edges to grow.
    pub fn rollout_capacity(&self, n: usize) -> Capacity {
        Capacity::with_headroom(
            n,
            (n as f64 * self.spec.edges_per_node).ceil() as usize,
            1.5,
        )
    }

    /// Rolls out `steps` steps from `history` (`[input_frames, n, dim]`, oldest first) and
    /// returns the predicted positions `[steps, n, dim]`; `on_step` sees each step's index.
    ///
    /// # Errors
    /// When a prediction is not finite (with the step and particle) or a graph cannot be
    /// built.
    pub fn rollout(
        &self,
        history: &[f32],
        particle_type: &[i32],
        steps: usize,
        device: &Device,
        mut on_step: impl FnMut(usize),
    ) -> Result<Vec<f32>> {
        let dim = self.spec.meta.dim;
        let t = self.spec.input_frames;
        let n = particle_type.len();
        if history.len() != t * n * dim {
            bail!(
                "a rollout starts from {t} frames of {n} particles in {dim}D ({} values), got {}",
                t * n * dim,
                history.len()
            );
        }
        let model = self.model.valid();
        let fused = self.engine.fused_on(device)?.then(|| FusedGns::new(&model));
        let mut window = history.to_vec();
        let mut capacity = self.rollout_capacity(n);
        let mut out = Vec::with_capacity(steps * n * dim);
        for step in 0..steps {
            let host = loop {
                match rollout_graph(
                    &self.spec.meta,
                    &self.bx,
                    &window,
                    t,
                    particle_type,
                    capacity,
                ) {
                    Ok(g) => break g,
                    Err(e) => match e.downcast_ref::<mrflow_graphs::GraphsError>() {
                        Some(mrflow_graphs::GraphsError::Capacity {
                            what: "edges",
                            needed,
                            ..
                        }) => {
                            // the predicted state is denser than any training frame: grow
                            capacity.edges = needed + needed / 2;
                            tracing::info!(
                                step,
                                edges = capacity.edges,
                                "rollout edge capacity grown"
                            );
                        }
                        _ => return Err(e.context(format!("rollout step {step}"))),
                    },
                }
            };
            let next = self.integrate(&model, fused.as_ref(), &host, device, step)?;
            window.drain(..n * dim);
            window.extend_from_slice(&next);
            out.extend_from_slice(&next);
            on_step(step);
        }
        Ok(out)
    }

    /// One semi-implicit Euler step from a graph: the next positions `[n, dim]`, with the
    /// network on the fused CPU path when `fused` is given.
    fn integrate(
        &self,
        model: &Gns,
        fused: Option<&FusedGns>,
        host: &HostGraph,
        device: &Device,
        step: usize,
    ) -> Result<Vec<f32>> {
        let g = host.to_device(device);
        let out = match fused {
            Some(fused) => {
                let f = &self.spec.features;
                let (senders, receivers) =
                    (&host.senders[..host.n_edge], &host.receivers[..host.n_edge]);
                fused.forward(
                    model,
                    f.nodes(&g, &self.spec.normaliser),
                    f.edges(&g),
                    senders,
                    receivers,
                )
            }
            None => self.predict_with(model, &g),
        };
        let acc = self.spec.normaliser.denormalise_acceleration(out.mean);
        let acc: Vec<f32> = acc
            .into_data()
            .convert::<f32>()
            .try_to_vec()
            .map_err(|e| anyhow::anyhow!("reading the prediction back: {e:?}"))?;
        let dim = host.dim;
        let n = host.n_node;
        let cap = host.capacity.nodes;
        let t = host.n_frames;
        let x = &host.position_history[(t - 1) * cap * dim..];
        let v = &host.velocity_history[(t - 2) * cap * dim..];
        let mut next = vec![0.0f32; n * dim];
        let mut p = vec![0.0f64; dim];
        for i in 0..n {
            for (a, c) in p.iter_mut().enumerate() {
                let k = i * dim + a;
                *c = x[k] as f64 + v[k] as f64 + acc[k] as f64;
            }
            if p.iter().any(|c| !c.is_finite()) {
                bail!("the rollout produced a non-finite position at step {step} (particle {i})");
            }
            self.bx.wrap(&mut p);
            for (o, c) in next[i * dim..(i + 1) * dim].iter_mut().zip(&p) {
                *o = *c as f32;
            }
        }
        Ok(next)
    }
}

/// Every float parameter of a module, flattened in visiting order: what "the same weights"
/// means (saved records also carry random parameter ids, so their bytes differ between
/// runs with equal weights).
pub fn parameter_values<M: Module>(module: &M) -> Vec<f32> {
    struct Collect(Vec<f32>);
    impl burn::module::ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
            let data = param.val().into_data().convert::<f32>();
            if let Ok(v) = data.try_to_vec::<f32>() {
                self.0.extend(v);
            }
        }
    }
    let mut c = Collect(Vec::new());
    module.visit(&mut c);
    c.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn engines_pick_the_fused_path_on_flex_only() {
        let flex = Device::flex();
        assert!(Engine::Auto.fused_on(&flex).unwrap());
        assert!(Engine::Auto.fused_on(&flex.clone().autodiff()).unwrap());
        assert!(Engine::Fused.fused_on(&flex).unwrap());
        assert!(!Engine::Burn.fused_on(&flex).unwrap());
    }

    #[cfg(feature = "wgpu")]
    #[test]
    fn the_fused_engine_on_wgpu_is_an_error_naming_flex() {
        let gpu = Device::wgpu(burn::tensor::DeviceKind::DefaultDevice);
        assert!(!Engine::Auto.fused_on(&gpu).unwrap());
        let err = Engine::Fused.fused_on(&gpu).expect_err("fused needs flex");
        assert!(err.to_string().contains("flex"), "{err}");
    }
}
