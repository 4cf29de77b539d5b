//! The fused CPU engine: the host force loop of [`crate::forces`] with the
//! single-resolution pair rule, in `f32` or `f64`, integrated by
//! [`crate::integrator::predictor_corrector`].

use mrflow_graphs::{NeighborList, Real};

use super::{Engine, Evaluation, StepStats};
use crate::SphError;
use crate::forces::{self, State, Uniform, WallState, max_norm};
use crate::integrator::{Rates, Step, predictor_corrector};
use crate::particles::Particles;
use crate::physics::Physics;

/// Per-particle state of the fused engine.
pub struct FusedEngine<T: Real> {
    physics: Physics,
    rule: Uniform<T>,
    pos: Vec<T>,
    vel: Vec<T>,
    mass: Vec<T>,
    walls: Option<WallState<T>>,
}

impl<T: Real> FusedEngine<T> {
    /// An engine holding `particles` (converted to `T`).
    pub fn new(physics: Physics, particles: &Particles) -> Self {
        Self::with_walls(physics, particles, None)
    }

    /// An engine holding `particles`, the last of which are the wall particles `walls`
    /// describes (at rest in the state: they never move, and their wall's velocity enters
    /// the boundary condition only).
    pub fn with_walls(
        physics: Physics,
        particles: &Particles,
        walls: Option<WallState<T>>,
    ) -> Self {
        let conv = |v: &[f64]| v.iter().map(|&x| T::of(x)).collect::<Vec<T>>();
        Self {
            rule: Uniform::new(physics.kernel),
            pos: conv(&particles.positions),
            vel: conv(&particles.velocities),
            mass: conv(&particles.mass),
            physics,
            walls,
        }
    }

    fn rates(&self, nl: &NeighborList, pos: &[T], vel: &[T]) -> forces::Forces<T> {
        let state = State {
            positions: pos,
            velocities: vel,
            mass: &self.mass,
        };
        forces::evaluate_with_walls(
            &self.physics,
            &self.rule,
            nl,
            state,
            forces::DensityFrom::Summation,
            self.walls.as_ref(),
        )
    }
}

/// The statistics of a host step: largest speed, acceleration and shift, and the
/// displacement rounding dropped (`x` is the state before the step).
pub(crate) fn host_step_stats<T: Real>(x: &[T], step: &Step<Vec<T>>, dim: usize) -> StepStats {
    let shift = |r: &Rates<Vec<T>>| r.shift.as_ref().map_or(0.0, |s| max_norm(s, dim));
    let (mut lost, mut intended) = (0.0f64, 0.0f64);
    for ((&x, &new), &inc) in x.iter().zip(&step.position).zip(&step.increment) {
        lost += ((new - x) - inc).abs().f64();
        intended += inc.abs().f64();
    }
    StepStats {
        max_speed: max_norm(&step.velocity, dim),
        max_accel: max_norm(&step.predictor.acceleration, dim)
            .max(max_norm(&step.corrector.acceleration, dim)),
        max_shift: shift(&step.predictor).max(shift(&step.corrector)),
        lost_displacement: lost,
        intended_displacement: intended,
    }
}

impl<T: Real> Engine for FusedEngine<T> {
    fn step(
        &mut self,
        dt: f64,
        nl: &NeighborList,
        _generation: u64,
    ) -> Result<StepStats, SphError> {
        let step = predictor_corrector(&self.pos, &self.vel, dt, |x, v| {
            let f = self.rates(nl, x, v);
            Ok::<_, SphError>(Rates {
                acceleration: f.acceleration,
                shift: f.shift,
            })
        })?;
        let stats = host_step_stats(&self.pos, &step, self.physics.dim);
        self.pos = step.position;
        self.vel = step.velocity;
        for x in self.pos.chunks_exact_mut(self.physics.dim) {
            self.physics.geometry.wrap(x);
        }
        Ok(stats)
    }

    fn positions(&self) -> Result<Vec<f64>, SphError> {
        Ok(self.pos.iter().map(|x| x.f64()).collect())
    }

    fn velocities(&self) -> Result<Vec<f64>, SphError> {
        Ok(self.vel.iter().map(|x| x.f64()).collect())
    }

    fn evaluate(&mut self, nl: &NeighborList, _generation: u64) -> Result<Evaluation, SphError> {
        let f = match &self.walls {
            Some(walls) => {
                let state = State {
                    positions: &self.pos,
                    velocities: &self.vel,
                    mass: &self.mass,
                };
                forces::evaluate_measuring_walls(
                    &self.physics,
                    &self.rule,
                    nl,
                    state,
                    forces::DensityFrom::Summation,
                    walls,
                )
            }
            None => self.rates(nl, &self.pos, &self.vel),
        };
        let host = |v: &[T]| v.iter().map(|x| x.f64()).collect();
        Ok(Evaluation {
            density: host(&f.density),
            shift: f
                .shift
                .as_deref()
                .map_or_else(|| vec![0.0; f.acceleration.len()], host),
            acceleration: host(&f.acceleration),
            wall_force: f.wall_force,
        })
    }

    fn set_body_force(&mut self, force: Option<mrflow_graphs::BodyForce>) {
        self.physics.body_force = force;
    }

    fn set_damping_time(&mut self, t: f64) {
        if let Some(d) = &mut self.physics.damping {
            d.set_time(t);
        }
    }

    fn describe(&self) -> String {
        format!(
            "fused {} on the host ({} rayon threads)",
            T::NAME,
            rayon::current_num_threads()
        )
    }
}
