//! Datasets of mrflow: trajectory files and what learning makes of them.
//!
//! - [`trajectory`]: mrflow's own dataset layout (`metadata.json` + `trajectory.npz`,
//!   readable with numpy alone), written frame by frame and atomically by the solver's run
//!   loop, single and dual resolution;
//! - [`lagrangebench`] (cargo feature `hdf5`): the public LagrangeBench layout
//!   (Toshev et al. 2023, `metadata.json` + `{train,valid,test}.h5`), read and written;
//! - [`family`]: many trajectories of one scene, split by trajectory (`family.json` and
//!   one trajectory directory per member);
//! - [`dataset`]: a learning dataset in memory, three splits of `[T, N, dim]` f32
//!   sequences and the metadata every stage needs; [`mrflow`] cuts an mrflow dataset
//!   into splits in time;
//! - [`window`]: training windows, normalisation statistics and the random-walk input
//!   noise of Sanchez-Gonzalez et al. 2020 (sec. 4.1);
//! - [`loader`]: padded batches (`mrflow_graphs::HostGraph`) made on a worker thread, each
//!   depending only on the seed and its step.
//!
//! Depends on `mrflow-graphs` (box, body force, graphs) and `mrflow-io`.
//!
//! ```
//! use mrflow_data::dataset::{DatasetMeta, Sequence, Split};
//! use mrflow_data::window::{statistics, windows};
//!
//! // one particle moving at 0.01 per frame in a periodic unit square
//! let positions: Vec<f32> = (0..8).flat_map(|t| [(0.01 * t as f32) % 1.0, 0.5]).collect();
//! let split = Split { sequences: vec![Sequence { positions, particle_type: vec![0], n_frames: 8, n_particles: 1, external_force: None }] };
//! let meta = DatasetMeta {
//!     dim: 2, bounds: vec![[0.0, 1.0]; 2], periodic: vec![true; 2], dt: 1.0, dx: 0.1,
//!     connectivity_radius: 0.15, external_force: None, bodies: vec![], stats: None,
//! };
//! assert_eq!(windows(&split, 6)?.len(), 2); // frames 0..6 -> 6 and 1..7 -> 7
//! let stats = statistics(&meta, &split)?;
//! assert!((stats.velocity.mean[0] - 0.01).abs() < 1e-6);
//! assert!(stats.acceleration.std[0] < 1e-6);
//! # Ok::<(), mrflow_data::DataError>(())
//! ```
#![warn(missing_docs)]

/// Learning datasets in memory: splits, sequences, metadata.
pub mod dataset;
/// Errors of dataset files and their use.
pub mod error;
/// Families of trajectories split by trajectory.
pub mod family;
/// The LagrangeBench layout (`metadata.json`, `{train,valid,test}.h5`).
#[cfg(feature = "hdf5")]
pub mod lagrangebench;
/// Padded batches made by a worker thread.
pub mod loader;
/// mrflow's own trajectory datasets as learning datasets.
pub mod mrflow;
/// mrflow's trajectory dataset layout: metadata, writer, reader.
pub mod trajectory;
/// Training windows, normalisation statistics, GNS noise.
pub mod window;

pub use dataset::{
    AxisStats, DatasetMeta, LearnDataset, Normalisation, Sequence, Split, SplitName,
};
pub use error::DataError;
pub use trajectory::{FrameRef, Metadata, TrajectoryWriter, read_trajectory};
