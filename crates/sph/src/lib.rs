//! Weakly compressible SPH on Burn tensors: the ground-truth solver of mrflow.
//!
//! Implements the scheme of the seed report's appendix F (REFERENCE.md section 1): the
//! quintic spline kernel (eq. 8), summation density (eq. 10), the Adami-type momentum
//! equation with inter-particle averaged pressure and viscosity (eq. 12), the Tait equation
//! of state with background pressure (eq. 13), predictor-corrector time integration
//! (eqs. 14-16) and the time-step bound (eq. 17). Two engines compute the same equations:
//! [`engine::TensorEngine`] on any Burn device, [`engine::FusedEngine`] as a fused host
//! kernel (rayon across particles).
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
/// Dual-resolution SPH with splitting and merging.
pub mod dual;
/// Force evaluation and integration engines (tensor and fused).
pub mod engine;
/// Error type.
pub mod error;
/// Smoothing kernels.
pub mod kernel;
/// Host-side particle sets and initial lattices.
pub mod particles;
/// Equation of state, body force, time-step bound.
pub mod physics;
/// Scene files.
pub mod scene;
/// The simulation driver.
pub mod simulation;
/// Verlet neighbour list.
pub mod verlet;

pub use error::SphError;
pub use particles::Particles;
pub use physics::{Physics, TaitEos, TimeStepBound};
pub use scene::{EngineKind, Precision, Scene};
pub use simulation::Simulation;
