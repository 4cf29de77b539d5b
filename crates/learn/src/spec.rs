//! `model.json`: what a rollout needs besides the network configuration (in the run's
//! `config.yaml`) and the weights: the input features, the normalisation and the dataset's
//! metadata, all derived from the training data when the run starts.

use std::path::Path;

use mrflow_data::window::{mean_frame_speed, statistics, statistics_in_speed_units};
use mrflow_data::{DatasetMeta, LearnDataset, Normalisation};
use mrflow_graphs::{PeriodicBox, validate_bodies};
use mrflow_layers::featurize::{Features, Normaliser};
use serde::{Deserialize, Serialize};

use crate::config::RunConfig;
use crate::error::LearnError;

/// Name of the model description in a run directory.
pub const MODEL_JSON: &str = "model.json";
/// Format tag of `model.json`.
pub const MODEL_FORMAT: &str = "mrflow-model-v2";

/// What a rollout needs besides the network configuration and the weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// Always [`MODEL_FORMAT`].
    pub format: String,
    /// The input features (their `n_velocities + 1` is the number of input frames).
    pub features: Features,
    /// The normalisation the network was trained with (statistics combined with the
    /// training noise).
    pub normaliser: Normaliser,
    /// The training split's statistics (before combining with the noise; in units of each
    /// frame's speed with speed scaling).
    pub stats: Normalisation,
    /// The dataset's metadata (box, frame time, radius, force).
    pub meta: DatasetMeta,
    /// Edges per real node seen in training (sizes rollout capacities).
    pub edges_per_node: f64,
}

impl ModelSpec {
    /// The description of a run with `cfg` on the training data of `ds`.
    ///
    /// # Errors
    /// When the training statistics cannot be computed, or a solid body of the dataset is
    /// not one the featurizer can measure distances to (see
    /// [`mrflow_graphs::SolidBody::validate`]).
    pub fn new(
        cfg: &RunConfig,
        ds: &LearnDataset,
        edges_per_node: f64,
    ) -> Result<Self, LearnError> {
        let meta = &ds.meta;
        validate_bodies(
            &meta.bodies,
            &meta.periodic_box()?,
            meta.connectivity_radius,
        )
        .map_err(|e| {
            mrflow_data::DataError::unusable(
                format!("the dataset's bodies{} = {}", e.key, e.value),
                format!("the featurizer cannot use it: {}", e.reason),
            )
        })?;
        // speed scaling reads every frame in units of its own speed: the statistics are
        // those of the scaled data
        let speed_reference = if cfg.data.scale_by_speed {
            Some(mean_frame_speed(&ds.train, &meta.periodic_box()?))
        } else {
            None
        };
        let stats = match speed_reference {
            Some(c) => statistics_in_speed_units(meta, &ds.train, c)?,
            None => statistics(meta, &ds.train)?,
        };
        let n_types = ds
            .train
            .sequences
            .iter()
            .flat_map(|s| s.particle_type.iter())
            .copied()
            .max()
            .map_or(1, |m| (m.max(0) + 1) as usize);
        let features = Features {
            dim: meta.dim,
            n_velocities: cfg.data.input_frames - 1,
            n_accelerations: cfg.data.input_accelerations,
            n_particle_types: n_types,
            resolution: false,
            external_force: meta.external_force.is_some(),
            bounds: meta.bounds.clone(),
            periodic: meta.periodic.clone(),
            radius: meta.connectivity_radius,
            bodies: meta.bodies.clone(),
            speed_reference,
        };
        let normaliser = Normaliser::new(
            (&stats.velocity.mean, &stats.velocity.std),
            (&stats.acceleration.mean, &stats.acceleration.std),
            cfg.data.noise_std(&stats),
        );
        Ok(Self {
            format: MODEL_FORMAT.into(),
            features,
            normaliser,
            stats,
            meta: meta.clone(),
            edges_per_node,
        })
    }

    /// Input frames per prediction.
    pub fn input_frames(&self) -> usize {
        self.features.n_velocities + 1
    }

    /// Reads `model.json` from a run directory.
    ///
    /// # Errors
    /// When the file is missing, malformed or of another format (naming it).
    pub fn read(run: &Path) -> Result<Self, LearnError> {
        let path = run.join(MODEL_JSON);
        let text = std::fs::read_to_string(&path).map_err(|source| LearnError::Read {
            path: path.clone(),
            source,
        })?;
        let spec: Self = serde_json::from_str(&text).map_err(|e| LearnError::Format {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        if spec.format != MODEL_FORMAT {
            return Err(LearnError::Format {
                path,
                reason: format!("format {:?}, expected {MODEL_FORMAT:?}", spec.format),
            });
        }
        let f = &spec.features;
        let bx =
            PeriodicBox::from_bounds(&f.bounds, &f.periodic).map_err(|e| LearnError::Format {
                path: path.clone(),
                reason: format!("features.bounds: {e}"),
            })?;
        validate_bodies(&f.bodies, &bx, f.radius).map_err(|e| {
            let e = e.within("features.bodies");
            LearnError::Format {
                path: path.clone(),
                reason: format!("{} = {}: {}", e.key, e.value, e.reason),
            }
        })?;
        if f.n_accelerations >= f.n_velocities.max(1) {
            return Err(LearnError::Format {
                path,
                reason: format!(
                    "features.n_accelerations {} needs more velocities than features.n_velocities {}",
                    f.n_accelerations, f.n_velocities
                ),
            });
        }
        Ok(spec)
    }

    /// Writes `model.json` atomically.
    ///
    /// # Errors
    /// I/O errors, naming the file.
    pub fn write(&self, run: &Path) -> Result<(), LearnError> {
        let path = run.join(MODEL_JSON);
        let text = serde_json::to_string_pretty(self).map_err(|e| LearnError::Format {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        Ok(mrflow_io::write_atomic_bytes(&path, text.as_bytes())?)
    }
}
