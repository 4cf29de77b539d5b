//! One interface for the single- and the dual-resolution solver: what a run loop, a
//! dataset writer and a checkpoint need from either.
//!
//! Both hold their particles in node slots: the single-resolution solver has one slot per
//! particle, all of kind 0; the dual-resolution solver has a fixed capacity of slots, each
//! empty (kind -1), fine (0) or coarse (1), and particles keep their slot until they split
//! or merge. A [`Frame`] is the slots at one time, a [`Snapshot`] everything needed to
//! continue a run bit for bit.

use serde::{Deserialize, Serialize};

use crate::SphError;
use crate::engine::StepStats;
use crate::physics::Physics;
use crate::scene::Scene;

/// The kind of an empty node slot.
pub const EMPTY: i32 = -1;
/// The kind of a fine (or single-resolution) particle.
pub const FINE: i32 = 0;
/// The kind of a coarse particle.
pub const COARSE: i32 = 1;

/// The node slots at one time.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Simulated time.
    pub time: f64,
    /// `[slots * dim]` positions (zeros in empty slots).
    pub positions: Vec<f64>,
    /// `[slots * dim]` velocities.
    pub velocities: Vec<f64>,
    /// `[slots]` masses (0 in empty slots).
    pub mass: Vec<f64>,
    /// `[slots]` [`FINE`], [`COARSE`] or [`EMPTY`].
    pub kind: Vec<i32>,
}

impl Frame {
    /// Number of slots.
    pub fn slots(&self) -> usize {
        self.kind.len()
    }

    /// Spatial dimension.
    pub fn dim(&self) -> usize {
        self.positions.len() / self.kind.len().max(1)
    }

    /// Whether each slot holds a particle.
    pub fn live(&self) -> Vec<bool> {
        self.kind.iter().map(|&k| k != EMPTY).collect()
    }

    /// The particles in the live slots, in slot order.
    pub fn particles(&self) -> crate::Particles {
        let dim = self.dim();
        let live: Vec<usize> = (0..self.slots())
            .filter(|&s| self.kind[s] != EMPTY)
            .collect();
        let pick = |v: &[f64]| {
            live.iter()
                .flat_map(|&s| v[s * dim..(s + 1) * dim].to_vec())
                .collect()
        };
        crate::Particles {
            dim,
            positions: pick(&self.positions),
            velocities: pick(&self.velocities),
            mass: live.iter().map(|&s| self.mass[s]).collect(),
        }
    }
}

/// What the split/merge passes of a dual-resolution run did since the start (zeros in
/// single resolution).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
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

/// Everything a solver needs to continue a run as if it had not stopped.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    /// The slots.
    pub frame: Frame,
    /// `[slots]` density (integrated by the continuity equation in dual resolution;
    /// empty for the single-resolution solver, which recomputes it).
    pub density: Vec<f64>,
    /// Scalars: step, statistics of the last step, pass counters.
    pub counters: Counters,
}

/// The scalars of a [`Snapshot`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    /// Steps taken.
    pub step: u64,
    /// Statistics of the last step (they set the next automatic time step and the
    /// neighbour-list margin).
    pub last: StepStats,
    /// What the split/merge passes did (zeros in single resolution).
    pub totals: PassTotals,
    /// The flow controller's integral of the velocity error (0 without one).
    #[serde(default)]
    pub flow_integral: f64,
}

/// A running simulation of one scene, single or dual resolution.
pub trait Solver: Send {
    /// The scene.
    fn scene(&self) -> &Scene;
    /// Steps taken so far.
    fn step(&self) -> u64;
    /// Simulated time so far.
    fn time(&self) -> f64;
    /// Statistics of the last step.
    fn last(&self) -> StepStats;
    /// Advances one step (and, in dual resolution, a split/merge pass when one is due).
    ///
    /// # Errors
    /// A time step beyond eq. (17), a non-finite state (naming the step and particle), a
    /// precision stall, or too few node slots.
    fn advance(&mut self) -> Result<StepStats, SphError>;
    /// The node slots now.
    ///
    /// # Errors
    /// When the state cannot be read back from the device.
    fn frame(&self) -> Result<Frame, SphError>;
    /// The state to continue from ([`restore`](crate::restore)).
    ///
    /// # Errors
    /// When the state cannot be read back from the device.
    fn snapshot(&self) -> Result<Snapshot, SphError>;
    /// Number of live particles.
    fn n_particles(&self) -> usize;
    /// Number of node slots (the width of every [`Frame`]).
    fn n_slots(&self) -> usize;
    /// What computes the forces (`fused f64 on the host (2 rayon threads)`).
    fn describe(&self) -> String;
    /// A one-line state for a progress bar.
    fn status(&self) -> String {
        format!(
            "t = {:.4}  |v|max = {:.3}",
            self.time(),
            self.last().max_speed
        )
    }
    /// True once the run reached `t_end` (see [`finished`]).
    fn finished(&self) -> bool {
        finished(self.scene(), self.step(), self.time())
    }
}

/// Number of steps a fixed-`dt` run takes to reach `t_end` (`None` with automatic dt):
/// `ceil(t_end / dt)`, with `1e-9` of a step of slack so that `t_end = N dt` computed in
/// floating point takes `N` steps.
pub fn total_steps(scene: &Scene) -> Option<u64> {
    scene.dt.map(|dt| (scene.t_end / dt - 1e-9).ceil() as u64)
}

/// Whether a run of `scene` is done after `step` steps at `time`: the step count with a
/// fixed `dt`, `time >= t_end (1 - 1e-12)` with an automatic one (whose last step is
/// shortened to land on `t_end`).
pub fn finished(scene: &Scene, step: u64, time: f64) -> bool {
    match total_steps(scene) {
        Some(n) => step >= n,
        None => time >= scene.t_end * (1.0 - 1e-12),
    }
}

/// The simulated time after `step` steps: `step * dt` with a fixed `dt` (no accumulated
/// rounding), `time + dt` with an automatic one.
pub(crate) fn next_time(scene: &Scene, step: u64, time: f64, dt: f64) -> f64 {
    match scene.dt {
        Some(fixed) => step as f64 * fixed,
        None => time + dt,
    }
}

/// The time step of the next step: `scene.dt` after checking it against eq. (17), or the
/// largest step eq. (17) allows, shortened to land on `t_end`.
///
/// # Errors
/// [`SphError::TimeStep`] when a fixed `dt` exceeds the bound or the bound is not a
/// positive number.
pub(crate) fn choose_dt(
    physics: &Physics,
    scene: &Scene,
    last: &StepStats,
    step: u64,
    time: f64,
) -> Result<f64, SphError> {
    let bound = physics.time_step_bound(last.max_speed, last.max_accel);
    let (limit, limiter) = bound.min();
    let violated = |dt: f64, hint: String| SphError::TimeStep {
        step,
        time,
        dt,
        bound: limit,
        limiter,
        hint,
    };
    match scene.dt {
        // 1e-9 relative slack: a dt chosen equal to the bound is accepted
        Some(dt) if dt > limit * (1.0 + 1e-9) => Err(violated(
            dt,
            format!(
                "max |v| = {:.3e}, max |a| = {:.3e}, nu = {:.3e}; lower dt, or omit dt to \
                 let the solver choose it",
                last.max_speed,
                last.max_accel,
                physics.kinematic_viscosity()
            ),
        )),
        Some(dt) => Ok(dt),
        None if !(limit.is_finite() && limit > 0.0) => {
            Err(violated(limit, "the bound is not a positive number".into()))
        }
        None => Ok(limit.min(scene.t_end - time).max(limit * 1e-6)),
    }
}

/// The flow controller's body force for the next step of length `dt`
/// ([`crate::scene::FlowControl`]): the scene's constant body force plus
/// `(2/tau) e + (1/tau^2) int e dt` along the controller's axis, `e` the target mean
/// velocity less `mean(axis)`, the integral accumulated in `integral`. `None` without a
/// controller or a constant body force.
///
/// # Errors
/// Whatever `mean` returns.
pub(crate) fn controlled_body_force(
    scene: &Scene,
    mean: impl FnOnce(usize) -> Result<f64, SphError>,
    integral: &mut f64,
    dt: f64,
) -> Result<Option<mrflow_graphs::BodyForce>, SphError> {
    use mrflow_graphs::BodyForce;
    let Some(fc) = &scene.flow_control else {
        return Ok(None);
    };
    let Some(BodyForce::Constant { acceleration }) = &scene.body_force else {
        return Ok(None);
    };
    let error = fc.mean_velocity - mean(fc.axis)?;
    *integral += error * dt;
    let tau = fc.time_scale;
    let mut g = acceleration.clone();
    g[fc.axis] += 2.0 * error / tau + *integral / (tau * tau);
    Ok(Some(BodyForce::Constant { acceleration: g }))
}

/// The mass-weighted mean of velocity component `axis` (`vel` is `[n * dim]`).
pub(crate) fn mean_velocity(mass: &[f64], vel: &[f64], dim: usize, axis: usize) -> f64 {
    let (mut p, mut m) = (0.0, 0.0);
    for (k, &mk) in mass.iter().enumerate() {
        p += mk * vel[k * dim + axis];
        m += mk;
    }
    p / m
}

/// The body force's current component along the flow controller's axis (along x without
/// a controller; 0 without a constant body force).
pub(crate) fn driving_acceleration(scene: &Scene, physics: &Physics) -> f64 {
    let axis = scene.flow_control.as_ref().map_or(0, |f| f.axis);
    match &physics.body_force {
        Some(mrflow_graphs::BodyForce::Constant { acceleration }) => acceleration[axis],
        _ => 0.0,
    }
}

/// The first particle (in array order) with a non-finite position or velocity.
pub(crate) fn first_non_finite(
    pos: &[f64],
    vel: &[f64],
    dim: usize,
) -> Option<(usize, &'static str)> {
    if let Some(i) = pos.iter().position(|x| !x.is_finite()) {
        return Some((i / dim, "position"));
    }
    vel.iter()
        .position(|x| !x.is_finite())
        .map(|i| (i / dim, "velocity"))
}
