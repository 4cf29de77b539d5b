//! Dual-resolution WCSPH (Hu et al. 2017, CMAME 324:278; `docs/equations.md`): fine
//! particles of spacing `dx` in the scene's fine region, coarse ones of spacing `2 dx`
//! elsewhere; a smoothing length and a mass per particle, pairwise `h_ij = (h_i + h_j)/2`,
//! the density integrated by the continuity equation (volume form) and reset every
//! `density_reinit` steps by eq. (11) of Bohaju et al. 2023 (`V_j = m_j/rho_j` of the
//! current densities), then scaled so that a fluid filling its box keeps its volume
//! `M / rho0` (eq. 11 is normalised and keeps a drifted mean), and the time step of the
//! finest `h`. The forces are the host force loop of
//! [`crate::forces`] with the [`TwoLevels`](crate::forces::TwoLevels) pair rule (which explains its one change to
//! eq. 12), integrated by the same predictor-corrector as the single-resolution engines.
//!
//! Every `every` steps a pass of the multires kit splits coarse particles that entered the
//! fine region and merges fine ones that entered the coarse region (planned on the host,
//! applied as tensor operations on the device). The state lives in `capacity` node slots;
//! the force loops run over the live particles in slot order.
//!
//! Walls ([`crate::walls`]) are fine particles on the fine lattice, `ceil(4.5 h / dx)`
//! layers deep (a coarse particle meets them with `h_ij = 1.5 h`), after the fluid in the
//! force loops; a body must lie in the fine region. The continuity equation sees a wall
//! neighbour with its wall's velocity and its extrapolated density, eq. (11) leaves walls
//! out (it is normalised), and a fluid particle through a wall stops the run.

use burn::tensor::{DType, Device, Tensor, TensorData};
use mrflow_graphs::{NeighborList, PeriodicBox, Radius, SearchMethod, search};
use mrflow_multires::apply::{Nodes, PlanTensors, apply};
use mrflow_multires::{AssignParams, Capacity, NodeView, PlanReport, Region, plan};

use crate::SphError;
use crate::engine::StepStats;
use crate::forces::{self, State, TwoLevels, max_norm};
use crate::integrator::{Rates, predictor_corrector};
use crate::kernel::quintic::SUPPORT;
use crate::particles::{initial_velocity, jitter};
use crate::physics::Physics;
use crate::scene::{DensityReset, DualDensity, MultiResolution, Scene};
pub use crate::solver::PassTotals;
use crate::solver::{
    self, COARSE, Counters, EMPTY, FINE, Frame, Snapshot, Solver, first_non_finite,
};
use crate::verlet::VerletList;
use crate::walls::{WallParticles, check_escaped};
use std::borrow::Cow;

/// The live particles in slot order.
#[derive(Clone, Debug, Default, PartialEq)]
struct Live {
    /// Slot of each live particle, ascending.
    slot: Vec<u32>,
    pos: Vec<f64>,
    vel: Vec<f64>,
    mass: Vec<f64>,
    /// Density, integrated by the continuity equation.
    rho: Vec<f64>,
    coarse: Vec<bool>,
}

impl Live {
    /// The live slots of node arrays (`kind` [`EMPTY`], [`FINE`] or [`COARSE`]).
    fn from_slots(frame: &Frame, density: &[f64]) -> Self {
        let dim = frame.dim();
        let mut live = Self::default();
        for (s, &kind) in frame.kind.iter().enumerate() {
            if kind == EMPTY {
                continue;
            }
            live.slot.push(s as u32);
            live.pos
                .extend_from_slice(&frame.positions[s * dim..(s + 1) * dim]);
            live.vel
                .extend_from_slice(&frame.velocities[s * dim..(s + 1) * dim]);
            live.mass.push(frame.mass[s]);
            live.rho.push(density[s]);
            live.coarse.push(kind == COARSE);
        }
        live
    }

    /// The node slots: each live particle in its slot, empty slots zero with kind -1;
    /// and the densities per slot.
    fn to_slots(&self, capacity: usize, dim: usize, time: f64) -> (Frame, Vec<f64>) {
        let mut f = Frame {
            time,
            positions: vec![0.0; capacity * dim],
            velocities: vec![0.0; capacity * dim],
            mass: vec![0.0; capacity],
            kind: vec![EMPTY; capacity],
        };
        let mut density = vec![0.0; capacity];
        for (i, &s) in self.slot.iter().enumerate() {
            let s = s as usize;
            f.positions[s * dim..(s + 1) * dim].copy_from_slice(&self.pos[i * dim..(i + 1) * dim]);
            f.velocities[s * dim..(s + 1) * dim].copy_from_slice(&self.vel[i * dim..(i + 1) * dim]);
            f.mass[s] = self.mass[i];
            density[s] = self.rho[i];
            f.kind[s] = if self.coarse[i] { COARSE } else { FINE };
        }
        (f, density)
    }
}

/// A dual-resolution simulation.
pub struct DualSimulation {
    scene: Scene,
    physics: Physics,
    region: Region,
    params: AssignParams,
    capacity: Capacity,
    every: u64,
    /// Steps between resets of the density by eq. (11).
    reinit: u64,
    /// Continuity (integrated) or summation density.
    density: DualDensity,
    /// Whether each reset restores the fluid's volume `M / rho0` (a confined fluid).
    conserve_volume: bool,
    /// `delta c0`, the continuity density's diffusion coefficient less the pair's `h`.
    diffusion: f64,
    /// Whether the reset takes eq. (10) where a particle's neighbours are of its size.
    local_summation: bool,
    /// Smoothing length of fine and coarse particles.
    h: [f64; 2],
    device: Device,
    live: Live,
    /// The wall particles, if the scene has walls.
    walls: Option<(WallParticles, forces::WallState<f64>)>,
    /// Masses of the live particles and then the walls'.
    mass_all: Vec<f64>,
    /// Coarse flags of the live particles and then the walls' (fine).
    coarse_all: Vec<bool>,
    /// The flow controller's integral of the velocity error.
    flow_integral: f64,
    neighbors: VerletList,
    /// Steps taken.
    pub step: u64,
    /// Simulated time.
    pub time: f64,
    /// What the passes did.
    pub totals: PassTotals,
    /// The last pass's report.
    pub last_pass: Option<PlanReport>,
    last: StepStats,
}

/// The state a dual-resolution run exposes: the live particles and their resolution.
#[derive(Clone, Debug, PartialEq)]
pub struct DualState {
    /// Live particles (positions, velocities, masses), in slot order.
    pub particles: crate::Particles,
    /// Whether each is coarse.
    pub coarse: Vec<bool>,
    /// Node slot of each.
    pub slot: Vec<u32>,
    /// Density of each (last evaluation).
    pub density: Vec<f64>,
}

/// Node slots of a [`Snapshot`] as the multires kit's node tensors on `device` (f64), the
/// density as the one carried field.
pub fn nodes(snap: &Snapshot, device: &Device) -> Nodes {
    let f = &snap.frame;
    let c = f.slots();
    let dim = f.dim();
    let t = |data: Vec<f64>, cols: usize| {
        Tensor::<2>::from_data(TensorData::new(data, [c, cols]), (device, DType::F64))
    };
    let flag = |want: fn(i32) -> bool| {
        f.kind
            .iter()
            .map(|&k| f64::from(u8::from(want(k))))
            .collect()
    };
    Nodes {
        positions: t(f.positions.clone(), dim),
        velocities: t(f.velocities.clone(), dim),
        masses: t(f.mass.clone(), 1),
        live: t(flag(|k| k != EMPTY), 1),
        coarse: t(flag(|k| k == COARSE), 1),
        fields: Some(t(snap.density.clone(), 1)),
    }
}

impl DualSimulation {
    /// Sets up the scene's initial state: per coarse cell (spacing `2 dx`), one coarse
    /// particle at the cell centre if the centre lies outside the fine region, else
    /// `2^dim` fine ones at the centre `+- dx/2`; then the scene's jitter (in units of each
    /// particle's spacing) and initial velocity, as in single resolution.
    ///
    /// # Errors
    /// When the scene has no `multi_resolution` section, its region does not fit the box,
    /// or the node capacity is smaller than the initial particle count.
    pub fn new(scene: &Scene, device: &Device) -> Result<Self, SphError> {
        let mr = scene
            .multi_resolution
            .as_ref()
            .ok_or_else(|| SphError::Resolution {
                scene: scene.name.clone(),
                reason: "a dual-resolution run needs a multi_resolution section",
            })?;
        let physics = Physics::from_scene(scene)?;
        let region = Region::new(
            mr.fine_region.clone(),
            physics.geometry.clone(),
            "multi_resolution.fine_region",
        )?;
        let (mut positions, coarse) = initial_lattice(scene, &region);
        jitter(scene, &mut positions, |i| {
            scene.dx * if coarse[i] { 2.0 } else { 1.0 }
        });
        let dim = scene.dim();
        let mut velocities = vec![0.0; positions.len()];
        initial_velocity(scene, &mut positions, &mut velocities);
        let rho0 = scene.fluid.density;
        let mass: Vec<f64> = coarse
            .iter()
            .map(|&c| rho0 * (if c { 2.0 * scene.dx } else { scene.dx }).powi(dim as i32))
            .collect();
        let n = coarse.len();
        let live = Live {
            slot: (0..n as u32).collect(),
            pos: positions,
            vel: velocities,
            rho: vec![rho0; n],
            mass,
            coarse,
        };
        // the lattice's masses are rho0 dx^dim: its density is rho0 (plain summation,
        // eq. 10, would be several percent off at the interface, where kernels of two
        // lengths meet; eq. 11 returns a uniform density as it is)
        let mut sim = Self::assemble(scene, mr, physics, region, live, device)?;
        let e = sim.forces(&sim.live.pos, &sim.live.vel, &sim.live.rho);
        sim.last = StepStats {
            max_speed: max_norm(&sim.live.vel, dim).max(sim.wall_speed()),
            max_accel: max_norm(&e.acceleration, dim),
            max_shift: e.shift.as_deref().map_or(0.0, |s| max_norm(s, dim)),
            ..Default::default()
        };
        Ok(sim)
    }

    /// The solver around `live`: capacity, assignment parameters, neighbour list.
    fn assemble(
        scene: &Scene,
        mr: &MultiResolution,
        physics: Physics,
        region: Region,
        live: Live,
        device: &Device,
    ) -> Result<Self, SphError> {
        let dx = scene.dx;
        let n = live.mass.len();
        let fine_only: usize = scene
            .box_size
            .iter()
            .map(|&l| (l / dx).round() as usize)
            .product();
        let nodes = mr.capacity.unwrap_or(fine_only);
        if nodes < n {
            return Err(mrflow_multires::MultiresError::Capacity {
                capacity: nodes,
                live: n,
                wanted: 0,
                needed: n,
                short: n - nodes,
            }
            .into());
        }
        let slots = mr.slots.unwrap_or((nodes / 16).max(16));
        let params = AssignParams {
            dx_fine: dx,
            hysteresis: mr.hysteresis * dx,
            max_group_radius: mr.max_group_radius * dx,
        };
        params.validate()?;
        let h_f = physics.kernel.h;
        let h = [h_f, 2.0 * h_f];
        let diffusion = mr.density_diffusion * physics.sound_speed;
        let skin = scene.neighbor_skin * h_f;
        let walls = WallParticles::of(scene);
        let walls = (!walls.is_empty()).then(|| {
            let state = forces::WallState::new(n, &walls);
            (walls, state)
        });
        let (mass_all, coarse_all) = with_walls(&live, walls.as_ref());
        let all = extend(
            &live.pos,
            walls.as_ref().map(|(w, _)| w.positions.as_slice()),
        );
        let geometry = physics.search_box.clone();
        let neighbors = VerletList::new(&all, geometry.clone(), skin, || {
            mixed_list(&all, &coarse_all, &geometry, h, skin)
        })?;
        Ok(Self {
            scene: scene.clone(),
            physics,
            region,
            params,
            capacity: Capacity {
                nodes,
                merges: slots,
                splits: slots,
            },
            every: mr.every,
            reinit: mr.density_reinit,
            density: mr.density,
            // hybrid: eq. (10) holds the volume away from the interface, and the resets
            // by eq. (11) tie the interface's densities to it
            conserve_volume: mr.conserve_volume
                && scene.fluid.region.is_none()
                && mr.density == DualDensity::Continuity,
            diffusion,
            local_summation: mr.density_reset == DensityReset::LocalSummation
                && scene.fluid.region.is_none(),
            h,
            device: device.clone(),
            live,
            walls,
            mass_all,
            coarse_all,
            flow_integral: 0.0,
            neighbors,
            step: 0,
            time: 0.0,
            totals: PassTotals::default(),
            last_pass: None,
            last: StepStats::default(),
        })
    }

    /// Continues `scene` from `snap`; the run then goes on exactly as if it had not
    /// stopped (tested).
    ///
    /// # Errors
    /// When the snapshot does not fit the scene (slot count, dimension) or holds a
    /// non-finite value.
    pub fn restore(scene: &Scene, snap: &Snapshot, device: &Device) -> Result<Self, SphError> {
        let mut sim = Self::new(scene, device)?;
        let dim = scene.dim();
        let c = sim.capacity.nodes;
        let f = &snap.frame;
        if f.slots() != c
            || f.mass.len() != c
            || snap.density.len() != c
            || f.positions.len() != c * dim
            || f.velocities.len() != c * dim
        {
            return Err(SphError::StateShape {
                expected_dim: dim,
                dim: f.dim(),
                particles: f.slots(),
                positions: f.positions.len(),
                velocities: f.velocities.len(),
            });
        }
        sim.live = Live::from_slots(f, &snap.density);
        if let Some((i, quantity)) = first_non_finite(&sim.live.pos, &sim.live.vel, dim) {
            return Err(SphError::NonFinite {
                step: snap.counters.step,
                time: f.time,
                particle: sim.live.slot[i] as usize,
                quantity,
            });
        }
        check_escaped(scene, &sim.live.pos, snap.counters.step, f.time)?;
        sim.step = snap.counters.step;
        sim.time = f.time;
        sim.totals = snap.counters.totals;
        sim.last = snap.counters.last;
        sim.flow_integral = snap.counters.flow_integral;
        sim.refresh_walls();
        sim.update_neighbors(0.0, true)?;
        Ok(sim)
    }

    /// The fine region.
    pub fn region(&self) -> &Region {
        &self.region
    }

    /// Node capacity and slots per pass.
    pub fn capacity(&self) -> Capacity {
        self.capacity
    }

    /// Number of live particles.
    pub fn len(&self) -> usize {
        self.live.mass.len()
    }

    /// True when no particle is live.
    pub fn is_empty(&self) -> bool {
        self.live.mass.is_empty()
    }

    /// Neighbour-list rebuilds so far and listed pairs now.
    pub fn neighbor_stats(&self) -> (u64, usize) {
        (self.neighbors.rebuilds, self.neighbors.list.n_edges())
    }

    /// The current state.
    pub fn state(&self) -> DualState {
        DualState {
            particles: crate::Particles {
                dim: self.scene.dim(),
                positions: self.live.pos.clone(),
                velocities: self.live.vel.clone(),
                mass: self.live.mass.clone(),
            },
            coarse: self.live.coarse.clone(),
            slot: self.live.slot.clone(),
            density: self.live.rho.clone(),
        }
    }

    /// The time step: the scene's fixed one (checked against eq. 17 at the finest `h`) or
    /// the largest eq. (17) allows.
    ///
    /// # Errors
    /// [`SphError::TimeStep`] when a fixed `dt` exceeds the bound.
    pub fn next_dt(&self) -> Result<f64, SphError> {
        solver::choose_dt(&self.physics, &self.scene, &self.last, self.step, self.time)
    }

    /// One step of the predictor-corrector, then a split/merge pass if one is due.
    ///
    /// # Errors
    /// A time step beyond eq. (17), a non-finite state, or too few node slots.
    pub fn advance(&mut self) -> Result<StepStats, SphError> {
        let dt = self.next_dt()?;
        let dim = self.scene.dim();
        let live = &self.live;
        let mut integral = self.flow_integral;
        if let Some(force) = solver::controlled_body_force(
            &self.scene,
            |axis| Ok(solver::mean_velocity(&live.mass, &live.vel, dim, axis)),
            &mut integral,
            dt,
        )? {
            self.physics.body_force = Some(force);
        }
        self.flow_integral = integral;
        if let Some(d) = &mut self.physics.damping {
            d.set_time(self.time);
        }
        let margin =
            dt * (self.last.max_speed + self.last.max_shift + 0.5 * dt * self.last.max_accel);
        self.update_neighbors(margin, false)?;
        // the density goes with the predictor-corrector: the predictor's rate takes it to
        // the half step, where the corrector's rate takes it over the whole step
        let start = std::mem::take(&mut self.live.rho);
        let mut stage = start.clone();
        let mut corrected = false;
        let step = predictor_corrector(&self.live.pos, &self.live.vel, dt, |x, v| {
            let f = self.forces(x, v, &stage);
            stage = match f.density_rate.as_deref() {
                Some(rate) => {
                    let c = if corrected { dt } else { 0.5 * dt };
                    let integrated = start.iter().zip(rate).map(|(r, d)| r + c * d);
                    if f.summed.is_empty() {
                        integrated.collect()
                    } else {
                        // hybrid: eq. (10) of the evaluated state where it was taken
                        integrated
                            .zip(&f.summed)
                            .zip(&f.density)
                            .map(|((r, &s), &d)| if s { d } else { r })
                            .collect()
                    }
                }
                // summation: the density of the evaluated state
                None => f.density,
            };
            corrected = true;
            Ok::<_, SphError>(Rates {
                acceleration: f.acceleration,
                shift: f.shift,
            })
        })?;
        self.live.rho = stage;
        let mut stats = crate::engine::fused::host_step_stats(&self.live.pos, &step, dim);
        stats.max_speed = stats.max_speed.max(self.wall_speed());
        self.live.pos = step.position;
        self.live.vel = step.velocity;
        for x in self.live.pos.chunks_exact_mut(dim) {
            self.physics.geometry.wrap(x);
        }
        self.step += 1;
        self.time = solver::next_time(&self.scene, self.step, self.time, dt);
        if let Some((i, quantity)) = first_non_finite(&self.live.pos, &self.live.vel, dim) {
            return Err(SphError::NonFinite {
                step: self.step,
                time: self.time,
                particle: self.live.slot[i] as usize,
                quantity,
            });
        }
        check_escaped(&self.scene, &self.live.pos, self.step, self.time)?;
        self.last = stats;
        if let Some(i) = self
            .live
            .rho
            .iter()
            .position(|r| !r.is_finite() || *r <= 0.0)
        {
            return Err(SphError::NonFinite {
                step: self.step,
                time: self.time,
                particle: self.live.slot[i] as usize,
                quantity: "density (or not positive)",
            });
        }
        if self.density != DualDensity::Summation && self.step.is_multiple_of(self.reinit) {
            self.update_neighbors(0.0, false)?;
            self.reset_density();
            if self.conserve_volume {
                self.restore_volume();
            }
        }
        if self.step.is_multiple_of(self.every) {
            self.pass()?;
        }
        Ok(self.last)
    }

    /// The slots now and their densities.
    fn slots(&self) -> (Frame, Vec<f64>) {
        self.live
            .to_slots(self.capacity.nodes, self.scene.dim(), self.time)
    }

    /// One split/merge pass now.
    ///
    /// # Errors
    /// With the numbers when the node capacity is too small for the splits due.
    pub fn pass(&mut self) -> Result<PlanReport, SphError> {
        let dim = self.scene.dim();
        let (frame, density) = self.slots();
        let live = frame.live();
        let coarse: Vec<bool> = frame.kind.iter().map(|&k| k == COARSE).collect();
        let view = NodeView {
            positions: &frame.positions,
            masses: &frame.mass,
            live: &live,
            coarse: &coarse,
        };
        let p = plan(&self.region, self.time, view, &self.params, &self.capacity)?;
        p.check_capacity()?;
        let report = p.report;
        self.totals.passes += 1;
        self.totals.deferred += (report.merge_overflow + report.split_overflow) as u64;
        self.last_pass = Some(report);
        if report.merges + report.splits == 0 {
            return Ok(report);
        }
        let before = Moments::of(&self.live.mass, &self.live.vel, dim);
        let snap = Snapshot {
            frame,
            density,
            counters: Counters::default(),
        };
        let out = apply(
            nodes(&snap, &self.device),
            &PlanTensors::new(&p, &self.device, DType::F64),
            &self.physics.geometry,
            self.scene.dx,
        );
        self.live = read_nodes(out, dim)?;
        let after = Moments::of(&self.live.mass, &self.live.vel, dim);
        self.record(&report, &before, &after);
        check_escaped(&self.scene, &self.live.pos, self.step, self.time)?;
        self.refresh_walls();
        self.update_neighbors(0.0, true)?;
        Ok(report)
    }

    /// Adds a pass's merges, splits and conservation errors to the totals.
    fn record(&mut self, report: &PlanReport, before: &Moments, after: &Moments) {
        let t = &mut self.totals;
        t.merges += report.merges as u64;
        t.splits += report.splits as u64;
        t.kinetic_energy_lost += before.kinetic - after.kinetic;
        t.max_mass_error = t
            .max_mass_error
            .max((after.mass - before.mass).abs() / before.mass);
        let scale = before.mass * before.max_speed.max(f64::MIN_POSITIVE);
        for (a, b) in after.momentum.iter().zip(&before.momentum) {
            t.max_momentum_error = t.max_momentum_error.max((a - b).abs() / scale);
        }
    }

    fn update_neighbors(&mut self, margin: f64, force: bool) -> Result<(), SphError> {
        let (geometry, h, coarse) = (&self.physics.search_box, self.h, &self.coarse_all);
        let all = extend(&self.live.pos, self.wall_positions());
        let skin = self.neighbors.skin();
        self.neighbors.update(&all, margin, force, || {
            mixed_list(&all, coarse, geometry, h, skin)
        })?;
        Ok(())
    }

    /// The masses and coarse flags of live particles and walls, and the walls' first
    /// index, after the live set changed.
    fn refresh_walls(&mut self) {
        (self.mass_all, self.coarse_all) = with_walls(&self.live, self.walls.as_ref());
        if let Some((_, state)) = &mut self.walls {
            state.first = self.live.mass.len();
        }
    }

    fn wall_positions(&self) -> Option<&[f64]> {
        self.walls.as_ref().map(|(w, _)| w.positions.as_slice())
    }

    /// The largest wall speed (a lid), 0 without walls.
    fn wall_speed(&self) -> f64 {
        self.walls.as_ref().map_or(0.0, |(w, _)| w.max_speed())
    }

    /// A per-particle field of the live particles followed by `fill` for each wall
    /// particle (`width` values each).
    fn with_wall_values<'a>(&self, fluid: &'a [f64], width: usize, fill: f64) -> Cow<'a, [f64]> {
        match &self.walls {
            None => Cow::Borrowed(fluid),
            Some((w, _)) => {
                let mut all = fluid.to_vec();
                all.resize(fluid.len() + w.len() * width, fill);
                Cow::Owned(all)
            }
        }
    }

    /// Runs `eval` on the pair rule and the state of the live particles at `pos`, `vel`
    /// and `rho` followed by the walls (at rest, `rho0` until their pass sets it), and the
    /// densities of that state.
    fn with_walls_state<T>(
        &self,
        pos: &[f64],
        vel: &[f64],
        rho: &[f64],
        eval: impl FnOnce(&TwoLevels<'_, f64>, State<'_, f64>, &[f64]) -> T,
    ) -> T {
        let dim = self.scene.dim();
        let rule = TwoLevels::new(dim, self.h[0], &self.coarse_all);
        let x = extend(pos, self.wall_positions());
        let v = self.with_wall_values(vel, dim, 0.0);
        let rho = self.with_wall_values(rho, 1, self.scene.fluid.density);
        let state = State {
            positions: &x,
            velocities: &v,
            mass: &self.mass_all,
        };
        eval(&rule, state, &rho)
    }

    /// The force the fluid exerts on each wall of the scene, `[walls * dim]` (empty
    /// without walls), at the current state.
    pub fn wall_forces(&self) -> Vec<f64> {
        let Some((_, walls)) = &self.walls else {
            return Vec::new();
        };
        let live = &self.live;
        self.with_walls_state(&live.pos, &live.vel, &live.rho, |rule, state, rho| {
            forces::evaluate_measuring_walls(
                &self.physics,
                rule,
                &self.neighbors.list,
                state,
                self.density_from(rho),
                walls,
            )
            .wall_force
        })
    }

    /// The mass-weighted mean velocity along `axis` (the flow controller's measure).
    pub fn mean_velocity(&self, axis: usize) -> f64 {
        solver::mean_velocity(&self.live.mass, &self.live.vel, self.scene.dim(), axis)
    }

    /// The body force's current component along the flow controller's axis (0 without a
    /// constant body force).
    pub fn driving_acceleration(&self) -> f64 {
        solver::driving_acceleration(&self.scene, &self.physics)
    }

    /// The evaluations' density: `rho` as integrated, eq. (10), or eq. (10) where the
    /// support is of one size and `rho` elsewhere.
    fn density_from<'a>(&self, rho: &'a [f64]) -> forces::DensityFrom<'a, f64> {
        match self.density {
            DualDensity::Continuity | DualDensity::Hybrid => forces::DensityFrom::Integrated {
                rho,
                diffusion: self.diffusion,
                summed_where_uniform: self.density == DualDensity::Hybrid,
            },
            DualDensity::Summation => forces::DensityFrom::Summation,
        }
    }

    /// Eq. (10), `rho_i = sum_j m_j W_ij`, at the current positions (a wall neighbour
    /// counting with `m_i`), for comparison with the integrated density: with every
    /// particle of one size it is the particles' own density.
    pub fn summation_density(&self) -> Vec<f64> {
        let n = self.live.mass.len();
        let live = &self.live;
        let mut out = self.with_walls_state(&live.pos, &live.vel, &live.rho, |rule, state, _| {
            forces::summation_density(&self.physics, rule, &self.neighbors.list, state)
        });
        out.truncate(n);
        out
    }

    /// Scales the densities so that the fluid's volume `sum_i m_i / rho_i` is `M / rho0`:
    /// a fluid that fills its box has the box's volume (less its bodies), which the
    /// lattice's masses `rho0 dx^dim` make `M / rho0`, and the passes conserve `M`.
    fn restore_volume(&mut self) {
        let live = &mut self.live;
        let volume: f64 = live.mass.iter().zip(&live.rho).map(|(m, r)| m / r).sum();
        let target = live.mass.iter().sum::<f64>() / self.scene.fluid.density;
        let scale = volume / target;
        for r in &mut live.rho {
            *r *= scale;
        }
    }

    /// The periodic reset of the continuity density: eq. (11) at every particle, or
    /// with `local_summation` eq. (10) at each particle whose listed neighbours (walls
    /// included, which are fine) are all of its own size, and eq. (11) over those
    /// densities' volumes at the others.
    fn reset_density(&mut self) {
        if !self.local_summation {
            self.live.rho = self.normalised_density();
            return;
        }
        let n = self.live.mass.len();
        let (list, coarse) = (&self.neighbors.list, &self.coarse_all);
        let uniform: Vec<bool> = (0..n)
            .map(|i| {
                list.senders_of(i)
                    .iter()
                    .all(|&j| coarse[j as usize] == coarse[i])
            })
            .collect();
        let summed = self.summation_density();
        for ((r, s), u) in self.live.rho.iter_mut().zip(summed).zip(&uniform) {
            if *u {
                *r = s;
            }
        }
        if uniform.iter().all(|&u| u) {
            return;
        }
        let normalised = self.normalised_density();
        for ((r, s), u) in self.live.rho.iter_mut().zip(normalised).zip(&uniform) {
            if !*u {
                *r = s;
            }
        }
    }

    /// Eq. (11) at the current positions with the volumes of the current densities.
    fn normalised_density(&self) -> Vec<f64> {
        let (live, n) = (&self.live, self.live.mass.len());
        let mut out = self.with_walls_state(&live.pos, &live.vel, &live.rho, |rule, state, rho| {
            forces::normalised_density(&self.physics, rule, &self.neighbors.list, state, rho, n)
        });
        out.truncate(n);
        out
    }

    /// The continuity equation's density rate, acceleration (eq. 12) and the
    /// transport-velocity shift at positions `pos`, velocities `vel` and densities `rho`.
    fn forces(&self, pos: &[f64], vel: &[f64], rho: &[f64]) -> forces::Forces<f64> {
        let dim = self.scene.dim();
        let n = self.live.mass.len();
        let mut f = self.with_walls_state(pos, vel, rho, |rule, state, rho| {
            forces::evaluate_with_walls(
                &self.physics,
                rule,
                &self.neighbors.list,
                state,
                self.density_from(rho),
                self.walls.as_ref().map(|(_, w)| w),
            )
        });
        f.density.truncate(n);
        f.acceleration.truncate(n * dim);
        if let Some(s) = &mut f.shift {
            s.truncate(n * dim);
        }
        if let Some(r) = &mut f.density_rate {
            r.truncate(n);
        }
        f.summed.truncate(n);
        f
    }
}

/// The live particles of the multires kit's node tensors after a pass.
fn read_nodes(out: Nodes, dim: usize) -> Result<Live, SphError> {
    let read = |t: Tensor<2>| -> Result<Vec<f64>, SphError> {
        t.into_data()
            .convert::<f64>()
            .try_into_vec::<f64>()
            .map_err(|e| SphError::Readback(format!("{e:?}")))
    };
    let (x, v, m) = (
        read(out.positions)?,
        read(out.velocities)?,
        read(out.masses)?,
    );
    let (live, coarse) = (read(out.live)?, read(out.coarse)?);
    let rho = match out.fields {
        Some(f) => read(f)?,
        None => return Err(SphError::Readback("the pass dropped the densities".into())),
    };
    let kind: Vec<i32> = live
        .iter()
        .zip(&coarse)
        .map(|(&l, &c)| match (l > 0.5, c > 0.5) {
            (false, _) => EMPTY,
            (true, false) => FINE,
            (true, true) => COARSE,
        })
        .collect();
    let frame = Frame {
        time: 0.0,
        positions: x,
        velocities: v,
        mass: m,
        kind,
    };
    debug_assert_eq!(frame.dim(), dim);
    Ok(Live::from_slots(&frame, &rho))
}

impl Solver for DualSimulation {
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
        DualSimulation::advance(self)
    }

    fn frame(&self) -> Result<Frame, SphError> {
        Ok(self.slots().0)
    }

    fn snapshot(&self) -> Result<Snapshot, SphError> {
        let (frame, density) = self.slots();
        Ok(Snapshot {
            frame,
            density,
            counters: Counters {
                step: self.step,
                last: self.last,
                totals: self.totals,
                flow_integral: self.flow_integral,
            },
        })
    }

    fn n_particles(&self) -> usize {
        self.len()
    }

    fn n_slots(&self) -> usize {
        self.capacity.nodes
    }

    fn describe(&self) -> String {
        format!(
            "dual resolution, fused f64 on the host ({} rayon threads)",
            rayon::current_num_threads()
        )
    }

    fn status(&self) -> String {
        format!(
            "t = {:.4}  {} particles  {} splits  {} merges",
            self.time,
            self.len(),
            self.totals.splits,
            self.totals.merges
        )
    }
}

/// Total mass, momentum, kinetic energy and largest speed.
struct Moments {
    mass: f64,
    momentum: Vec<f64>,
    kinetic: f64,
    max_speed: f64,
}

impl Moments {
    fn of(mass: &[f64], vel: &[f64], dim: usize) -> Self {
        let mut momentum = vec![0.0; dim];
        let mut kinetic = 0.0;
        for (m, v) in mass.iter().zip(vel.chunks_exact(dim)) {
            for k in 0..dim {
                momentum[k] += m * v[k];
            }
            kinetic += 0.5 * m * v.iter().map(|x| x * x).sum::<f64>();
        }
        Self {
            mass: mass.iter().sum(),
            momentum,
            kinetic,
            max_speed: max_norm(vel, dim),
        }
    }
}

/// `fluid` followed by `walls` (borrowed as is without walls).
fn extend<'a>(fluid: &'a [f64], walls: Option<&[f64]>) -> Cow<'a, [f64]> {
    match walls {
        None => Cow::Borrowed(fluid),
        Some(w) => Cow::Owned([fluid, w].concat()),
    }
}

/// The masses and coarse flags of `live` followed by the walls' (fine).
fn with_walls(
    live: &Live,
    walls: Option<&(WallParticles, forces::WallState<f64>)>,
) -> (Vec<f64>, Vec<bool>) {
    let (mut mass, mut coarse) = (live.mass.clone(), live.coarse.clone());
    if let Some((w, _)) = walls {
        mass.resize(mass.len() + w.len(), w.mass);
        coarse.resize(coarse.len() + w.len(), false);
    }
    (mass, coarse)
}

/// The initial dual lattice (see [`DualSimulation::new`]): positions and coarse flags.
pub fn initial_lattice(scene: &Scene, region: &Region) -> (Vec<f64>, Vec<bool>) {
    let dim = scene.dim();
    let big = 2.0 * scene.dx;
    let counts: Vec<usize> = scene
        .box_size
        .iter()
        .map(|&l| (l / big).round() as usize)
        .collect();
    let total: usize = counts.iter().product();
    let mut positions = Vec::new();
    let mut coarse = Vec::new();
    let g = 1usize << dim;
    for cell in 0..total {
        let mut c = [0.0; 3];
        let mut rem = cell;
        for k in 0..dim {
            c[k] = (rem % counts[k]) as f64 * big + 0.5 * big;
            rem /= counts[k];
        }
        if region.depth(&c[..dim], 0.0) > 0.0 {
            for q in 0..g {
                let mut x = [0.0; 3];
                for (k, &ck) in c[..dim].iter().enumerate() {
                    let s = if (q >> k) & 1 == 1 { 0.5 } else { -0.5 };
                    x[k] = ck + s * scene.dx;
                }
                // a body's sites are solid (a body lies in the fine region)
                if !scene.is_solid(&x[..dim]) {
                    positions.extend_from_slice(&x[..dim]);
                    coarse.push(false);
                }
            }
        } else {
            positions.extend_from_slice(&c[..dim]);
            coarse.push(true);
        }
    }
    (positions, coarse)
}

/// Pairs within `3 h_ij + skin`, `h_ij = (h_i + h_j)/2`: a search with the radius
/// `3 h_i + skin` per sender, plus the fine senders of coarse receivers in
/// `(3 h_f, 4.5 h_f] + skin` that only the reverse (coarse sender) search found.
fn mixed_list(
    positions: &[f64],
    coarse: &[bool],
    geometry: &PeriodicBox,
    h: [f64; 2],
    skin: f64,
) -> Result<NeighborList, SphError> {
    let dim = geometry.dim();
    let n = coarse.len();
    let radius: Vec<f64> = coarse
        .iter()
        .map(|&c| SUPPORT * h[c as usize] + skin)
        .collect();
    let list = search(
        positions,
        Radius::PerParticle(&radius),
        geometry,
        SearchMethod::CellList,
        false,
    )?;
    if !coarse.iter().any(|&c| c) || coarse.iter().all(|&c| c) {
        return Ok(list);
    }
    let mixed = SUPPORT * 0.5 * (h[0] + h[1]) + skin;
    let fine_reach = SUPPORT * h[0] + skin;
    let mut extra: Vec<Vec<u32>> = vec![Vec::new(); n];
    for f in 0..n {
        if coarse[f] {
            continue;
        }
        for &c in list.senders_of(f) {
            let c = c as usize;
            if !coarse[c] {
                continue;
            }
            let d2 = geometry.distance_squared(
                &positions[f * dim..(f + 1) * dim],
                &positions[c * dim..(c + 1) * dim],
            );
            if d2 > fine_reach * fine_reach && d2 <= mixed * mixed {
                extra[c].push(f as u32);
            }
        }
    }
    let mut offsets = Vec::with_capacity(n + 1);
    let mut senders =
        Vec::with_capacity(list.n_edges() + extra.iter().map(Vec::len).sum::<usize>());
    offsets.push(0);
    for (r, more) in extra.iter_mut().enumerate() {
        let start = senders.len();
        senders.extend_from_slice(list.senders_of(r));
        senders.append(more);
        senders[start..].sort_unstable();
        offsets.push(senders.len());
    }
    Ok(NeighborList { offsets, senders })
}
