//! What a training run minimises: the [`Objective`] the training loop of [`crate::train`]
//! is generic over, and the GNS objective of Sanchez-Gonzalez et al. 2020 (MSE of the
//! normalised next-step acceleration, or the Gaussian negative log-likelihood with the
//! covariance decoder). Score matching and multi-resolution training implement it too
//! instead of copying the loop.

use std::sync::Arc;

use burn::module::Module;
use burn::prelude::*;
use mrflow_data::{LearnDataset, SplitName};
use mrflow_graphs::GraphsTuple;
use mrflow_layers::{DecoderKind, Gns, GnsConfig, gaussian_nll, masked_mse};
use mrflow_metrics::horizon;

use crate::error::LearnError;
use crate::evaluate::measure;
use crate::run::MetricLine;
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

/// The GNS objective: the normalised next-step acceleration of every real node, by MSE
/// (mean decoder) or Gaussian negative log-likelihood (covariance decoder); validated by
/// a rollout of the first validation trajectory (MSE5, MSE20).
#[derive(Clone, Debug)]
pub struct NextAcceleration {
    gns: GnsConfig,
    spec: ModelSpec,
    validation: Option<(Arc<LearnDataset>, usize)>,
}

impl NextAcceleration {
    /// The objective of a network `gns` with the features and normalisation of `spec`.
    pub fn new(gns: GnsConfig, spec: ModelSpec) -> Self {
        Self {
            gns,
            spec,
            validation: None,
        }
    }

    /// Validates by rolling out `steps` steps of the first trajectory of `dataset`'s
    /// validation split.
    pub fn with_validation(mut self, dataset: Arc<LearnDataset>, steps: usize) -> Self {
        self.validation = Some((dataset, steps));
        self
    }
}

impl Objective for NextAcceleration {
    type Model = Gns;

    fn init(&self, device: &Device) -> Result<Gns, LearnError> {
        crate::simulator::init_network(&self.gns, &self.spec, device)
    }

    fn loss(&self, model: &Gns, g: &GraphsTuple) -> Tensor<1> {
        let out = forward(&self.spec, model, g);
        let target = self.spec.normaliser.normalise_acceleration(
            g.target_acceleration
                .clone()
                .expect("a training batch carries its target (BatchSource always sets it)"),
        );
        match (self.gns.decoder, out.cholesky) {
            (DecoderKind::Gaussian, Some(raw)) => {
                gaussian_nll(out.mean, raw, target, g.node_mask.clone())
            }
            _ => masked_mse(out.mean, target, g.node_mask.clone()),
        }
    }

    fn validate(
        &self,
        model: &Gns,
        step: u64,
        device: &Device,
    ) -> Result<Option<MetricLine>, LearnError> {
        let Some((ds, steps)) = &self.validation else {
            return Ok(None);
        };
        let Some(seq) = ds.split(SplitName::Valid).sequences.first() else {
            return Ok(None);
        };
        let t = self.spec.input_frames();
        let steps = (*steps).min(seq.n_frames.saturating_sub(t));
        if steps == 0 {
            return Ok(None);
        }
        let sim = LearnedSimulator::with_model(self.gns, self.spec.clone(), model.clone())?;
        let len = seq.n_particles * ds.meta.dim;
        let history = &seq.positions[..t * len];
        let pred = sim.rollout(history, &seq.particle_type, steps, device, |_| ())?;
        let truth = &seq.positions[t * len..(t + steps) * len];
        let mse = measure(ds, &pred, truth, seq.n_particles, false)?.mse_per_step;
        Ok(Some(MetricLine::Valid {
            step,
            mse5: horizon(&mse, 5),
            mse20: horizon(&mse, 20),
            steps,
        }))
    }
}
