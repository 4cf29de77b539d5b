//! Weakly compressible SPH on Burn tensors: the ground-truth solver of mrflow.
//!
//! Implements the scheme of Bohaju et al. 2023 (appendix F; `docs/equations.md`): the
//! quintic spline kernel (eq. 8, Morris et al. 1997), summation density (eq. 10), the
//! Adami-type momentum equation with inter-particle averaged pressure and viscosity
//! (eq. 12), the Tait equation of state with background pressure (eq. 13),
//! predictor-corrector time integration (eqs. 14-16) and the time-step bound (eq. 17);
//! optionally the transport velocity of Adami, Hu & Adams (2013) and solid walls by their
//! generalised wall boundary condition (2012, [`walls`]). Dual resolution follows
//! Hu et al. (2017): a smoothing length and mass per particle, the continuity equation
//! reset by eq. (11) for the density, and
//! splitting and merging with the `mrflow-multires` kit.
//!
//! The pieces: [`scene`] (what to simulate), [`physics`] (EOS, body force, time-step
//! bound), [`forces`] (the host force loop with one pair rule per resolution mode),
//! [`integrator`] (the predictor-corrector, once for host vectors and tensors),
//! [`engine`] (the fused host engine and the tensor engine of single resolution), and the
//! two drivers behind one [`Solver`] trait: [`Simulation`] and [`DualSimulation`].
//! [`checkpoint`] writes and reads the restart file of either. Depends on
//! `mrflow-graphs` (geometry, body force, neighbour search) and `mrflow-multires`.
//!
//! ```
//! use mrflow_sph::{Scene, Simulation};
//! use std::path::Path;
//!
//! let yaml = r#"
//! name: tiny-rpf
//! box: [1.0, 2.0]
//! periodic: [true, true]
//! dx: 0.1
//! fluid: { density: 1.0, viscosity: 0.1, sound_speed: 10.0, background_pressure: 5.0 }
//! body_force: { kind: reverse_poiseuille, magnitude: 1.0 }
//! t_end: 0.01
//! dt: 0.001
//! output: { every: 5 }
//! "#;
//! let scene = Scene::from_yaml(yaml, Path::new("tiny.yaml"), &[]).unwrap();
//! let mut sim = Simulation::new(&scene, &burn::tensor::Device::default()).unwrap();
//! while !sim.finished() {
//!     sim.advance().unwrap();
//! }
//! let p = sim.particles().unwrap();
//! assert_eq!(p.len(), 200);
//! assert!(p.velocities[0] > 0.0); // pushed along +x below mid-height
//! ```
#![warn(missing_docs)]

/// Analytic solutions: reverse Poiseuille series, Taylor-Green decay.
pub mod analytic;
/// The restart file of both solvers.
pub mod checkpoint;
/// Damping zones: a periodic channel made an inflow/outflow channel.
pub mod damping;
/// Dual-resolution SPH with splitting and merging.
pub mod dual;
/// The single-resolution engines (fused host loop and tensor operations).
pub mod engine;
/// Error type.
pub mod error;
/// The host force loop and the pair rules of single and dual resolution.
pub mod forces;

#[cfg(test)]
mod free_surface_tests;
/// The predictor-corrector time integration.
pub mod integrator;
/// Smoothing kernels.
pub mod kernel;
/// Host-side particle sets, initial lattices, jitter and initial velocity.
pub mod particles;
/// Equation of state, body force, time-step bound.
pub mod physics;
/// Published reference solutions (the lid-driven cavity's centre lines) and the sampling
/// that compares a particle set with them.
pub mod reference;
/// Scene files.
pub mod scene;
/// The single-resolution driver.
pub mod simulation;
/// One interface for both drivers: frames, snapshots, the clock.
pub mod solver;
/// The solver a scene needs, started or restored.
pub mod start;
/// State files a scene may start from.
pub mod state_file;
/// Verlet neighbour list.
pub mod verlet;
/// Solid walls (Adami, Hu & Adams 2012): wall particles and their boundary condition.
pub mod walls;

pub use dual::DualSimulation;
pub use error::SphError;
pub use particles::Particles;
pub use physics::{Limiter, Physics, TaitEos, TimeStepBound};
pub use scene::{EngineKind, Precision, Scene};
pub use simulation::Simulation;
pub use solver::{Frame, Snapshot, Solver};
pub use start::{restore, start};
