//! The single-resolution driver: time-step control, neighbour-list upkeep and the checks
//! that stop a run with a clear message instead of letting it blow up silently.

use burn::tensor::Device;
use mrflow_graphs::{Radius, SearchMethod, search};

use crate::SphError;
use crate::engine::{Engine, FusedEngine, StepStats, TensorEngine};
use crate::forces::max_norm;
use crate::kernel::quintic::SUPPORT;
use crate::particles::Particles;
use crate::physics::Physics;
use crate::scene::{EngineKind, Precision, Scene, Start, TransportVelocity};
use crate::solver::{self, Counters, FINE, Frame, Snapshot, Solver, first_non_finite};
use crate::verlet::VerletList;
use crate::walls::{WallParticles, check_escaped};

/// Fraction of the intended displacement (summed since the start) that may be lost to
/// rounding before the run is stopped as frozen. A healthy f32 run loses well under 1e-3
/// (see the tests).
pub const MAX_LOST_DISPLACEMENT: f64 = 0.1;

/// The check waits until the mean intended displacement per coordinate reaches this many
/// units in the last place of the box length, so the first steps from rest (where
/// `dt^2 a` is below an ulp and honestly rounds away) do not count as a stall.
pub const STALL_CHECK_AFTER_ULPS: f64 = 10.0;

/// The particles a single-resolution scene starts from: its lattice, a relaxed random set
/// or a state file ([`Start`]), with the scene's initial velocity set on them.
///
/// # Errors
/// A state file that cannot be read or does not fit the scene; a relaxation that fails
/// (as a run would).
pub fn initial_particles(scene: &Scene, device: &Device) -> Result<Particles, SphError> {
    match &scene.start {
        None => Ok(Particles::lattice(scene)),
        Some(Start::Relaxed { steps, noise }) => relaxed(scene, *steps, *noise, device),
        Some(Start::File {
            path,
            frame,
            velocities,
        }) => {
            let mut p = crate::state_file::read(scene, path, *frame)?;
            if !velocities {
                crate::particles::initial_velocity(scene, &mut p.positions, &mut p.velocities);
            }
            Ok(p)
        }
    }
}

/// [`Start::Relaxed`]: the lattice sites displaced by Gaussian noise, then `steps` steps
/// (of the largest time step eq. (17) allows) of the fluid at rest with the transport
/// velocity and no body force; the initial velocity field is set on the relaxed
/// positions.
fn relaxed(scene: &Scene, steps: u64, noise: f64, device: &Device) -> Result<Particles, SphError> {
    let mut rest = scene.clone();
    rest.start = None;
    rest.initial_velocity = None;
    rest.body_force = None;
    rest.position_noise = 0.0;
    rest.transport_velocity = Some(
        scene
            .transport_velocity
            .clone()
            .unwrap_or(TransportVelocity {
                background_pressure: None,
                time_scale: 0.5,
            }),
    );
    // the step count, not the clock, ends a relaxation; its step is eq. (17)'s, because
    // particles that start close see forces a fixed step made for the flow does not resolve
    rest.t_end = f64::MAX;
    rest.dt = None;
    let mut particles = Particles::sites(&rest);
    crate::particles::gaussian_jitter(
        &rest,
        &mut particles.positions,
        noise * scene.dx,
        scene.seed,
    );
    let mut sim = Simulation::from_particles(&rest, particles, 0, 0.0, device)?;
    for _ in 0..steps {
        sim.advance()?;
    }
    let mut relaxed = sim.particles()?;
    tracing::debug!(
        steps,
        time = sim.time,
        mean_kinetic_energy = relaxed.mean_kinetic_energy(),
        "relaxed"
    );
    crate::particles::initial_velocity(scene, &mut relaxed.positions, &mut relaxed.velocities);
    Ok(relaxed)
}

/// A running simulation of one scene.
pub struct Simulation {
    /// The scene being simulated.
    pub scene: Scene,
    /// Its resolved physics.
    pub physics: Physics,
    engine: Box<dyn Engine>,
    neighbors: VerletList,
    /// Steps taken so far.
    pub step: u64,
    /// Simulated time so far.
    pub time: f64,
    /// Statistics of the last step (or of an evaluation of the initial state).
    pub last: StepStats,
    /// Positions of every particle, the wall particles after the fluid's.
    positions: Vec<f64>,
    /// Masses of the fluid particles.
    mass: Vec<f64>,
    /// The largest wall speed (0 without walls), a floor of the speed eq. (17) sees.
    wall_speed: f64,
    /// The flow controller's integral of the velocity error ([`crate::scene::FlowControl`]).
    flow_integral: f64,
    lost_total: f64,
    intended_total: f64,
}

impl Simulation {
    /// Starts the scene from its initial state ([`initial_particles`]) on `device` (used
    /// by the tensor engine; the fused engine runs on the host).
    ///
    /// # Errors
    /// See [`initial_particles`] and [`Simulation::from_particles`].
    pub fn new(scene: &Scene, device: &Device) -> Result<Self, SphError> {
        let particles = initial_particles(scene, device)?;
        Self::from_particles(scene, particles, 0, 0.0, device)
    }

    /// Continues the scene from a given state (a checkpoint).
    pub fn from_particles(
        scene: &Scene,
        particles: Particles,
        step: u64,
        time: f64,
        device: &Device,
    ) -> Result<Self, SphError> {
        if scene.multi_resolution.is_some() {
            return Err(SphError::Resolution {
                scene: scene.name.clone(),
                reason: "a dual-resolution scene: run it with mrflow_sph::DualSimulation \
                         (mrflow_sph::start picks the solver a scene needs)",
            });
        }
        let dim = scene.dim();
        let n = particles.mass.len();
        if particles.dim != dim
            || particles.positions.len() != n * dim
            || particles.velocities.len() != n * dim
        {
            return Err(SphError::StateShape {
                expected_dim: dim,
                dim: particles.dim,
                particles: n,
                positions: particles.positions.len(),
                velocities: particles.velocities.len(),
            });
        }
        if let Some((particle, quantity)) =
            first_non_finite(&particles.positions, &particles.velocities, dim)
        {
            return Err(SphError::NonFinite {
                step,
                time,
                particle,
                quantity,
            });
        }
        check_escaped(scene, &particles.positions, step, time)?;
        let physics = Physics::from_scene(scene)?;
        let h = physics.kernel.h;
        let skin = scene.neighbor_skin * h;
        // the wall particles, at rest, after the fluid's
        let walls = WallParticles::of(scene);
        let mut all = particles.clone();
        all.positions.extend_from_slice(&walls.positions);
        all.velocities.resize(all.positions.len(), 0.0);
        all.mass.resize(n + walls.len(), walls.mass);
        let neighbors = VerletList::new(&all.positions, physics.search_box.clone(), skin, || {
            uniform_list(&all.positions, &physics, skin)
        })?;
        let has_walls = !walls.is_empty();
        let mut engine: Box<dyn Engine> = match (scene.engine, scene.precision) {
            (EngineKind::Fused, Precision::F64) => Box::new(FusedEngine::<f64>::with_walls(
                physics.clone(),
                &all,
                has_walls.then(|| crate::forces::WallState::new(n, &walls)),
            )),
            (EngineKind::Fused, Precision::F32) => Box::new(FusedEngine::<f32>::with_walls(
                physics.clone(),
                &all,
                has_walls.then(|| crate::forces::WallState::new(n, &walls)),
            )),
            (EngineKind::Tensor, p) => Box::new(TensorEngine::with_walls(
                physics.clone(),
                &all,
                device,
                p,
                has_walls.then_some(&walls),
            )?),
        };
        let eval = engine.evaluate(&neighbors.list, neighbors.generation)?;
        let norm = |v: &[f64]| max_norm(v, dim);
        let wall_speed = walls.max_speed();
        let last = StepStats {
            max_speed: norm(&particles.velocities).max(wall_speed),
            max_accel: norm(&eval.acceleration),
            max_shift: norm(&eval.shift),
            lost_displacement: 0.0,
            intended_displacement: 0.0,
        };
        Ok(Self {
            scene: scene.clone(),
            physics,
            engine,
            neighbors,
            step,
            time,
            last,
            positions: all.positions,
            mass: particles.mass,
            wall_speed,
            flow_integral: 0.0,
            lost_total: 0.0,
            intended_total: 0.0,
        })
    }

    /// The time step of the next step: the scene's fixed `dt` after checking it against
    /// eq. (17), or the largest step eq. (17) allows, shortened to land on `t_end`.
    ///
    /// # Errors
    /// [`SphError::TimeStep`] when a fixed `dt` exceeds the bound.
    pub fn next_dt(&self) -> Result<f64, SphError> {
        solver::choose_dt(&self.physics, &self.scene, &self.last, self.step, self.time)
    }

    /// Number of steps a fixed-`dt` run takes to reach `t_end` (`None` with automatic dt).
    pub fn total_steps(&self) -> Option<u64> {
        solver::total_steps(&self.scene)
    }

    /// True once the run reached `t_end` ([`solver::finished`]).
    pub fn finished(&self) -> bool {
        solver::finished(&self.scene, self.step, self.time)
    }

    /// Continues `scene` from `snap` (a [`Solver::snapshot`] of a run of the same scene).
    ///
    /// # Errors
    /// When the snapshot does not fit the scene or holds a non-finite value.
    pub fn restore(scene: &Scene, snap: &Snapshot, device: &Device) -> Result<Self, SphError> {
        let f = &snap.frame;
        let dim = scene.dim();
        if f.kind.iter().any(|&k| k != FINE) || f.positions.len() != f.slots() * dim {
            return Err(SphError::StateShape {
                expected_dim: dim,
                dim: f.dim(),
                particles: f.slots(),
                positions: f.positions.len(),
                velocities: f.velocities.len(),
            });
        }
        let particles = Particles {
            dim,
            positions: f.positions.clone(),
            velocities: f.velocities.clone(),
            mass: f.mass.clone(),
        };
        let mut sim = Self::from_particles(scene, particles, snap.counters.step, f.time, device)?;
        sim.last = snap.counters.last;
        sim.flow_integral = snap.counters.flow_integral;
        Ok(sim)
    }

    /// The fluid's mass-weighted mean velocity along `axis`.
    ///
    /// # Errors
    /// When the engine's velocities cannot be read.
    pub fn mean_velocity(&self, axis: usize) -> Result<f64, SphError> {
        let v = self.engine.velocities()?;
        Ok(solver::mean_velocity(
            &self.mass,
            &v,
            self.physics.dim,
            axis,
        ))
    }

    /// The body force's current component along the flow controller's axis (the scene's
    /// without a controller; 0 without a constant body force).
    pub fn driving_acceleration(&self) -> f64 {
        solver::driving_acceleration(&self.scene, &self.physics)
    }

    /// The flow controller's body force for the next step of length `dt` (see
    /// [`crate::scene::FlowControl`]), set on the engine.
    fn control_flow(&mut self, dt: f64) -> Result<(), SphError> {
        let mut integral = self.flow_integral;
        let force = solver::controlled_body_force(
            &self.scene,
            |axis| self.mean_velocity(axis),
            &mut integral,
            dt,
        )?;
        self.flow_integral = integral;
        if let Some(force) = force {
            self.engine.set_body_force(Some(force.clone()));
            self.physics.body_force = Some(force);
        }
        Ok(())
    }

    /// Advances one step and checks the result.
    pub fn advance(&mut self) -> Result<StepStats, SphError> {
        let dt = self.next_dt()?;
        self.control_flow(dt)?;
        self.engine.set_damping_time(self.time);
        if let Some(d) = &mut self.physics.damping {
            d.set_time(self.time);
        }
        let margin =
            dt * (self.last.max_speed + self.last.max_shift + 0.5 * dt * self.last.max_accel);
        let (physics, positions) = (&self.physics, &self.positions);
        let skin = self.neighbors.skin();
        self.neighbors.update(positions, margin, false, || {
            uniform_list(positions, physics, skin)
        })?;
        let mut stats = self
            .engine
            .step(dt, &self.neighbors.list, self.neighbors.generation)?;
        stats.max_speed = stats.max_speed.max(self.wall_speed);
        self.step += 1;
        self.time = solver::next_time(&self.scene, self.step, self.time, dt);
        let positions = self.engine.positions()?;
        if let Some((i, quantity)) = first_non_finite(&positions, &[], self.physics.dim) {
            return Err(self.non_finite(i, quantity));
        }
        let fluid = &positions[..self.mass.len() * self.physics.dim];
        check_escaped(&self.scene, fluid, self.step, self.time)?;
        if !stats.max_speed.is_finite() {
            let v = self.engine.velocities()?;
            let i = first_non_finite(&[], &v, self.physics.dim).map_or(0, |(i, _)| i);
            return Err(self.non_finite(i, "velocity"));
        }
        self.positions = positions;
        self.lost_total += stats.lost_displacement;
        self.intended_total += stats.intended_displacement;
        let coords = (self.mass.len() * self.physics.dim).max(1) as f64;
        let eps = match self.scene.precision {
            Precision::F32 => f32::EPSILON as f64,
            Precision::F64 => f64::EPSILON,
        };
        let ulp = eps * self.scene.box_size.iter().fold(0.0f64, |a, &b| a.max(b));
        if self.intended_total / coords > STALL_CHECK_AFTER_ULPS * ulp
            && self.lost_displacement_fraction() > MAX_LOST_DISPLACEMENT
        {
            return Err(SphError::PrecisionStall {
                step: self.step,
                lost: 100.0 * self.lost_displacement_fraction(),
                precision: self.scene.precision.name(),
                dt,
            });
        }
        self.last = stats;
        Ok(stats)
    }

    /// Fraction of the displacement intended since the start that rounding dropped.
    pub fn lost_displacement_fraction(&self) -> f64 {
        if self.intended_total > 0.0 {
            self.lost_total / self.intended_total
        } else {
            0.0
        }
    }

    fn non_finite(&self, particle: usize, quantity: &'static str) -> SphError {
        SphError::NonFinite {
            step: self.step,
            time: self.time,
            particle,
            quantity,
        }
    }

    /// The current state of the fluid particles (without the wall particles), on the host.
    pub fn particles(&self) -> Result<Particles, SphError> {
        let values = self.mass.len() * self.physics.dim;
        let mut velocities = self.engine.velocities()?;
        velocities.truncate(values);
        Ok(Particles {
            dim: self.physics.dim,
            positions: self.positions[..values].to_vec(),
            velocities,
            mass: self.mass.clone(),
        })
    }

    /// Density and acceleration of the fluid particles at the current state.
    pub fn evaluate(&mut self) -> Result<crate::engine::Evaluation, SphError> {
        let mut e = self
            .engine
            .evaluate(&self.neighbors.list, self.neighbors.generation)?;
        let (n, dim) = (self.mass.len(), self.physics.dim);
        e.density.truncate(n);
        e.acceleration.truncate(n * dim);
        e.shift.truncate(n * dim);
        Ok(e)
    }

    /// Number of neighbour-list rebuilds so far, and the current number of listed pairs.
    pub fn neighbor_stats(&self) -> (u64, usize) {
        (self.neighbors.rebuilds, self.neighbors.list.n_edges())
    }

    /// A description of the engine.
    pub fn describe(&self) -> String {
        self.engine.describe()
    }
}

/// Pairs within `3h + skin` of `positions` (the cell list).
pub(crate) fn uniform_list(
    positions: &[f64],
    physics: &Physics,
    skin: f64,
) -> Result<mrflow_graphs::NeighborList, SphError> {
    Ok(search(
        positions,
        Radius::Uniform(SUPPORT * physics.kernel.h + skin),
        &physics.search_box,
        SearchMethod::CellList,
        false,
    )?)
}

impl Solver for Simulation {
    fn scene(&self) -> &Scene {
        &self.scene
    }

    fn step(&self) -> u64 {
        self.step
    }

    fn time(&self) -> f64 {
        self.time
    }

    fn last(&self) -> StepStats {
        self.last
    }

    fn advance(&mut self) -> Result<StepStats, SphError> {
        Simulation::advance(self)
    }

    fn frame(&self) -> Result<Frame, SphError> {
        let p = self.particles()?;
        Ok(Frame {
            time: self.time,
            kind: vec![FINE; p.len()],
            positions: p.positions,
            velocities: p.velocities,
            mass: p.mass,
        })
    }

    fn snapshot(&self) -> Result<Snapshot, SphError> {
        Ok(Snapshot {
            frame: self.frame()?,
            density: Vec::new(),
            counters: Counters {
                step: self.step,
                last: self.last,
                totals: Default::default(),
                flow_integral: self.flow_integral,
            },
        })
    }

    fn n_particles(&self) -> usize {
        self.mass.len()
    }

    fn n_slots(&self) -> usize {
        self.mass.len()
    }

    fn describe(&self) -> String {
        self.engine.describe()
    }
}
