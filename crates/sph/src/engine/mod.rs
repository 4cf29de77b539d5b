//! The single-resolution engines: one trait, two implementations of the same equations
//! (eqs. 10, 12, 13 of Bohaju et al. 2023; with a transport velocity, Adami et al. 2013),
//! both integrated by [`crate::integrator::predictor_corrector`]. [`FusedEngine`](crate::engine::FusedEngine) runs
//! the host force loop of [`crate::forces`]; [`TensorEngine`](crate::engine::TensorEngine) the same arithmetic as Burn
//! tensor operations over the edge list, on any device.

pub mod fused;
pub mod tensor;

pub use fused::FusedEngine;
pub use tensor::TensorEngine;

use mrflow_graphs::NeighborList;

use crate::SphError;

/// What one step measured, for the time-step control and the sanity checks.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepStats {
    /// Largest particle speed after the step.
    pub max_speed: f64,
    /// Largest acceleration magnitude seen during the step.
    pub max_accel: f64,
    /// Largest transport-velocity shift `|tau b|` seen during the step (0 without one).
    pub max_shift: f64,
    /// `sum |(x' - x) - dt v*|` over every coordinate: the part of the intended
    /// displacement that floating-point rounding dropped from the position update.
    pub lost_displacement: f64,
    /// `sum |dt v*|` over every coordinate: the intended displacement.
    pub intended_displacement: f64,
}

/// Density and acceleration at the current state, for tests and diagnostics.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// `[n]` summation density.
    pub density: Vec<f64>,
    /// `[n * dim]` acceleration.
    pub acceleration: Vec<f64>,
    /// `[n * dim]` transport-velocity shift `tau b` (zeros without one).
    pub shift: Vec<f64>,
    /// `[walls * dim]` the force the fluid exerts on each of the scene's walls (empty
    /// without walls): a body's drag and lift.
    pub wall_force: Vec<f64>,
}

/// A force evaluator and integrator holding the particle state in its own form.
pub trait Engine: Send {
    /// Advances the state by one step of length `dt`, using `neighbors` (which must list
    /// every pair within the kernel support during the step).
    fn step(
        &mut self,
        dt: f64,
        neighbors: &NeighborList,
        generation: u64,
    ) -> Result<StepStats, SphError>;
    /// Positions, row-major `[n * dim]`, as f64.
    fn positions(&self) -> Result<Vec<f64>, SphError>;
    /// Velocities, row-major `[n * dim]`, as f64.
    fn velocities(&self) -> Result<Vec<f64>, SphError>;
    /// Density and acceleration at the current state.
    fn evaluate(
        &mut self,
        neighbors: &NeighborList,
        generation: u64,
    ) -> Result<Evaluation, SphError>;
    /// A short description (`fused f64`, `tensor f32 on Flex`).
    fn describe(&self) -> String;
    /// Replaces the body force (a flow controller's adjustment) from the next step on.
    fn set_body_force(&mut self, force: Option<mrflow_graphs::BodyForce>);
    /// Sets the time a damping zone's ramp reads (nothing without a zone).
    fn set_damping_time(&mut self, t: f64);
}
