//! Datasets for learning: trajectories of particle positions in memory.
//!
//! A [`LearnDataset`] holds three [`Split`]s of [`Sequence`]s, each `positions [T, N, dim]`
//! (f32, as LagrangeBench stores them) and `particle_type [N]`, plus the [`DatasetMeta`]
//! every stage needs (box, periodicity, time between frames, connectivity radius, the
//! body force and, where the source carries them, its normalisation statistics).

use mrflow_graphs::{BodyForce, PeriodicBox, SolidBody};
use serde::{Deserialize, Serialize};

use crate::error::DataError;

/// Per-axis mean and standard deviation of a vector quantity.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AxisStats {
    /// Mean per axis.
    pub mean: Vec<f64>,
    /// Standard deviation per axis.
    pub std: Vec<f64>,
}

/// Normalisation statistics of finite-difference velocities and accelerations, in frame
/// units (length per frame, length per frame^2), from the training split.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalisation {
    /// Velocity `x_t - x_{t-1}` (minimum image in periodic boxes).
    pub velocity: AxisStats,
    /// Acceleration `x_{t+1} - 2 x_t + x_{t-1}`.
    pub acceleration: AxisStats,
}

/// What every stage needs to know about a dataset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetMeta {
    /// Spatial dimension.
    pub dim: usize,
    /// `[lo, hi]` per axis.
    pub bounds: Vec<[f64; 2]>,
    /// Periodic axes (length `dim`).
    pub periodic: Vec<bool>,
    /// Time between frames.
    pub dt: f64,
    /// Initial particle spacing.
    pub dx: f64,
    /// Connectivity radius of the graph (length units).
    pub connectivity_radius: f64,
    /// Body force per unit mass, if the scene has one (LagrangeBench keeps it in a
    /// separate `force.py`; mrflow datasets in their metadata).
    pub external_force: Option<BodyForce>,
    /// The solid bodies inside the fluid (the scene's disc, sphere and block walls; the
    /// box's sides are its open axes), whose distances the featurizer reads. Empty when the
    /// scene has none or the source does not say (LagrangeBench's files).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub bodies: Vec<SolidBody>,
    /// Statistics the source shipped (LagrangeBench's `vel_*`/`acc_*`), if any.
    pub stats: Option<Normalisation>,
}

impl DatasetMeta {
    /// The dataset's box.
    ///
    /// # Errors
    /// When the bounds and periodic flags do not make a valid box.
    pub fn periodic_box(&self) -> Result<PeriodicBox, DataError> {
        Ok(PeriodicBox::from_bounds(&self.bounds, &self.periodic)?)
    }

    /// The first of the keys that make the scene of a dataset (`dim`, `dt_frame`, `dx`,
    /// `connectivity_radius`, `box`: bounds and periodic axes, `walls`: the solid bodies,
    /// compared exactly) in which `other` differs from
    /// `self`, numbers to `rel` relative: the key, `self`'s value and `other`'s.
    pub fn scene_difference(
        &self,
        other: &DatasetMeta,
        rel: f64,
    ) -> Option<(&'static str, String, String)> {
        if self.dim != other.dim {
            return Some(("dim", self.dim.to_string(), other.dim.to_string()));
        }
        let close = |a: f64, b: f64| (a - b).abs() <= rel * a.abs().max(b.abs());
        for (key, a, b) in [
            ("dt_frame", self.dt, other.dt),
            ("dx", self.dx, other.dx),
            (
                "connectivity_radius",
                self.connectivity_radius,
                other.connectivity_radius,
            ),
        ] {
            if !close(a, b) {
                return Some((key, a.to_string(), b.to_string()));
            }
        }
        let same_bounds = self.bounds.len() == other.bounds.len()
            && self
                .bounds
                .iter()
                .flatten()
                .zip(other.bounds.iter().flatten())
                .all(|(a, b)| close(*a, *b));
        if !same_bounds || self.periodic != other.periodic {
            return Some((
                "box",
                format!("{:?} periodic {:?}", self.bounds, self.periodic),
                format!("{:?} periodic {:?}", other.bounds, other.periodic),
            ));
        }
        if self.bodies != other.bodies {
            // the featurizer reads one set of bodies for the whole dataset
            return Some((
                "walls",
                format!("bodies {:?}", self.bodies),
                format!("bodies {:?}", other.bodies),
            ));
        }
        None
    }
}

/// One trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct Sequence {
    /// `[T, N, dim]` row-major.
    pub positions: Vec<f32>,
    /// `[N]`.
    pub particle_type: Vec<i32>,
    /// Frames `T`.
    pub n_frames: usize,
    /// Particles `N`.
    pub n_particles: usize,
    /// This trajectory's body force where it differs from the dataset's (a family whose
    /// members draw the force); `None`: the dataset's [`DatasetMeta::external_force`].
    pub external_force: Option<BodyForce>,
}

impl Sequence {
    /// The body force acting on this trajectory.
    pub fn force<'a>(&'a self, meta: &'a DatasetMeta) -> Option<&'a BodyForce> {
        self.external_force
            .as_ref()
            .or(meta.external_force.as_ref())
    }

    /// Positions of frame `t`, `[N * dim]`.
    pub fn frame(&self, t: usize, dim: usize) -> &[f32] {
        let len = self.n_particles * dim;
        &self.positions[t * len..(t + 1) * len]
    }
}

/// The trajectories of one split.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Split {
    /// Trajectories in file order.
    pub sequences: Vec<Sequence>,
}

/// The three splits of a learning dataset.
#[derive(Clone, Debug, PartialEq)]
pub struct LearnDataset {
    /// Metadata.
    pub meta: DatasetMeta,
    /// Training trajectories.
    pub train: Split,
    /// Validation trajectories.
    pub valid: Split,
    /// Test trajectories.
    pub test: Split,
}

/// Names of the three splits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SplitName {
    /// Training.
    Train,
    /// Validation.
    Valid,
    /// Test.
    Test,
}

impl SplitName {
    /// `train`, `valid` or `test`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Train => "train",
            Self::Valid => "valid",
            Self::Test => "test",
        }
    }
}

impl LearnDataset {
    /// One split by name.
    pub fn split(&self, name: SplitName) -> &Split {
        match name {
            SplitName::Train => &self.train,
            SplitName::Valid => &self.valid,
            SplitName::Test => &self.test,
        }
    }
}
