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

pub mod apply;
pub mod assign;
pub mod error;
pub mod region;

pub use apply::{Nodes, PlanTensors};
pub use assign::{AssignParams, Capacity, NodeView, Plan, PlanReport, plan};
pub use error::MultiresError;
pub use region::{Region, Shape, coarse_score};
