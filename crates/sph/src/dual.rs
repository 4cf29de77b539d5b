//! Dual-resolution WCSPH (REFERENCE.md section 3, Hu et al. 2017): fine particles of
//! spacing `dx` in the scene's fine region, coarse ones of spacing `2 dx` elsewhere; a
//! smoothing length and a mass per particle, pairwise `h_ij = (h_i + h_j)/2`, density by
//! seed eq. (11) `rho_i = sum_j m_j W_ij / sum_j V_j W_ij` with `V_j = m_j/rho_j` of the
//! previous evaluation, the momentum equation (12) with `W_ij = W(r, h_ij)`, the same
//! predictor-corrector as the single-resolution engines and the time step of the finest
//! `h`.
//!
//! One change to eq. (12): the pair weight `V_i^2 + V_j^2` becomes `2 V_i V_j`. The two
//! are equal for equal volumes, but where a fine particle (volume `V`) meets a coarse one
//! (`4 V` in 2D) only `sum_j V_j grad W_ij` vanishes for a uniform state, so with the
//! original weight a constant (background) pressure pushes particles across the
//! interface. Both are antisymmetric in the pair, so momentum stays exact. Measured on the
//! crossing RPF scene at dx = 0.025: profile error at t = 1 of 6.4% with `V_i^2 + V_j^2`,
//! 0.7% with `2 V_i V_j` (README, dual resolution). Every `every` steps a pass of the multires kit splits coarse particles that
//! entered the fine region and merges fine ones that entered the coarse region (planned on
//! the host, applied as tensor operations on the device).
//!
//! The state lives in `capacity` node slots with a live mask; the force loops run over the
//! live particles in slot order.

use burn::tensor::{DType, Device, Tensor, TensorData};
use mrflow_graphs::{NeighborList, PeriodicBox, Radius, SearchMethod, search};
use mrflow_multires::apply::{Nodes, Periodicity, PlanTensors, apply};
use mrflow_multires::{AssignParams, Capacity, NodeView, PlanReport, Region, plan};
use rayon::prelude::*;

use crate::SphError;
use crate::engine::StepStats;
use crate::kernel::quintic::{QuinticKernel, SUPPORT};
use crate::particles::Particles;
use crate::physics::Physics;
use crate::scene::{MultiResolution, Scene};

/// What the split/merge passes did since the start.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PassTotals {
    /// Passes run.
    pub passes: u64,
    /// Merges applied.
    pub merges: u64,
    /// Splits applied.
    pub splits: u64,
    /// Kinetic energy removed by merges (`1/2 sum m |v - v_c|^2`, summed).
    pub kinetic_energy_lost: f64,
    /// Largest relative change of the total mass in one pass.
    pub max_mass_error: f64,
    /// Largest change of a momentum component in one pass, relative to `M max|v|`.
    pub max_momentum_error: f64,
    /// Work left for later passes because the slots were full (summed over passes).
    pub deferred: u64,
}

/// Neighbour list of mixed radii, rebuilt when a particle moved half the skin or a pass
/// changed the particles.
struct MixedList {
    list: NeighborList,
    reference: Vec<f64>,
    skin: f64,
    rebuilds: u64,
}

/// A dual-resolution simulation.
pub struct DualSimulation {
    scene: Scene,
    physics: Physics,
    region: Region,
    geometry: PeriodicBox,
    params: AssignParams,
    capacity: Capacity,
    every: u64,
    /// Kernels for fine-fine, fine-coarse and coarse-coarse pairs.
    kernels: [QuinticKernel; 3],
    /// Smoothing length of fine and coarse particles.
    h: [f64; 2],
    device: Device,
    /// Slot of each live particle, ascending.
    slot: Vec<u32>,
    pos: Vec<f64>,
    vel: Vec<f64>,
    mass: Vec<f64>,
    /// Density of the last evaluation (the `V_j` of eq. 11).
    rho: Vec<f64>,
    coarse: Vec<bool>,
    acc: Vec<f64>,
    neighbors: MixedList,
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

/// Everything a dual-resolution run needs to continue bit for bit: the node slots and the
/// counters. Slot arrays have the node capacity's length; empty slots have kind -1 and
/// zeros elsewhere.
#[derive(Clone, Debug, PartialEq)]
pub struct DualSnapshot {
    /// `[capacity * dim]` positions.
    pub positions: Vec<f64>,
    /// `[capacity * dim]` velocities.
    pub velocities: Vec<f64>,
    /// `[capacity]` masses.
    pub mass: Vec<f64>,
    /// `[capacity]` densities of the last evaluation (the `V_j` of eq. 11).
    pub density: Vec<f64>,
    /// `[capacity]` 0 fine, 1 coarse, -1 empty.
    pub kind: Vec<i32>,
    /// Steps taken.
    pub step: u64,
    /// Simulated time.
    pub time: f64,
    /// Largest speed and acceleration of the last step (they set the next automatic dt).
    pub last: (f64, f64),
    /// Pass counters.
    pub totals: PassTotals,
}

impl DualSnapshot {
    /// `[capacity]` whether each slot holds a particle.
    pub fn live(&self) -> Vec<bool> {
        self.kind.iter().map(|&k| k >= 0).collect()
    }

    /// `[capacity]` whether each slot holds a coarse particle.
    pub fn coarse(&self) -> Vec<bool> {
        self.kind.iter().map(|&k| k == 1).collect()
    }

    /// The slots as the multires kit's node tensors on `device` (f64), the density as
    /// the one carried field.
    pub fn to_nodes(&self, device: &Device) -> Nodes {
        let c = self.kind.len();
        let dim = self.positions.len() / c.max(1);
        let t = |data: Vec<f64>, cols: usize| {
            Tensor::<2>::from_data(TensorData::new(data, [c, cols]), (device, DType::F64))
        };
        let flag = |f: Vec<bool>| f.iter().map(|&b| if b { 1.0 } else { 0.0 }).collect();
        Nodes {
            positions: t(self.positions.clone(), dim),
            velocities: t(self.velocities.clone(), dim),
            masses: t(self.mass.clone(), 1),
            live: t(flag(self.live()), 1),
            coarse: t(flag(self.coarse()), 1),
            fields: Some(t(self.density.clone(), 1)),
        }
    }
}

/// The state a dual-resolution run exposes: the live particles and their resolution.
#[derive(Clone, Debug, PartialEq)]
pub struct DualState {
    /// Live particles (positions, velocities, masses), in slot order.
    pub particles: Particles,
    /// Whether each is coarse.
    pub coarse: Vec<bool>,
    /// Node slot of each.
    pub slot: Vec<u32>,
    /// Density of each (last evaluation).
    pub density: Vec<f64>,
}

impl DualSimulation {
    /// Sets up the scene's initial state: per coarse cell (spacing `2 dx`), one coarse
    /// particle at the cell centre if the centre lies outside the fine region, else
    /// `2^dim` fine ones at the centre `+- dx/2`.
    pub fn new(scene: &Scene, device: &Device) -> Result<Self, SphError> {
        let mr = scene
            .multi_resolution
            .as_ref()
            .ok_or_else(|| SphError::SceneValue {
                path: format!("scene `{}`", scene.name).into(),
                key: "multi_resolution".into(),
                value: "absent".into(),
                reason: "a dual-resolution run needs a multi_resolution section".into(),
            })?;
        let dim = scene.dim();
        let geometry = PeriodicBox::new(
            vec![0.0; dim],
            scene.box_size.clone(),
            scene.periodic.clone(),
        )?;
        let region = Region::new(
            mr.fine_region.clone(),
            geometry.clone(),
            "multi_resolution.fine_region",
        )?;
        let (positions, coarse) = initial_lattice(scene, &region);
        Self::from_state(scene, mr, region, geometry, positions, coarse, device)
    }

    fn from_state(
        scene: &Scene,
        mr: &MultiResolution,
        region: Region,
        geometry: PeriodicBox,
        mut positions: Vec<f64>,
        coarse: Vec<bool>,
        device: &Device,
    ) -> Result<Self, SphError> {
        let dim = scene.dim();
        let dx = scene.dx;
        let n = coarse.len();
        if scene.position_noise > 0.0 {
            use rand::{Rng, SeedableRng};
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(scene.seed);
            for i in 0..n {
                let a = scene.position_noise * dx * if coarse[i] { 2.0 } else { 1.0 };
                for k in 0..dim {
                    positions[i * dim + k] += rng.random_range(-a..=a);
                }
            }
            for x in positions.chunks_exact_mut(dim) {
                geometry.wrap(x);
            }
        }
        let mut velocities = vec![0.0; n * dim];
        if let Some(crate::scene::InitialVelocity::TaylorGreen { amplitude }) =
            &scene.initial_velocity
        {
            for i in 0..n {
                let v = crate::analytic::taylor_green_velocity(
                    positions[i * dim] / scene.box_size[0],
                    positions[i * dim + 1] / scene.box_size[1],
                    0.0,
                    *amplitude,
                    0.0,
                );
                velocities[i * dim] = v[0];
                velocities[i * dim + 1] = v[1];
            }
        }
        let rho0 = scene.fluid.density;
        let mass: Vec<f64> = coarse
            .iter()
            .map(|&c| rho0 * (if c { 2.0 * dx } else { dx }).powi(dim as i32))
            .collect();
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
        let physics = Physics::from_scene(scene);
        let h_f = physics.kernel.h;
        let h = [h_f, 2.0 * h_f];
        let kernels = [
            QuinticKernel::new(dim, h_f),
            QuinticKernel::new(dim, 1.5 * h_f),
            QuinticKernel::new(dim, 2.0 * h_f),
        ];
        let params = AssignParams {
            dx_fine: dx,
            hysteresis: mr.hysteresis * dx,
            max_group_radius: mr.max_group_radius * dx,
        };
        params.validate()?;
        let skin = scene.neighbor_skin * h_f;
        let list = mixed_list(&positions, &coarse, &geometry, h, skin)?;
        let mut sim = Self {
            scene: scene.clone(),
            physics,
            region,
            geometry,
            params,
            capacity: Capacity {
                nodes,
                merges: slots,
                splits: slots,
            },
            every: mr.every,
            kernels,
            h,
            device: device.clone(),
            slot: (0..n as u32).collect(),
            acc: vec![0.0; n * dim],
            rho: vec![rho0; n],
            pos: positions,
            vel: velocities,
            mass,
            coarse,
            neighbors: MixedList {
                reference: Vec::new(),
                list,
                skin,
                rebuilds: 0,
            },
            step: 0,
            time: 0.0,
            totals: PassTotals::default(),
            last_pass: None,
            last: StepStats::default(),
        };
        sim.neighbors.reference = sim.pos.clone();
        // V_j of the first evaluation from plain summation density (eq. 10)
        sim.rho = sim.summation_density();
        let e = sim.evaluate(&sim.pos, &sim.vel, &sim.rho);
        sim.last = StepStats {
            max_speed: max_norm(&sim.vel, dim),
            max_accel: max_norm(&e.acc, dim),
            max_shift: if e.shift.is_empty() {
                0.0
            } else {
                max_norm(&e.shift, dim)
            },
            ..Default::default()
        };
        sim.rho = e.rho;
        sim.acc = e.acc;
        Ok(sim)
    }

    /// The state to continue from (see [`DualSimulation::restore`]).
    pub fn snapshot(&self) -> DualSnapshot {
        let dim = self.scene.dim();
        let c = self.capacity.nodes;
        let mut out = DualSnapshot {
            positions: vec![0.0; c * dim],
            velocities: vec![0.0; c * dim],
            mass: vec![0.0; c],
            density: vec![0.0; c],
            kind: vec![-1; c],
            step: self.step,
            time: self.time,
            last: (self.last.max_speed, self.last.max_accel),
            totals: self.totals,
        };
        for (i, &s) in self.slot.iter().enumerate() {
            let s = s as usize;
            out.positions[s * dim..(s + 1) * dim]
                .copy_from_slice(&self.pos[i * dim..(i + 1) * dim]);
            out.velocities[s * dim..(s + 1) * dim]
                .copy_from_slice(&self.vel[i * dim..(i + 1) * dim]);
            out.mass[s] = self.mass[i];
            out.density[s] = self.rho[i];
            out.kind[s] = i32::from(self.coarse[i]);
        }
        out
    }

    /// Continues `scene` from `snap`; the run then goes on exactly as if it had not
    /// stopped (tested). Fails when the snapshot does not fit the scene.
    pub fn restore(scene: &Scene, snap: &DualSnapshot, device: &Device) -> Result<Self, SphError> {
        let mut sim = Self::new(scene, device)?;
        let dim = scene.dim();
        let c = sim.capacity.nodes;
        if snap.kind.len() != c
            || snap.mass.len() != c
            || snap.density.len() != c
            || snap.positions.len() != c * dim
            || snap.velocities.len() != c * dim
        {
            return Err(SphError::StateShape {
                expected_dim: dim,
                dim,
                particles: snap.kind.len(),
                positions: snap.positions.len(),
                velocities: snap.velocities.len(),
            });
        }
        sim.slot.clear();
        sim.pos.clear();
        sim.vel.clear();
        sim.mass.clear();
        sim.rho.clear();
        sim.coarse.clear();
        for s in 0..c {
            if snap.kind[s] < 0 {
                continue;
            }
            sim.slot.push(s as u32);
            sim.pos
                .extend_from_slice(&snap.positions[s * dim..(s + 1) * dim]);
            sim.vel
                .extend_from_slice(&snap.velocities[s * dim..(s + 1) * dim]);
            sim.mass.push(snap.mass[s]);
            sim.rho.push(snap.density[s]);
            sim.coarse.push(snap.kind[s] == 1);
        }
        if let Some((i, quantity)) = first_non_finite(&sim.pos, &sim.vel, dim) {
            return Err(SphError::NonFinite {
                step: snap.step,
                time: snap.time,
                particle: sim.slot[i] as usize,
                quantity,
            });
        }
        sim.step = snap.step;
        sim.time = snap.time;
        sim.totals = snap.totals;
        sim.last = StepStats {
            max_speed: snap.last.0,
            max_accel: snap.last.1,
            ..Default::default()
        };
        sim.acc = vec![0.0; sim.pos.len()];
        sim.update_neighbors(0.0, true)?;
        Ok(sim)
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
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
        self.mass.len()
    }

    /// True when no particle is live.
    pub fn is_empty(&self) -> bool {
        self.mass.is_empty()
    }

    /// Neighbour-list rebuilds so far and listed pairs now.
    pub fn neighbor_stats(&self) -> (u64, usize) {
        (self.neighbors.rebuilds, self.neighbors.list.n_edges())
    }

    /// The current state.
    pub fn state(&self) -> DualState {
        DualState {
            particles: Particles {
                dim: self.scene.dim(),
                positions: self.pos.clone(),
                velocities: self.vel.clone(),
                mass: self.mass.clone(),
            },
            coarse: self.coarse.clone(),
            slot: self.slot.clone(),
            density: self.rho.clone(),
        }
    }

    /// Whether `t_end` is reached.
    pub fn finished(&self) -> bool {
        self.time >= self.scene.t_end - 1e-9 * self.scene.t_end
    }

    /// The time step: the scene's fixed one (checked against eq. 17 at the finest `h`) or
    /// the largest eq. (17) allows.
    pub fn next_dt(&self) -> Result<f64, SphError> {
        crate::simulation::choose_dt(&self.physics, &self.scene, &self.last, self.step, self.time)
    }

    /// One step of the predictor-corrector (seed eqs. 14-16), then a split/merge pass if
    /// one is due.
    pub fn advance(&mut self) -> Result<StepStats, SphError> {
        let dt = self.next_dt()?;
        let dim = self.scene.dim();
        let margin =
            dt * (self.last.max_speed + self.last.max_shift + 0.5 * dt * self.last.max_accel);
        self.update_neighbors(margin, false)?;
        let half = 0.5 * dt;
        let e0 = self.evaluate(&self.pos, &self.vel, &self.rho);
        let xp: Vec<f64> = (0..self.pos.len())
            .map(|i| self.pos[i] + half * e0.transport(self.vel[i], i))
            .collect();
        let vp: Vec<f64> = self
            .vel
            .iter()
            .zip(&e0.acc)
            .map(|(v, a)| v + half * a)
            .collect();
        let e1 = self.evaluate(&xp, &vp, &e0.rho);
        for i in 0..self.pos.len() {
            let a = e1.acc[i];
            self.pos[i] += dt * e1.transport(self.vel[i] + half * a, i);
            self.vel[i] += dt * a;
        }
        for x in self.pos.chunks_exact_mut(dim) {
            self.geometry.wrap(x);
        }
        self.step += 1;
        self.time = match self.scene.dt {
            Some(dt) => self.step as f64 * dt,
            None => self.time + dt,
        };
        if let Some((i, quantity)) = first_non_finite(&self.pos, &self.vel, dim) {
            return Err(SphError::NonFinite {
                step: self.step,
                time: self.time,
                particle: self.slot[i] as usize,
                quantity,
            });
        }
        let shift_max = |e: &Evaluated| {
            if e.shift.is_empty() {
                0.0
            } else {
                max_norm(&e.shift, dim)
            }
        };
        self.last = StepStats {
            max_speed: max_norm(&self.vel, dim),
            max_accel: max_norm(&e0.acc, dim).max(max_norm(&e1.acc, dim)),
            max_shift: shift_max(&e0).max(shift_max(&e1)),
            ..Default::default()
        };
        self.rho = e1.rho;
        self.acc = e1.acc;
        if self.step.is_multiple_of(self.every) {
            self.pass()?;
        }
        Ok(self.last)
    }

    /// One split/merge pass now. Fails with the numbers when the node capacity is too
    /// small for the splits due.
    pub fn pass(&mut self) -> Result<PlanReport, SphError> {
        let dim = self.scene.dim();
        let c = self.capacity.nodes;
        let snap = self.snapshot();
        let (live, coarse) = (snap.live(), snap.coarse());
        let view = NodeView {
            positions: &snap.positions,
            masses: &snap.mass,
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
        let before = Moments::of(&self.mass, &self.vel, dim);
        let dev = &self.device;
        let out = apply(
            snap.to_nodes(dev),
            &PlanTensors::new(&p, dev, DType::F64),
            &Periodicity::of(&self.geometry),
            self.scene.dx,
        );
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
        let live = read(out.live)?;
        let coarse = read(out.coarse)?;
        let rho = read(out.fields.expect("fields were given"))?;
        self.slot.clear();
        self.pos.clear();
        self.vel.clear();
        self.mass.clear();
        self.rho.clear();
        self.coarse.clear();
        for s in 0..c {
            if live[s] > 0.5 {
                self.slot.push(s as u32);
                self.pos.extend_from_slice(&x[s * dim..(s + 1) * dim]);
                self.vel.extend_from_slice(&v[s * dim..(s + 1) * dim]);
                self.mass.push(m[s]);
                self.rho.push(rho[s]);
                self.coarse.push(coarse[s] > 0.5);
            }
        }
        let after = Moments::of(&self.mass, &self.vel, dim);
        self.totals.merges += report.merges as u64;
        self.totals.splits += report.splits as u64;
        self.totals.kinetic_energy_lost += before.kinetic - after.kinetic;
        self.totals.max_mass_error = self
            .totals
            .max_mass_error
            .max((after.mass - before.mass).abs() / before.mass);
        let scale = before.mass * before.max_speed.max(f64::MIN_POSITIVE);
        for k in 0..dim {
            self.totals.max_momentum_error = self
                .totals
                .max_momentum_error
                .max((after.momentum[k] - before.momentum[k]).abs() / scale);
        }
        self.acc = vec![0.0; self.pos.len()];
        self.update_neighbors(0.0, true)?;
        Ok(report)
    }

    fn update_neighbors(&mut self, margin: f64, force: bool) -> Result<(), SphError> {
        let dim = self.scene.dim();
        let mut d = [0.0; 3];
        let mut max2: f64 = 0.0;
        if !force {
            for (a, b) in self
                .pos
                .chunks_exact(dim)
                .zip(self.neighbors.reference.chunks_exact(dim))
            {
                self.geometry.displacement(a, b, &mut d[..dim]);
                max2 = max2.max(d[..dim].iter().map(|x| x * x).sum());
            }
            if 2.0 * (max2.sqrt() + margin) <= self.neighbors.skin {
                return Ok(());
            }
        }
        self.neighbors.list = mixed_list(
            &self.pos,
            &self.coarse,
            &self.geometry,
            self.h,
            self.neighbors.skin,
        )?;
        self.neighbors.reference.clone_from(&self.pos);
        self.neighbors.rebuilds += 1;
        Ok(())
    }

    /// Summation density, eq. (10), with `W(r, h_ij)`.
    fn summation_density(&self) -> Vec<f64> {
        let dim = self.scene.dim();
        (0..self.mass.len())
            .into_par_iter()
            .map(|i| {
                let mut sum = self.mass[i] * self.kernels[2 * self.coarse[i] as usize].w(0.0);
                for &j in self.neighbors.list.senders_of(i) {
                    let j = j as usize;
                    let k = &self.kernels[self.coarse[i] as usize + self.coarse[j] as usize];
                    let r2 = self.geometry.distance_squared(
                        &self.pos[i * dim..(i + 1) * dim],
                        &self.pos[j * dim..(j + 1) * dim],
                    );
                    if r2 < k.support() * k.support() {
                        sum += self.mass[j] * k.w(r2.sqrt());
                    }
                }
                sum
            })
            .collect()
    }

    /// Density (eq. 11 with `V_j = m_j / rho_prev_j`) and acceleration (eq. 12) at
    /// positions `pos` and velocities `vel`.
    /// Also returns the transport-velocity shift `tau b` (empty without one).
    fn evaluate(&self, pos: &[f64], vel: &[f64], rho_prev: &[f64]) -> Evaluated {
        let dim = self.scene.dim();
        match dim {
            2 => self.evaluate_d::<2>(pos, vel, rho_prev),
            _ => self.evaluate_d::<3>(pos, vel, rho_prev),
        }
    }

    fn evaluate_d<const D: usize>(&self, pos: &[f64], vel: &[f64], rho_prev: &[f64]) -> Evaluated {
        let n = self.mass.len();
        let nl = &self.neighbors.list;
        let period: [f64; D] = std::array::from_fn(|k| {
            if self.scene.periodic[k] {
                self.scene.box_size[k]
            } else {
                0.0
            }
        });
        let offset = |i: usize, j: usize| -> ([f64; D], f64) {
            let mut d = [0.0; D];
            let mut r2 = 0.0;
            for k in 0..D {
                let mut x = pos[i * D + k] - pos[j * D + k];
                let l = period[k];
                if l > 0.0 {
                    // positions lie within half a step of [0, L): one shift is the image
                    if x > 0.5 * l {
                        x -= l;
                    } else if x < -0.5 * l {
                        x += l;
                    }
                }
                d[k] = x;
                r2 += x * x;
            }
            (d, r2)
        };
        let level = |i: usize| self.coarse[i] as usize;
        // density, eq. (11), and in the same pass the transport-velocity shift (Adami
        // 2013) with the pair weight of the momentum equation and the volumes of the
        // previous evaluation, as eq. (11) uses them:
        // tau b_i = -(tau p_b/m_i) sum_j 2 V_i V_j dW/dr x_ij / r
        let transport = self.physics.transport;
        let with_shift = transport.is_some();
        let pass: Vec<(f64, [f64; D])> = (0..n)
            .into_par_iter()
            .map(|i| {
                let w0 = self.kernels[2 * level(i)].w(0.0);
                let vol_i = self.mass[i] / rho_prev[i];
                let mut num = self.mass[i] * w0;
                let mut den = vol_i * w0;
                let mut b = [0.0; D];
                for &j in nl.senders_of(i) {
                    let j = j as usize;
                    let k = &self.kernels[level(i) + level(j)];
                    let (d, r2) = offset(i, j);
                    if r2 < k.support() * k.support() {
                        let r = r2.sqrt();
                        let w = k.w(r);
                        let vol_j = self.mass[j] / rho_prev[j];
                        num += self.mass[j] * w;
                        den += vol_j * w;
                        if with_shift && r2 > 0.0 {
                            let coef = 2.0 * vol_i * vol_j * k.dw_dr(r) / r;
                            for (bk, dk) in b.iter_mut().zip(d) {
                                *bk += coef * dk;
                            }
                        }
                    }
                }
                if let Some(tv) = transport {
                    let scale = -tv.tau * tv.pressure / self.mass[i];
                    b.iter_mut().for_each(|x| *x *= scale);
                }
                (num / den, b)
            })
            .collect();
        let rho: Vec<f64> = pass.iter().map(|p| p.0).collect();
        let shift: Vec<f64> = if with_shift {
            pass.iter().flat_map(|p| p.1).collect()
        } else {
            Vec::new()
        };
        let eos = self.physics.eos;
        let p: Vec<f64> = rho.iter().map(|&r| eos.pressure(r)).collect();
        let shift_ref = &shift;
        let eta = self.physics.viscosity;
        let mut acc = vec![0.0; n * D];
        acc.par_chunks_exact_mut(D).enumerate().for_each(|(i, a)| {
            let vol_i = self.mass[i] / rho[i];
            let mut f = [0.0; D];
            for &j in nl.senders_of(i) {
                let j = j as usize;
                let k = &self.kernels[level(i) + level(j)];
                let (d, r2) = offset(i, j);
                if r2 >= k.support() * k.support() || r2 == 0.0 {
                    continue;
                }
                let r = r2.sqrt();
                let vol_j = self.mass[j] / rho[j];
                let p_avg = (rho[j] * p[i] + rho[i] * p[j]) / (rho[i] + rho[j]);
                let coef = 2.0 * vol_i * vol_j * k.dw_dr(r) / r;
                if transport.is_some() {
                    // + (A_i + A_j)/2 . x_ij, A = rho v (x) tau b
                    let (mut sd_i, mut sd_j) = (0.0, 0.0);
                    for (kk, dk) in d.iter().enumerate() {
                        sd_i += shift_ref[i * D + kk] * dk;
                        sd_j += shift_ref[j * D + kk] * dk;
                    }
                    for (kk, fk) in f.iter_mut().enumerate() {
                        *fk += coef
                            * 0.5
                            * (rho[i] * vel[i * D + kk] * sd_i + rho[j] * vel[j * D + kk] * sd_j);
                    }
                }
                for (kk, fk) in f.iter_mut().enumerate() {
                    let v_ij = vel[i * D + kk] - vel[j * D + kk];
                    *fk += coef * (eta * v_ij - p_avg * d[kk]);
                }
            }
            let mut g = [0.0; D];
            let x: [f64; D] = std::array::from_fn(|k| pos[i * D + k]);
            self.physics.body_force_at(&x, &mut g);
            for k in 0..D {
                a[k] = f[k] / self.mass[i] + g[k];
            }
        });
        Evaluated { rho, acc, shift }
    }
}

/// Density, acceleration and transport shift of one evaluation.
struct Evaluated {
    rho: Vec<f64>,
    acc: Vec<f64>,
    /// `tau b` per coordinate; empty without a transport velocity.
    shift: Vec<f64>,
}

impl Evaluated {
    /// `v + tau b` at coordinate `i`.
    fn transport(&self, v: f64, i: usize) -> f64 {
        v + self.shift.get(i).copied().unwrap_or(0.0)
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
                for (k, &ck) in c[..dim].iter().enumerate() {
                    let s = if (q >> k) & 1 == 1 { 0.5 } else { -0.5 };
                    positions.push(ck + s * scene.dx);
                }
                coarse.push(false);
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

fn max_norm(v: &[f64], dim: usize) -> f64 {
    v.chunks_exact(dim)
        .map(|x| x.iter().map(|y| y * y).sum::<f64>())
        .fold(0.0, f64::max)
        .sqrt()
}

fn first_non_finite(pos: &[f64], vel: &[f64], dim: usize) -> Option<(usize, &'static str)> {
    if let Some(i) = pos.iter().position(|x| !x.is_finite()) {
        return Some((i / dim, "position"));
    }
    vel.iter()
        .position(|x| !x.is_finite())
        .map(|i| (i / dim, "velocity"))
}
