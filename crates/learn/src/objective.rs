//! What a training run minimises: the [`Objective`] the training loop [`fit`](crate::fit)
//! is generic over, and the GNS objective of Sanchez-Gonzalez et al. 2020 (MSE of the
//! normalised next-step acceleration, or the Gaussian negative log-likelihood with the
//! covariance decoder). Score matching and multi-resolution training implement it too
//! instead of copying the loop.

use std::sync::Arc;

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::prelude::*;
use mrflow_data::loader::UnrollWindow;
use mrflow_data::{LearnDataset, SplitName};
use mrflow_graphs::{Capacity, GraphSample, GraphsTuple, HostGraph};
use mrflow_layers::backprop::HostGns;
use mrflow_layers::{
    DecoderKind, Gns, GnsConfig, GnsOutput, gaussian_nll, masked_mse, weighted_masked_mse,
};
use mrflow_metrics::horizon;

use crate::error::LearnError;
use crate::evaluate::{Window, dataset_ekin_end_error, measure};
use crate::run::{FullLength, MetricLine};
use crate::simulator::{LearnedSimulator, forward};
use crate::spec::ModelSpec;

/// A trainable loss over batches of graphs.
pub trait Objective {
    /// The module the optimiser updates.
    type Model: Module;

    /// Fresh weights on `device` (the training device, autodiff on; the loop seeds it).
    ///
    /// # Errors
    /// When the configuration is invalid.
    fn init(&self, device: &Device) -> Result<Self::Model, LearnError>;

    /// The scalar loss of one batch.
    ///
    /// # Shapes
    /// Returns `[1]`.
    fn loss(&self, model: &Self::Model, batch: &GraphsTuple) -> Tensor<1>;

    /// The graph a pushforward batch trains on: `windows` unrolled by `model` (no gradient).
    /// The default has no pushforward.
    ///
    /// # Errors
    /// Always for the default; a failed unroll otherwise.
    fn pushforward(
        &self,
        model: &Self::Model,
        windows: &[UnrollWindow],
        capacity: Capacity,
        device: &Device,
    ) -> Result<HostGraph, LearnError> {
        let _ = (model, windows, capacity, device);
        Err(LearnError::Request(
            "this objective does not support pushforward (data.pushforward)".into(),
        ))
    }

    /// The loss of one batch (`host` on the host, `batch` on the training device) and the
    /// gradient of every parameter. The default differentiates [`Objective::loss`] with
    /// Burn's autodiff.
    ///
    /// # Errors
    /// When a value cannot be read back from the device.
    fn gradients(
        &self,
        model: &Self::Model,
        host: &HostGraph,
        batch: &GraphsTuple,
    ) -> Result<(f64, GradientsParams), LearnError> {
        let _ = host;
        Ok(autodiff_gradients(self.loss(model, batch), model))
    }

    /// A validation measurement of `model` at `step`, on `device` (autodiff off), or
    /// `None` (the default: the objective has none).
    ///
    /// # Errors
    /// When the measurement fails.
    fn validate(
        &self,
        model: &Self::Model,
        step: u64,
        device: &Device,
    ) -> Result<Option<MetricLine>, LearnError> {
        let _ = (model, step, device);
        Ok(None)
    }
}

/// The value of `loss` and the gradients of `model`'s parameters by Burn's autodiff.
fn autodiff_gradients<M: Module>(loss: Tensor<1>, model: &M) -> (f64, GradientsParams) {
    let value = f64::from(loss.clone().into_scalar::<f32>());
    (value, GradientsParams::from_grads(loss.backward(), model))
}

/// The GNS objective: the normalised next-step acceleration of every real node, by MSE
/// (mean decoder) or Gaussian negative log-likelihood (covariance decoder); validated by
/// rollouts of evenly spaced windows of the validation split (mean MSE5, MSE20).
#[derive(Clone, Debug)]
pub struct NextAcceleration {
    gns: GnsConfig,
    spec: ModelSpec,
    validation: Option<Validation>,
    host_backward: bool,
}

/// What [`NextAcceleration`] validates on.
#[derive(Clone, Debug)]
struct Validation {
    dataset: Arc<LearnDataset>,
    steps: usize,
    windows: usize,
    full_length: bool,
}

impl NextAcceleration {
    /// The objective of a network `gns` with the features and normalisation of `spec`.
    pub fn new(gns: GnsConfig, spec: ModelSpec) -> Self {
        Self {
            gns,
            spec,
            validation: None,
            host_backward: false,
        }
    }

    /// Differentiates the encoder and processor on the host ([`HostGns`]) instead of with
    /// Burn's autodiff: same gradients to float rounding, on the flex CPU device only.
    pub fn with_host_backward(mut self, on: bool) -> Self {
        self.host_backward = on;
        self
    }

    /// The loss of the network's output `out` for batch `g` (weighted per node when the
    /// batch carries loss weights, mean decoder only: the config refuses the others), over
    /// the fluid particles: wall particles (types other than 0) do not move, and a rollout
    /// keeps them where they are ([`LearnedSimulator::rollout_forced`]), as LagrangeBench
    /// masks its non-fluid particles.
    fn loss_of(&self, out: GnsOutput, g: &GraphsTuple) -> Tensor<1> {
        let mask = g.node_mask.clone() * g.particle_type.clone().equal_elem(0).float();
        let target = self.spec.features.target(
            g,
            &self.spec.normaliser,
            g.target_acceleration
                .clone()
                .expect("a training batch carries its target (BatchSource always sets it)"),
        );
        match (self.gns.decoder, out.cholesky, &g.loss_weight) {
            (DecoderKind::Gaussian, Some(raw), _) => gaussian_nll(out.mean, raw, target, mask),
            (_, _, Some(w)) => weighted_masked_mse(out.mean, target, mask, w.clone()),
            _ => masked_mse(out.mean, target, mask),
        }
    }

    /// Validates by rolling out `steps` steps from `windows` windows of `input + steps`
    /// frames, evenly spaced over all such windows of `dataset`'s validation split
    /// ([`Window::all_of`], [`crate::evenly_spaced`]).
    pub fn with_validation(
        mut self,
        dataset: Arc<LearnDataset>,
        steps: usize,
        windows: usize,
    ) -> Self {
        self.validation = Some(Validation {
            dataset,
            steps,
            windows,
            full_length: false,
        });
        self
    }

    /// Each validation also rolls every validation trajectory out at full length
    /// ([`crate::run::FullLength`]); needs [`NextAcceleration::with_validation`] first.
    pub fn with_full_length_validation(mut self, on: bool) -> Self {
        if let Some(v) = &mut self.validation {
            v.full_length = on;
        }
        self
    }
}

impl Objective for NextAcceleration {
    type Model = Gns;

    fn init(&self, device: &Device) -> Result<Gns, LearnError> {
        crate::simulator::init_network(&self.gns, &self.spec, device)
    }

    fn loss(&self, model: &Gns, g: &GraphsTuple) -> Tensor<1> {
        self.loss_of(forward(&self.spec, model, g), g)
    }

    fn pushforward(
        &self,
        model: &Gns,
        windows: &[UnrollWindow],
        capacity: Capacity,
        device: &Device,
    ) -> Result<HostGraph, LearnError> {
        let sim = LearnedSimulator::with_model(self.gns, self.spec.clone(), model.clone())?;
        let (t, dim) = (self.spec.input_frames(), self.spec.meta.dim);
        let mut histories = Vec::with_capacity(windows.len());
        for w in windows {
            let n = w.particle_type.len();
            let pred = sim.rollout_forced(
                &w.history,
                &w.particle_type,
                w.force.as_ref(),
                w.unroll,
                &device.clone().without_autodiff(),
                |_| (),
            )?;
            // the last t frames of input + prediction
            let mut all = w.history.clone();
            all.extend_from_slice(&pred);
            histories.push(all[all.len() - t * n * dim..].to_vec());
        }
        let bx = self.spec.meta.periodic_box()?;
        let forces: Vec<Option<Vec<f32>>> = windows
            .iter()
            .zip(&histories)
            .map(|(w, h)| {
                let len = w.particle_type.len() * dim;
                mrflow_data::loader::force_field(w.force.as_ref(), &bx, &h[(t - 1) * len..])
            })
            .collect();
        let samples: Vec<GraphSample<'_>> = windows
            .iter()
            .zip(&histories)
            .zip(&forces)
            .map(|((w, h), f)| GraphSample {
                positions: h,
                n_frames: t,
                particle_type: &w.particle_type,
                mass: None,
                is_coarse: None,
                target: Some(&w.target),
                force: f.as_deref(),
            })
            .collect();
        let mut graph =
            HostGraph::build(&samples, &bx, self.spec.meta.connectivity_radius, capacity)?;
        let weights: Vec<f32> = windows.iter().filter_map(|w| w.loss_weight).collect();
        if !weights.is_empty() {
            graph.set_loss_weights(&weights)?;
        }
        Ok(graph)
    }

    fn gradients(
        &self,
        model: &Gns,
        host: &HostGraph,
        g: &GraphsTuple,
    ) -> Result<(f64, GradientsParams), LearnError> {
        if !self.host_backward {
            return Ok(autodiff_gradients(self.loss(model, g), model));
        }
        // the encoder and processor forward and backward on the host
        // (mrflow_layers::backprop), the decoder and the loss with Burn's autodiff
        let f = &self.spec.features;
        let nodes = f.nodes(g, &self.spec.normaliser);
        let [n_node, _] = nodes.dims();
        let read = |t: Tensor<2>| -> Result<Vec<f32>, LearnError> {
            t.into_data()
                .convert::<f32>()
                .try_into_vec::<f32>()
                .map_err(|e| LearnError::Readback(format!("{e:?}")))
        };
        let net = HostGns::new(model);
        let (h, tape) = net.forward(
            &read(nodes)?,
            &read(f.edges(g))?,
            &host.senders[..host.n_edge],
            &host.receivers[..host.n_edge],
        );
        let device = g.node_mask.device();
        let h = Tensor::<2>::from_data(TensorData::new(h, [n_node, net.latent()]), &device)
            .require_grad();
        let loss = self.loss_of(model.decoder().forward(h.clone()), g);
        let value = f64::from(loss.clone().into_scalar::<f32>());
        let grads = loss.backward();
        let dh = h
            .grad(&grads)
            .ok_or_else(|| LearnError::Readback("no gradient for the latents".into()))?;
        let dh = read(dh)?;
        let mut params = GradientsParams::from_grads(grads, model);
        let inner = Device::flex();
        for p in net.backward(&tape, &dh) {
            match p.shape[..] {
                [d] => params.register(
                    p.id,
                    Tensor::<1>::from_data(TensorData::new(p.values, [d]), &inner),
                ),
                [a, b] => params.register(
                    p.id,
                    Tensor::<2>::from_data(TensorData::new(p.values, [a, b]), &inner),
                ),
                _ => unreachable!("parameters are vectors or matrices"),
            }
        }
        Ok((value, params))
    }

    fn validate(
        &self,
        model: &Gns,
        step: u64,
        device: &Device,
    ) -> Result<Option<MetricLine>, LearnError> {
        let Some(v) = &self.validation else {
            return Ok(None);
        };
        let (ds, t) = (&v.dataset, self.spec.input_frames());
        let sequences = &ds.split(SplitName::Valid).sequences;
        let all: Vec<Window> = sequences
            .iter()
            .enumerate()
            .flat_map(|(k, seq)| Window::all_of(k, seq, t, v.steps.max(1)))
            .collect();
        let chosen = crate::evenly_spaced(all.len(), v.windows.max(1));
        if chosen.is_empty() {
            return Ok(None);
        }
        let sim = LearnedSimulator::with_model(self.gns, self.spec.clone(), model.clone())?;
        let (mut mse5, mut mse20) = (0.0, 0.0);
        for &i in &chosen {
            let w = &all[i];
            let seq = &sequences[w.trajectory];
            let (history, truth) = w.frames(seq, t, ds.meta.dim);
            let force = seq.force(&ds.meta);
            let pred =
                sim.rollout_forced(history, &seq.particle_type, force, w.steps, device, |_| ())?;
            let mse = measure(ds, &pred, truth, seq.n_particles, None)?.mse_per_step;
            mse5 += horizon(&mse, 5) / chosen.len() as f64;
            mse20 += horizon(&mse, 20) / chosen.len() as f64;
        }
        let full_length = if v.full_length {
            full_length_validation(&sim, ds, t, device)?
        } else {
            None
        };
        Ok(Some(MetricLine::Valid {
            step,
            mse5,
            mse20,
            steps: v.steps,
            windows: chosen.len(),
            full_length,
        }))
    }
}

/// Every validation trajectory of `ds` with more than `t` frames rolled out by `sim` from
/// its first `t` frames to its end: the kinetic energy's error at the end and the MSE over
/// all steps, means over the trajectories (`None` when no trajectory is long enough).
fn full_length_validation(
    sim: &LearnedSimulator,
    ds: &LearnDataset,
    t: usize,
    device: &Device,
) -> Result<Option<FullLength>, LearnError> {
    let (mut signed, mut abs, mut mse_all, mut count, mut longest) = (0.0, 0.0, 0.0, 0, 0);
    for (trajectory, seq) in ds.split(SplitName::Valid).sequences.iter().enumerate() {
        let Some(steps) = seq.n_frames.checked_sub(t).filter(|&s| s > 0) else {
            continue;
        };
        let whole = Window {
            trajectory,
            start: 0,
            steps,
        };
        let (history, truth) = whole.frames(seq, t, ds.meta.dim);
        let force = seq.force(&ds.meta);
        let pred = sim.rollout_forced(history, &seq.particle_type, force, steps, device, |_| ())?;
        let end = dataset_ekin_end_error(ds, &pred, truth, seq.n_particles)?;
        signed += end;
        abs += end.abs();
        mse_all += measure(ds, &pred, truth, seq.n_particles, None)?.mse_all;
        count += 1;
        longest = longest.max(steps);
    }
    Ok((count > 0).then(|| {
        let c = count as f64;
        FullLength {
            trajectories: count,
            steps: longest,
            ekin_end_error: signed / c,
            ekin_end_abs_error: abs / c,
            mse_all: mse_all / c,
        }
    }))
}
