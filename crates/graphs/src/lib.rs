//! The geometry every other mrflow crate stands on: the periodic box and the one minimum
//! image ([`min_image`], on tensors [`BoxRows`]), the body force of a scene
//! ([`BodyForce`], one definition for the solver and the learned simulator), radius
//! neighbour search, the padded [`GraphsTuple`] of Bohaju et al. 2023 (sec. 3.3.2) and the
//! chunked scatter-add ([`scatter_add_rows`]) the solver, the multi-resolution kit and the
//! network aggregate with. Depends on Burn, kiddo and `mrflow-io` (validation errors).
//!
//! [`search`] returns every directed edge `i -> j` whose minimum-image distance is within the
//! sender's radius, `|x_i - x_j| <= r_i`, as a [`NeighborList`] in compressed sparse rows grouped
//! by receiver. The radius may differ per particle (multi-resolution SPH), the box may be periodic
//! along any subset of its axes (minimum-image convention, e.g. Allen & Tildesley, *Computer
//! Simulation of Liquids*, 2nd ed., 2017, sec. 1.6.3), and three methods — a cell list (the fast
//! default), a `kiddo` k-d tree and brute force — return identical lists because all decide with
//! the one canonical [`PeriodicBox::distance_squared`].
//!
//! ```
//! use mrflow_graphs::{search, PeriodicBox, Radius, SearchMethod};
//!
//! // A unit square, periodic in x only; three particles, flat `[n * 2]`.
//! let bx = PeriodicBox::new(vec![0.0, 0.0], vec![1.0, 1.0], vec![true, false])?;
//! let positions = [0.01, 0.5, 0.99, 0.5, 0.5, 0.5];
//! let edges = search(&positions, Radius::Uniform(0.05), &bx, SearchMethod::CellList, false)?;
//! // Particles 0 and 1 are 0.02 apart across the periodic face; 2 is alone.
//! assert_eq!(edges.to_pairs(), vec![(1, 0), (0, 1)]);
//! assert_eq!(edges.senders_of(2), &[] as &[u32]);
//! # Ok::<(), mrflow_graphs::GraphsError>(())
//! ```
#![warn(missing_docs)]

/// Solid bodies as geometry: the signed distance to a disc, sphere or block and its normal.
pub mod body;
/// Errors of box construction and neighbour search.
pub mod error;
/// The body force of a scene, for the solver and the learned simulator alike.
pub mod force;
/// The periodic box and the canonical minimum-image distance.
pub mod geometry;
/// Radius neighbour search: cell list, k-d tree and brute force.
pub mod neighbors;
/// `f32` and `f64` as the host arithmetic of searches, force loops and the minimum image.
pub mod real;
/// Scatter-add and the box geometry as tensor operations.
pub mod tensor;
/// The padded `GraphsTuple` of the learned simulator, built on the host, used on a device.
pub mod tuple;

pub use body::{SolidBody, Surface, validate_bodies};
pub use error::{GraphsError, Slots};
pub use force::BodyForce;
pub use geometry::{PeriodicBox, min_image, min_image_within};
pub use neighbors::{NeighborList, Radius, SearchMethod, search};
pub use real::Real;
pub use tensor::{BoxRows, SCATTER_CHUNK, scatter_add_rows};
pub use tuple::{Capacity, GraphSample, GraphsTuple, HostGraph, SPEED_SCALE_FLOOR, masked_mean};
