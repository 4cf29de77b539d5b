//! The multi-resolution kit: where particles should be fine or coarse, which of them
//! merge or split, and the merge and split themselves, for the dual-resolution solver and
//! the learned model alike.
//!
//! - [`region`]: the fine region as a union of boxes, bands and spheres in a periodic box;
//!   the signed distance to its interface and the coarse score of eq. (3) of Bohaju et al. 2023.
//! - [`assign`]: on the host, a [`Plan`] of merges (Bohaju et al. 2023, Algorithm 2) and splits
//!   (Algorithm 1) with a fixed number of slots each, padding where there is less real
//!   work, and a report of underflow, overflow and missing node capacity.
//! - [`apply`]: on any Burn device, the plan as differentiable tensor operations on node
//!   arrays of fixed size with a live mask.
//!
//! Split and merge follow Hu et al. 2017 (dual-resolution SPH) with the changes
//! `docs/equations.md` gives. Depends on `mrflow-graphs` (box, neighbour search, scatter-add)
//! and Burn; the SPH solver and the learned simulator both use it.

#![warn(missing_docs)]

/// Merges and splits as tensor operations on any device.
pub mod apply;
/// The host-side plan of a pass.
pub mod assign;
/// Errors of regions, plans and capacities.
pub mod error;
/// Fine regions, their interface and the coarse score.
pub mod region;

pub use apply::{Nodes, PlanTensors};
pub use assign::{AssignParams, Capacity, NodeView, Plan, PlanReport, plan};
pub use error::MultiresError;
pub use region::{Region, Shape, coarse_score};
