//! The solver a scene needs: single resolution, or dual resolution when the scene has a
//! `multi_resolution` section, started from the scene's initial state or restored from a
//! [`Snapshot`](crate::solver::Snapshot).

use burn::tensor::Device;

use crate::SphError;
use crate::dual::DualSimulation;
use crate::scene::Scene;
use crate::simulation::Simulation;
use crate::solver::{Snapshot, Solver};

/// Starts `scene` from its initial state on the solver it needs (dual resolution when it
/// has a `multi_resolution` section); `device` runs the tensor engine or the split/merge
/// apply.
///
/// # Errors
/// See [`Simulation::new`] and [`DualSimulation::new`].
pub fn start(scene: &Scene, device: &Device) -> Result<Box<dyn Solver>, SphError> {
    Ok(if scene.multi_resolution.is_some() {
        Box::new(DualSimulation::new(scene, device)?)
    } else {
        Box::new(Simulation::new(scene, device)?)
    })
}

/// Continues `scene` from `snapshot` on the solver it needs; the run then goes on exactly
/// as if it had not stopped (tested for both solvers).
///
/// # Errors
/// When the snapshot does not fit the scene (slots, dimension) or holds a non-finite
/// value.
pub fn restore(
    scene: &Scene,
    snapshot: &Snapshot,
    device: &Device,
) -> Result<Box<dyn Solver>, SphError> {
    Ok(if scene.multi_resolution.is_some() {
        Box::new(DualSimulation::restore(scene, snapshot, device)?)
    } else {
        Box::new(Simulation::restore(scene, snapshot, device)?)
    })
}
