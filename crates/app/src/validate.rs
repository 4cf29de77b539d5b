//! Validation of the solver against analytic solutions and published references
//! (docs/validation.md): the reverse Poiseuille velocity profile, the Taylor-Green
//! kinetic-energy decay, the lid-driven cavity's centre-line velocities at Re = 100
//! against Ghia, Ghia & Shin (1982), the drag of a square array of cylinders in Stokes
//! flow against Sangani & Acrivos (1982), and a dam break's surge front against the
//! experiments of Martin & Moyce (1952) and Koshizuka & Oka (1996).

use std::path::Path;

use anyhow::{Context, Result, bail};
use burn::tensor::Device;
use serde::Serialize;

use mrflow_graphs::BodyForce;
use mrflow_sph::analytic::{reverse_poiseuille_ux, taylor_green_kinetic_energy};
use mrflow_sph::dual::DualSimulation;
use mrflow_sph::reference::{
    CavityProfiles, FrontError, GHIA_RE100_U, GHIA_RE100_V, KOSHIZUKA_OKA, MARTIN_MOYCE_N2_2,
    MARTIN_MOYCE_N2_2_SMALL, SANGANI_ACRIVOS_SQUARE, SCHAEFER_TUREK_2D2, WakeReference,
    cavity_centre_line, cavity_centre_lines, cavity_lid_speed, front_error, square_array_drag,
    surge_front,
};
use mrflow_sph::scene::InitialVelocity;
use mrflow_sph::scene::Wall;
use mrflow_sph::{Particles, Scene, Simulation};

use crate::plot::{Corner, LinePlot, Mark, Series, line_plot, line_plot_with_legend};

/// Bins in `y` of the RPF profile, as in the measure (bin width 0.05).
pub const PROFILE_BINS: usize = 40;

/// The binned `u_x(y)` profile of a particle set against the analytic series.
#[derive(Clone, Debug, Serialize)]
pub struct Profile {
    /// Simulated time.
    pub time: f64,
    /// Bin centres in `y`.
    pub y: Vec<f64>,
    /// Mean `u_x` of the particles in each bin.
    pub sph: Vec<f64>,
    /// Mean of the analytic `u_x` at the same particles' `y`.
    pub analytic: Vec<f64>,
    /// Relative L2 error over the bins, `|u_sph - u_an| / |u_an|`.
    pub rel_l2: f64,
    /// Peak `u_x` (largest bin) of the SPH profile and of the analytic one.
    pub peak: (f64, f64),
}

/// Bins particles by `y` into `bins` slabs of the box height and compares the mean `u_x`
/// with the analytic RPF series evaluated at the particles' own `y`.
pub fn rpf_profile(p: &Particles, scene: &Scene, time: f64, bins: usize) -> Result<Profile> {
    let g = match scene.body_force {
        Some(BodyForce::ReversePoiseuille { magnitude }) => magnitude,
        _ => bail!("scene `{}` is not a reverse Poiseuille flow", scene.name),
    };
    let height = scene.box_size[1];
    let nu = scene.kinematic_viscosity();
    let mut sum_sph = vec![0.0; bins];
    let mut sum_an = vec![0.0; bins];
    let mut count = vec![0usize; bins];
    for i in 0..p.len() {
        let y = p.positions[i * p.dim + 1].rem_euclid(height);
        let b = ((y / height * bins as f64) as usize).min(bins - 1);
        sum_sph[b] += p.velocities[i * p.dim];
        sum_an[b] += reverse_poiseuille_ux(y, time, g, nu, 0.5 * height);
        count[b] += 1;
    }
    let mut out = Profile {
        time,
        y: Vec::new(),
        sph: Vec::new(),
        analytic: Vec::new(),
        rel_l2: 0.0,
        peak: (f64::MIN, f64::MIN),
    };
    let (mut num, mut den) = (0.0, 0.0);
    for b in 0..bins {
        if count[b] == 0 {
            continue;
        }
        let (s, a) = (sum_sph[b] / count[b] as f64, sum_an[b] / count[b] as f64);
        out.y.push((b as f64 + 0.5) * height / bins as f64);
        out.sph.push(s);
        out.analytic.push(a);
        num += (s - a) * (s - a);
        den += a * a;
        out.peak.0 = out.peak.0.max(s);
        out.peak.1 = out.peak.1.max(a);
    }
    out.rel_l2 = (num / den).sqrt();
    Ok(out)
}

/// A fixed time step for resolution `dx` that divides one time unit evenly and respects
/// eq. (17) with a 10% margin at `max_speed`.
pub fn validation_dt(scene: &Scene, max_speed: f64) -> f64 {
    let h = scene.h();
    let acoustic = 0.25 * h / (scene.fluid.sound_speed + max_speed);
    let nu = scene.kinematic_viscosity();
    let viscous = if nu > 0.0 {
        0.125 * h * h / nu
    } else {
        f64::INFINITY
    };
    let dt = 0.9 * acoustic.min(viscous);
    1.0 / (1.0 / dt).ceil()
}

/// `scene` at spacing `dx` and the fixed step its validation runs with: the scene's own
/// `dt`, shortened to [`validation_dt`] at `max_speed` where that is smaller (the bound
/// alone without a `dt`).
fn at_spacing(scene: &Scene, dx: f64, max_speed: f64) -> (Scene, f64) {
    let mut s = scene.clone();
    s.dx = dx;
    let bound = validation_dt(&s, max_speed);
    let dt = scene.dt.map_or(bound, |dt| dt.min(bound));
    (s, dt)
}

/// A simulation of `scene` (at its own spacing) with the fixed step `dt` to `t_end`, the
/// changed scene checked as a file's would be.
fn start_run(scene: &Scene, dt: f64, t_end: f64, device: &Device) -> Result<Simulation> {
    Ok(Simulation::new(&with_run(scene, dt, t_end)?, device)?)
}

/// `scene` with the fixed step `dt` to `t_end`, checked as a file's would be.
fn with_run(scene: &Scene, dt: f64, t_end: f64) -> Result<Scene> {
    let mut s = scene.clone();
    s.dt = Some(dt);
    s.t_end = t_end;
    s.revalidate(Path::new(&format!("{} (dx = {})", scene.name, scene.dx)))?;
    Ok(s)
}

/// Runs `scene` at spacing `dx` and returns the state at each of `times` (ascending).
pub fn run_to_times(
    scene: &Scene,
    dx: f64,
    dt: f64,
    times: &[f64],
    device: &Device,
    progress: impl FnMut(f64),
) -> Result<Vec<(f64, Particles)>> {
    Ok(run_keeping_solver(scene, dx, dt, times, device, progress)?.0)
}

/// [`run_to_times`], also returning the solver at the last time (for what the states do
/// not hold, e.g. the wall forces).
pub fn run_keeping_solver(
    scene: &Scene,
    dx: f64,
    dt: f64,
    times: &[f64],
    device: &Device,
    mut progress: impl FnMut(f64),
) -> Result<(Vec<(f64, Particles)>, Simulation)> {
    let mut s = scene.clone();
    s.dx = dx;
    let t_end = times.last().copied().context("no times given")?;
    let mut sim = start_run(&s, dt, t_end, device)?;
    let mut out = Vec::new();
    for &t in times {
        let target = (t / dt).round() as u64;
        while sim.step < target {
            sim.advance()?;
            if sim.step % 200 == 0 {
                progress(sim.time);
            }
        }
        out.push((sim.time, sim.particles()?));
    }
    Ok((out, sim))
}

/// One resolution of the RPF validation.
#[derive(Clone, Debug, Serialize)]
pub struct RpfResult {
    /// Particle spacing.
    pub dx: f64,
    /// Particle count.
    pub n: usize,
    /// Time step.
    pub dt: f64,
    /// Profiles at the requested times.
    pub profiles: Vec<Profile>,
    /// Wall time of the run (s).
    pub wall_s: f64,
}

/// Runs RPF at each `dx` and compares profiles at `times`.
pub fn validate_rpf(
    scene: &Scene,
    dxs: &[f64],
    times: &[f64],
    device: &Device,
    mut progress: impl FnMut(&str),
) -> Result<Vec<RpfResult>> {
    let mut results = Vec::new();
    for &dx in dxs {
        let (s, dt) = at_spacing(scene, dx, 1.3);
        let start = std::time::Instant::now();
        let states = run_to_times(scene, dx, dt, times, device, |t| {
            progress(&format!("RPF dx = {dx}: t = {t:.3}"))
        })?;
        let wall_s = start.elapsed().as_secs_f64();
        let mut profiles = Vec::new();
        for (t, p) in &states {
            profiles.push(rpf_profile(p, &s, *t, PROFILE_BINS)?);
        }
        results.push(RpfResult {
            dx,
            n: states[0].1.len(),
            dt,
            profiles,
            wall_s,
        });
    }
    Ok(results)
}

/// One resolution of the Taylor-Green validation.
#[derive(Clone, Debug, Serialize)]
pub struct TgvResult {
    /// Particle spacing.
    pub dx: f64,
    /// Particle count.
    pub n: usize,
    /// Time step.
    pub dt: f64,
    /// `(t, E_sph, E_analytic)` mean kinetic energy per unit mass.
    pub energy: Vec<(f64, f64, f64)>,
    /// Relative error of the kinetic energy at the sample times.
    pub rel_error: Vec<(f64, f64)>,
    /// Wall time (s).
    pub wall_s: f64,
}

/// Runs the Taylor-Green vortex at each `dx` and compares the kinetic energy with
/// `0.25 U^2 exp(-16 pi^2 nu t)` at `times`.
pub fn validate_tgv(
    scene: &Scene,
    dxs: &[f64],
    times: &[f64],
    device: &Device,
    mut progress: impl FnMut(&str),
) -> Result<Vec<TgvResult>> {
    let u0 = match scene.initial_velocity {
        Some(InitialVelocity::TaylorGreen { amplitude }) => amplitude,
        _ => bail!("scene `{}` is not a Taylor-Green vortex", scene.name),
    };
    let nu = scene.kinematic_viscosity();
    let mut results = Vec::new();
    for &dx in dxs {
        let (_, dt) = at_spacing(scene, dx, u0);
        // dense sampling for the decay curve, and the requested times
        let t_end = times.last().copied().context("no times given")?;
        let mut samples: Vec<f64> = (0..=50).map(|k| t_end * k as f64 / 50.0).collect();
        samples.extend_from_slice(times);
        samples.sort_by(f64::total_cmp);
        samples.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
        let start = std::time::Instant::now();
        let states = run_to_times(scene, dx, dt, &samples, device, |t| {
            progress(&format!("TGV dx = {dx}: t = {t:.3}"))
        })?;
        let wall_s = start.elapsed().as_secs_f64();
        let energy: Vec<(f64, f64, f64)> = states
            .iter()
            .map(|(t, p)| {
                (
                    *t,
                    p.mean_kinetic_energy(),
                    taylor_green_kinetic_energy(*t, u0, nu),
                )
            })
            .collect();
        let rel_error = times
            .iter()
            .map(|&t| {
                let e = energy
                    .iter()
                    .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
                    .copied()
                    .unwrap_or((t, f64::NAN, f64::NAN));
                (t, (e.1 - e.2).abs() / e.2)
            })
            .collect();
        results.push(TgvResult {
            dx,
            n: states[0].1.len(),
            dt,
            energy,
            rel_error,
            wall_s,
        });
    }
    Ok(results)
}

/// Points per centre line of the plotted (dense) cavity profiles.
pub const CAVITY_PLOT_POINTS: usize = 101;

/// One resolution of the lid-driven cavity validation.
#[derive(Clone, Debug, Serialize)]
pub struct LdcResult {
    /// Particle spacing.
    pub dx: f64,
    /// Fluid particles.
    pub n: usize,
    /// Wall particles.
    pub wall_particles: usize,
    /// Time step.
    pub dt: f64,
    /// `(t, rms u error, rms v error)` of the centre lines against Ghia et al. at each
    /// sample time (every [`LDC_SAMPLE_EVERY`]).
    pub history: Vec<(f64, f64, f64)>,
    /// Start of the time average (the steady state), up to the run's end.
    pub average_from: f64,
    /// Samples in the average.
    pub averaged: usize,
    /// The centre lines averaged over `[average_from, t_end]` against Ghia et al.
    pub mean: CavityProfiles,
    /// The averaged lines at [`CAVITY_PLOT_POINTS`] evenly spaced points, for the plots:
    /// `(coordinate, u(0.5, y = coordinate), v(x = coordinate, 0.5))`.
    pub dense: Vec<(f64, f64, f64)>,
    /// Wall time (s).
    pub wall_s: f64,
}

/// Time between the cavity's samples.
pub const LDC_SAMPLE_EVERY: f64 = 0.5;

/// Runs the lid-driven cavity at each `dx` from rest to `t_end` and compares its
/// centre-line velocities, averaged over `[average_from, t_end]`, with Ghia et al.'s
/// Re = 100 tables (the scene must have Re = 100: `U L / nu`).
pub fn validate_ldc(
    scene: &Scene,
    dxs: &[f64],
    t_end: f64,
    average_from: f64,
    device: &Device,
    mut progress: impl FnMut(&str),
) -> Result<Vec<LdcResult>> {
    let lid = cavity_lid_speed(scene)?;
    let re = lid * scene.box_size[0] / scene.kinematic_viscosity();
    if (re - 100.0).abs() > 1e-6 {
        bail!(
            "scene `{}` has Re = U L / nu = {re}: Ghia et al.'s tables are for Re = 100",
            scene.name
        );
    }
    if average_from.partial_cmp(&t_end) != Some(std::cmp::Ordering::Less) {
        bail!("the cavity's average starts at t = {average_from}, after its end {t_end}");
    }
    let samples = (t_end / LDC_SAMPLE_EVERY).round() as usize;
    let times: Vec<f64> = (1..=samples).map(|k| k as f64 * LDC_SAMPLE_EVERY).collect();
    let mut results = Vec::new();
    for &dx in dxs {
        let (s, dt) = at_spacing(scene, dx, lid);
        let start = std::time::Instant::now();
        let states = run_to_times(scene, dx, dt, &times, device, |t| {
            progress(&format!("cavity dx = {dx}: t = {t:.3}"))
        })?;
        let wall_s = start.elapsed().as_secs_f64();
        let (mut history, mut steady, mut dense_sum) = (Vec::new(), Vec::new(), Vec::new());
        let coordinates: Vec<f64> = (0..CAVITY_PLOT_POINTS)
            .map(|k| k as f64 / (CAVITY_PLOT_POINTS - 1) as f64)
            .collect();
        for (t, p) in &states {
            let lines = cavity_centre_lines(&s, &p.positions, &p.velocities)?;
            history.push((*t, lines.u.rms, lines.v.rms));
            if *t >= average_from - 1e-9 {
                steady.push(lines);
                let u = cavity_centre_line(&s, &p.positions, &p.velocities, 1, &coordinates)?;
                let v = cavity_centre_line(&s, &p.positions, &p.velocities, 0, &coordinates)?;
                dense_sum.resize(coordinates.len(), (0.0, 0.0));
                for (acc, (a, b)) in dense_sum.iter_mut().zip(u.into_iter().zip(v)) {
                    acc.0 += a;
                    acc.1 += b;
                }
            }
        }
        let averaged = steady.len();
        let mean = CavityProfiles::mean(&steady)
            .with_context(|| format!("no cavity sample in [{average_from}, {t_end}]"))?;
        let dense = coordinates
            .iter()
            .zip(&dense_sum)
            .map(|(&c, &(u, v))| (c, u / averaged as f64, v / averaged as f64))
            .collect();
        results.push(LdcResult {
            dx,
            n: states[0].1.len(),
            wall_particles: mrflow_sph::walls::WallParticles::of(&s).len(),
            dt,
            history,
            average_from,
            averaged,
            mean,
            dense,
            wall_s,
        });
    }
    Ok(results)
}

/// One resolution of the cylinder-array validation.
#[derive(Clone, Debug, Serialize)]
pub struct ArrayResult {
    /// Particle spacing.
    pub dx: f64,
    /// Fluid particles.
    pub n: usize,
    /// Wall particles (the disc's shell).
    pub wall_particles: usize,
    /// Time step.
    pub dt: f64,
    /// Solid area fraction `pi R^2 / L^2` of the nominal disc.
    pub phi: f64,
    /// `(t, U)`: the mean velocity over the unit cell along the force, every tenth of the
    /// run.
    pub history: Vec<(f64, f64)>,
    /// `F / (mu U)` at the end with `F = rho0 g L^2`: a body force `g` on the fluid drives
    /// the same flow as a mean pressure gradient `G = rho0 g`, under which the force per
    /// cylinder, Sangani & Acrivos's `F`, is `G L^2` (Darcy: `F / (mu U) = L^2 / k`). The
    /// disc's wall particles feel only the part of it beyond the gradient's buoyancy, the
    /// body force on the fluid, `rho0 g (L^2 - A_disc)`.
    pub drag: f64,
    /// Sangani & Acrivos's value at `phi`.
    pub reference: f64,
    /// `drag / reference - 1`.
    pub rel_error: f64,
    /// `U` at the end over `U` at 80% of the run, minus one: how steady the end is.
    pub drift: f64,
    /// Reynolds number `U 2R / nu` at the end.
    pub reynolds: f64,
    /// The force the fluid exerts on the disc along x at the end (its wall particles'
    /// pair terms, [`mrflow_sph::engine::Evaluation::wall_force`]) over the body force on
    /// the fluid `rho0 g N_fluid dx^2`: 1 in a steady state, where the one balances the
    /// other.
    pub force_balance: f64,
    /// Wall time (s).
    pub wall_s: f64,
}

/// The drag Sangani & Acrivos give at solid fraction `phi`: their table where `phi` is one
/// of its entries, their dilute expansion for `phi <= 0.1`.
///
/// # Errors
/// For another `phi` (no reference to compare with).
pub fn array_reference(phi: f64) -> Result<f64> {
    if let Some(&(_, f)) = SANGANI_ACRIVOS_SQUARE
        .iter()
        .find(|(p, _)| (p - phi).abs() < 1e-9)
    {
        return Ok(f);
    }
    if phi <= 0.1 {
        return Ok(square_array_drag(phi));
    }
    bail!(
        "solid fraction {phi}: Sangani & Acrivos's drag is known here at {:?} and for \
         phi <= 0.1",
        SANGANI_ACRIVOS_SQUARE.map(|e| e.0)
    )
}

/// Runs the square array of cylinders (a periodic 2D cell with one disc, a constant body
/// force along x) at each `dx` to `t_end` and compares `F / (mu U)` with Sangani &
/// Acrivos (1982).
pub fn validate_array(
    scene: &Scene,
    dxs: &[f64],
    t_end: f64,
    device: &Device,
    mut progress: impl FnMut(&str),
) -> Result<Vec<ArrayResult>> {
    let fail =
        |what: &str| anyhow::anyhow!("scene `{}` is not a cylinder array: {what}", scene.name);
    if scene.dim() != 2 || scene.periodic.iter().any(|p| !p) {
        return Err(fail("it needs a 2D box periodic on both axes"));
    }
    let radius = match scene.walls.as_slice() {
        [Wall::Disc { radius, .. }] => *radius,
        _ => return Err(fail("it needs one disc and no other wall")),
    };
    let g = match &scene.body_force {
        Some(BodyForce::Constant { acceleration }) if acceleration[1] == 0.0 => acceleration[0],
        _ => return Err(fail("it needs a constant body force along x")),
    };
    let area = scene.box_size[0] * scene.box_size[1];
    let phi = std::f64::consts::PI * radius * radius / area;
    let reference = array_reference(phi)?;
    let (rho0, eta) = (scene.fluid.density, scene.fluid.viscosity);
    let times: Vec<f64> = (1..=10).map(|k| t_end * k as f64 / 10.0).collect();
    let mut results = Vec::new();
    for &dx in dxs {
        // the velocity scale of the eq. (17) bound: the Stokes estimate, doubled
        let u_scale = 2.0 * g * rho0 / (eta * reference);
        let (s, dt) = at_spacing(scene, dx, u_scale);
        let start = std::time::Instant::now();
        let (states, mut sim) = run_keeping_solver(scene, dx, dt, &times, device, |t| {
            progress(&format!("cylinder array dx = {dx}: t = {t:.3}"))
        })?;
        let disc_force = sim
            .evaluate()?
            .wall_force
            .first()
            .copied()
            .unwrap_or(f64::NAN);
        let wall_s = start.elapsed().as_secs_f64();
        let volume = dx * dx;
        let history: Vec<(f64, f64)> = states
            .iter()
            .map(|(t, p)| {
                let flux: f64 = p.velocities.chunks_exact(2).map(|v| v[0] * volume).sum();
                (*t, flux / area)
            })
            .collect();
        let n = states[0].1.len();
        let u_end = history.last().map_or(f64::NAN, |h| h.1);
        let u_before = history[history.len() * 8 / 10 - 1].1;
        let force = rho0 * g * area;
        let drag = force / (eta * u_end);
        results.push(ArrayResult {
            dx,
            n,
            wall_particles: mrflow_sph::walls::WallParticles::of(&s).len(),
            dt,
            phi,
            history,
            drag,
            reference,
            rel_error: drag / reference - 1.0,
            drift: u_end / u_before - 1.0,
            reynolds: u_end * 2.0 * radius * rho0 / eta,
            force_balance: disc_force / (rho0 * g * n as f64 * volume),
            wall_s,
        });
    }
    Ok(results)
}

/// One resolution of the cylinder wake.
#[derive(Clone, Debug, Serialize)]
pub struct WakeResult {
    /// Particle spacing.
    pub dx: f64,
    /// Fluid particles.
    pub n: usize,
    /// Wall particles (the channel's and the disc's).
    pub wall_particles: usize,
    /// Time step.
    pub dt: f64,
    /// Steps taken.
    pub steps: u64,
    /// The disc's diameter `D` and the controlled mean velocity `U`.
    pub diameter: f64,
    /// `U`.
    pub mean_velocity: f64,
    /// `U D / nu`.
    pub reynolds: f64,
    /// `(t, C_D, C_L, <u>, g)` every 0.0025 time units: the drag and lift coefficients
    /// `2 F / (rho0 U^2 D)` of the force the fluid exerts on the disc, the fluid's mean
    /// velocity and the controller's body force.
    pub history: Vec<(f64, f64, f64, f64, f64)>,
    /// `(t, C_D, C_L)` averaged over [`wake_filter`] centred on `t` (the instantaneous
    /// forces carry the weakly compressible model's acoustic noise; the shedding's period
    /// is about 3 D / U), every 0.0025 time units.
    pub filtered: Vec<(f64, f64, f64)>,
    /// Start of the averages below.
    pub average_from: f64,
    /// Mean drag coefficient from `average_from` on.
    pub drag_mean: f64,
    /// Largest filtered drag coefficient.
    pub drag_max: f64,
    /// Largest filtered lift coefficient magnitude.
    pub lift_max: f64,
    /// Largest drag coefficient of the sinusoid at twice the shedding frequency fitted
    /// (least squares, with a constant) to the unfiltered drag from `average_from` on: its
    /// constant plus its amplitude. The moving average takes a part of the oscillation
    /// off `drag_max` (a fraction `1 - sinc(w / P)` of it, `w` the filter width and `P`
    /// the period); the fit does not.
    pub drag_max_fit: Option<f64>,
    /// Largest lift coefficient magnitude of the sinusoid at the shedding frequency fitted
    /// to the unfiltered lift: `|constant| + amplitude`.
    pub lift_max_fit: Option<f64>,
    /// The width of the forces' moving average (see [`wake_filter`]).
    pub filter: f64,
    /// Strouhal number `f D / U` from the filtered lift's upward crossings of its mean
    /// (each after a dip below it by a third of the largest excursion); `None` with fewer
    /// than two.
    pub strouhal: Option<f64>,
    /// Shedding periods counted.
    pub periods: usize,
    /// Strouhal number from the peak of the filtered lift's periodogram from
    /// `average_from` on (Hann window, frequencies 0.05 to 5 in steps of 0.001): where the
    /// lift's oscillation is small, noise adds crossings and `strouhal` overcounts.
    pub strouhal_spectral: Option<f64>,
    /// The mean body force from `average_from` on.
    pub body_force_mean: f64,
    /// Schaefer & Turek's 2D-2 figures, the nearest published case.
    pub reference: WakeReference,
    /// The wake's velocity across the channel behind the disc, from `average_from` on.
    pub profile: WakeProfile,
    /// `single` or `dual` resolution.
    pub resolution: String,
    /// Splits and merges (dual resolution).
    pub splits: u64,
    /// Merges.
    pub merges: u64,
    /// Wall time (s) of the run, set-up and measurement included.
    pub wall_s: f64,
}

/// The wake's velocity across the channel at a station behind the disc: the fluid
/// particles within [`WAKE_SLAB`] `D` of `x`, binned in `y`, sampled every
/// [`WAKE_SAMPLE`] time units.
#[derive(Clone, Debug, Default, Serialize)]
pub struct WakeProfile {
    /// The station, [`WAKE_STATION`] diameters behind the disc's centre.
    pub x: f64,
    /// Bin centres across the channel.
    pub y: Vec<f64>,
    /// Mean `u_x` per bin.
    pub mean_u: Vec<f64>,
    /// Root-mean-square fluctuation of `u_y` per bin (about its mean): the shedding's
    /// signature.
    pub rms_v: Vec<f64>,
    /// Samples taken.
    pub samples: usize,
}

impl WakeProfile {
    /// Relative L2 distances `(mean u, rms v)` of this profile from `reference`'s (the
    /// same bins).
    pub fn distance(&self, reference: &WakeProfile) -> (f64, f64) {
        let rel = |a: &[f64], b: &[f64]| {
            let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
            let den: f64 = b.iter().map(|y| y * y).sum();
            (num / den.max(f64::MIN_POSITIVE)).sqrt()
        };
        (
            rel(&self.mean_u, &reference.mean_u),
            rel(&self.rms_v, &reference.rms_v),
        )
    }
}

/// The wake profile's station behind the disc's centre, in diameters.
pub const WAKE_STATION: f64 = 2.0;
/// Half the width of the wake profile's slab, in diameters.
pub const WAKE_SLAB: f64 = 0.2;
/// Bins of the wake profile across the channel.
pub const WAKE_BINS: usize = 16;
/// Time between the wake profile's samples.
pub const WAKE_SAMPLE: f64 = 0.05;

/// Sums of the wake profile while it is sampled.
struct ProfileSums {
    x: f64,
    half: f64,
    height: f64,
    count: Vec<f64>,
    u: Vec<f64>,
    v: Vec<f64>,
    v2: Vec<f64>,
    samples: usize,
}

impl ProfileSums {
    fn new(x: f64, half: f64, height: f64) -> Self {
        Self {
            x,
            half,
            height,
            count: vec![0.0; WAKE_BINS],
            u: vec![0.0; WAKE_BINS],
            v: vec![0.0; WAKE_BINS],
            v2: vec![0.0; WAKE_BINS],
            samples: 0,
        }
    }

    fn add(&mut self, p: &Particles) {
        let d = p.dim;
        for (x, v) in p
            .positions
            .chunks_exact(d)
            .zip(p.velocities.chunks_exact(d))
        {
            if (x[0] - self.x).abs() > self.half {
                continue;
            }
            let b = ((x[1] / self.height * WAKE_BINS as f64) as usize).min(WAKE_BINS - 1);
            self.count[b] += 1.0;
            self.u[b] += v[0];
            self.v[b] += v[1];
            self.v2[b] += v[1] * v[1];
        }
        self.samples += 1;
    }

    fn profile(&self) -> WakeProfile {
        let n = |b: usize| self.count[b].max(1.0);
        WakeProfile {
            x: self.x,
            y: (0..WAKE_BINS)
                .map(|b| (b as f64 + 0.5) * self.height / WAKE_BINS as f64)
                .collect(),
            mean_u: (0..WAKE_BINS).map(|b| self.u[b] / n(b)).collect(),
            rms_v: (0..WAKE_BINS)
                .map(|b| {
                    let m = self.v[b] / n(b);
                    (self.v2[b] / n(b) - m * m).max(0.0).sqrt()
                })
                .collect(),
            samples: self.samples,
        }
    }
}

/// What the wake measurement reads of a running solver, single or dual resolution.
trait WakeSolver {
    fn advance(&mut self) -> Result<()>;
    fn step(&self) -> u64;
    fn time(&self) -> f64;
    /// The force the fluid exerts on each wall, `[walls * dim]`.
    fn wall_forces(&mut self) -> Result<Vec<f64>>;
    /// The flow controller's mean velocity and body force along x.
    fn control(&mut self) -> Result<(f64, f64)>;
    fn fluid(&self) -> Result<Particles>;
    /// Splits and merges so far.
    fn passes(&self) -> (u64, u64) {
        (0, 0)
    }
}

impl WakeSolver for Simulation {
    fn advance(&mut self) -> Result<()> {
        Simulation::advance(self)?;
        Ok(())
    }
    fn step(&self) -> u64 {
        self.step
    }
    fn time(&self) -> f64 {
        self.time
    }
    fn wall_forces(&mut self) -> Result<Vec<f64>> {
        Ok(self.evaluate()?.wall_force)
    }
    fn control(&mut self) -> Result<(f64, f64)> {
        Ok((self.mean_velocity(0)?, self.driving_acceleration()))
    }
    fn fluid(&self) -> Result<Particles> {
        Ok(self.particles()?)
    }
}

impl WakeSolver for DualSimulation {
    fn advance(&mut self) -> Result<()> {
        DualSimulation::advance(self)?;
        Ok(())
    }
    fn step(&self) -> u64 {
        self.step
    }
    fn time(&self) -> f64 {
        self.time
    }
    fn wall_forces(&mut self) -> Result<Vec<f64>> {
        Ok(DualSimulation::wall_forces(self))
    }
    fn control(&mut self) -> Result<(f64, f64)> {
        Ok((self.mean_velocity(0), self.driving_acceleration()))
    }
    fn fluid(&self) -> Result<Particles> {
        Ok(self.state().particles)
    }
    fn passes(&self) -> (u64, u64) {
        (self.totals.splits, self.totals.merges)
    }
}

/// The widest centred moving average of the wake's forces (time units): a tenth of
/// `cylinder2d.yaml`'s shedding period, about its channel's acoustic period `2 H / c0`.
pub const WAKE_FILTER: f64 = 0.1;

/// The width of the moving average of a wake's forces: the channel's acoustic period
/// `2 H / c0` (`H` the box across the flow), the noise the weakly compressible model adds
/// to them, at most [`WAKE_FILTER`].
pub fn wake_filter(scene: &Scene) -> f64 {
    (2.0 * scene.box_size[1] / scene.fluid.sound_speed).min(WAKE_FILTER)
}

/// The velocity a wake's coefficients and Strouhal number are made with: a flow
/// controller's target mean, or a damping zone's (the parabola's mean or the uniform
/// velocity).
pub fn wake_velocity(scene: &Scene) -> Option<f64> {
    if let Some(f) = &scene.flow_control {
        return Some(f.mean_velocity);
    }
    scene.damping.as_ref().map(|z| z.target.mean_velocity())
}

/// The least-squares fit `c + a cos(2 pi f t) + b sin(2 pi f t)` to `x` at `t`:
/// `(c, sqrt(a^2 + b^2))`.
pub fn harmonic_fit(t: &[f64], x: &[f64], frequency: f64) -> (f64, f64) {
    let w = std::f64::consts::TAU * frequency;
    // normal equations of the basis (1, cos, sin)
    let mut m = [[0.0f64; 3]; 3];
    let mut r = [0.0f64; 3];
    for (&tk, &xk) in t.iter().zip(x) {
        let phi = [1.0, (w * tk).cos(), (w * tk).sin()];
        for i in 0..3 {
            r[i] += phi[i] * xk;
            for j in 0..3 {
                m[i][j] += phi[i] * phi[j];
            }
        }
    }
    let c = solve3(m, r);
    (c[0], c[1].hypot(c[2]))
}

/// `m^-1 r` by Cramer's rule (zeros when `m` is singular).
fn solve3(m: [[f64; 3]; 3], r: [f64; 3]) -> [f64; 3] {
    let det = |a: [[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det(m);
    if d.abs() < f64::MIN_POSITIVE {
        return [0.0; 3];
    }
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mut a = m;
        for i in 0..3 {
            a[i][k] = r[i];
        }
        *o = det(a) / d;
    }
    out
}

/// The centred moving average of `values` (sampled every `step`) over `width`.
fn moving_average(values: &[f64], step: f64, width: f64) -> Vec<f64> {
    let half = ((0.5 * width / step).round() as usize).max(1);
    (0..values.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(half), (i + half + 1).min(values.len()));
            values[a..b].iter().sum::<f64>() / (b - a) as f64
        })
        .collect()
}

/// Runs a cylinder wake (a periodic channel with one disc and a flow controller) at each
/// `dx` to `t_end` and measures the drag, lift and shedding frequency from `average_from`
/// on.
pub fn validate_cylinder(
    scene: &Scene,
    dxs: &[f64],
    t_end: f64,
    average_from: f64,
    device: &Device,
    mut progress: impl FnMut(&str),
) -> Result<Vec<WakeResult>> {
    let fail =
        |what: &str| anyhow::anyhow!("scene `{}` is not a cylinder wake: {what}", scene.name);
    let disc = scene
        .walls
        .iter()
        .position(|w| matches!(w, Wall::Disc { .. }))
        .ok_or_else(|| fail("it needs a disc"))?;
    let Wall::Disc { radius, .. } = &scene.walls[disc] else {
        unreachable!("a disc was found");
    };
    let diameter = 2.0 * radius;
    let u = wake_velocity(scene).ok_or_else(|| {
        fail("it needs a flow_control section or a damping zone (its target's mean)")
    })?;
    let filter = wake_filter(scene);
    if average_from >= t_end {
        bail!("the average starts at t = {average_from}, after the run's end {t_end}");
    }
    let rho0 = scene.fluid.density;
    let coefficient = 2.0 / (rho0 * u * u * diameter);
    let Wall::Disc { centre, .. } = &scene.walls[disc] else {
        unreachable!("a disc was found");
    };
    let station = centre[0] + WAKE_STATION * diameter;
    let mut results = Vec::new();
    for &dx in dxs {
        let (s, dt) = at_spacing(scene, dx, 2.0 * u);
        let start = std::time::Instant::now();
        let s = with_run(&s, dt, t_end)?;
        let dual = s.multi_resolution.is_some();
        let mut sim: Box<dyn WakeSolver> = if dual {
            Box::new(DualSimulation::new(&s, device)?)
        } else {
            Box::new(Simulation::new(&s, device)?)
        };
        let every = ((0.0025 / dt).round() as u64).max(1);
        let sample_every = ((WAKE_SAMPLE / dt).round() as u64).max(1);
        let steps = (t_end / dt).round() as u64;
        let mut history = Vec::new();
        let mut sums = ProfileSums::new(station, WAKE_SLAB * diameter, s.box_size[1]);
        while sim.step() < steps {
            sim.advance()?;
            if sim.step().is_multiple_of(every) {
                let f = sim.wall_forces()?;
                let (mean, g) = sim.control()?;
                history.push((
                    sim.time(),
                    coefficient * f[2 * disc],
                    coefficient * f[2 * disc + 1],
                    mean,
                    g,
                ));
            }
            if sim.step().is_multiple_of(sample_every) && sim.time() >= average_from - 1e-9 {
                sums.add(&sim.fluid()?);
            }
            if sim.step().is_multiple_of(400 * every) {
                progress(&format!("cylinder wake dx = {dx}: t = {:.2}", sim.time()));
            }
        }
        let sample = every as f64 * dt;
        let smooth = |pick: fn(&(f64, f64, f64, f64, f64)) -> f64| {
            let v: Vec<f64> = history.iter().map(pick).collect();
            moving_average(&v, sample, filter)
        };
        let (cd, cl) = (smooth(|h| h.1), smooth(|h| h.2));
        let filtered: Vec<(f64, f64, f64)> = history
            .iter()
            .zip(cd.iter().zip(&cl))
            .map(|(h, (&d, &l))| (h.0, d, l))
            .collect();
        let late: Vec<_> = history.iter().filter(|h| h.0 >= average_from).collect();
        let late_f: Vec<_> = filtered.iter().filter(|h| h.0 >= average_from).collect();
        let count = late.len().max(1) as f64;
        let drag_mean = late.iter().map(|h| h.1).sum::<f64>() / count;
        let drag_max = late_f.iter().map(|h| h.1).fold(f64::NEG_INFINITY, f64::max);
        let lift_mean = late.iter().map(|h| h.2).sum::<f64>() / count;
        let lift_max = late_f.iter().map(|h| h.2.abs()).fold(0.0, f64::max);
        // upward crossings of the filtered lift about its mean, interpolated in time, each
        // after the lift has been below the mean by a third of its largest excursion (so
        // that the noise left on a small oscillation does not count as periods)
        let band = late_f
            .iter()
            .map(|h| (h.2 - lift_mean).abs())
            .fold(0.0, f64::max)
            / 3.0;
        let mut crossings: Vec<f64> = Vec::new();
        let mut armed = false;
        for w in late_f.windows(2) {
            armed |= w[0].2 < lift_mean - band;
            if armed && w[0].2 < lift_mean && w[1].2 >= lift_mean {
                let (a, b) = (w[0].2 - lift_mean, w[1].2 - lift_mean);
                crossings.push(w[0].0 + (w[1].0 - w[0].0) * (-a) / (b - a));
                armed = false;
            }
        }
        let periods = crossings.len().saturating_sub(1);
        let times: Vec<f64> = late_f.iter().map(|h| h.0).collect();
        let lift: Vec<f64> = late_f.iter().map(|h| h.2 - lift_mean).collect();
        let strouhal_spectral = dominant_frequency(&times, &lift).map(|f| f * diameter / u);
        let late_t: Vec<f64> = late.iter().map(|h| h.0).collect();
        let fit = |column: fn(&(f64, f64, f64, f64, f64)) -> f64, harmonic: f64| {
            strouhal_spectral.map(|st| {
                let x: Vec<f64> = late.iter().map(|h| column(h)).collect();
                harmonic_fit(&late_t, &x, harmonic * st * u / diameter)
            })
        };
        // the lift oscillates at the shedding frequency, the drag at twice it
        let (lift_fit, drag_fit) = (fit(|h| h.2, 1.0), fit(|h| h.1, 2.0));
        let strouhal = (periods >= 1).then(|| {
            let f = periods as f64 / (crossings[periods] - crossings[0]);
            f * diameter / u
        });
        results.push(WakeResult {
            dx,
            n: sim.fluid()?.len(),
            wall_particles: mrflow_sph::walls::WallParticles::of(&s).len(),
            dt,
            steps: sim.step(),
            diameter,
            mean_velocity: u,
            reynolds: u * diameter * rho0 / scene.fluid.viscosity,
            average_from,
            drag_mean,
            drag_max,
            lift_max,
            drag_max_fit: drag_fit.map(|(m, a)| m + a),
            lift_max_fit: lift_fit.map(|(m, a)| m.abs() + a),
            filter,
            strouhal,
            periods,
            strouhal_spectral,
            body_force_mean: late.iter().map(|h| h.4).sum::<f64>() / count,
            reference: SCHAEFER_TUREK_2D2,
            history,
            filtered,
            profile: sums.profile(),
            resolution: if dual { "dual" } else { "single" }.into(),
            splits: sim.passes().0,
            merges: sim.passes().1,
            wall_s: start.elapsed().as_secs_f64(),
        });
    }
    Ok(results)
}

/// The frequency of the largest peak of the periodogram of `x` (sampled at `t`, evenly),
/// Hann-windowed, over 0.05 to 5 in steps of 0.001; `None` with fewer than 16 samples.
pub fn dominant_frequency(t: &[f64], x: &[f64]) -> Option<f64> {
    let n = x.len();
    if n < 16 || t.len() != n {
        return None;
    }
    let windowed: Vec<f64> = (x.iter().enumerate())
        .map(|(k, &v)| {
            v * (0.5 - 0.5 * (2.0 * std::f64::consts::PI * k as f64 / (n - 1) as f64).cos())
        })
        .collect();
    let mut best = (0.0, f64::NEG_INFINITY);
    for step in 50..=5000 {
        let f = step as f64 * 1e-3;
        let w = 2.0 * std::f64::consts::PI * f;
        let (mut c, mut s) = (0.0, 0.0);
        for (k, &a) in windowed.iter().enumerate() {
            c += a * (w * t[k]).cos();
            s += a * (w * t[k]).sin();
        }
        let power = c * c + s * s;
        if power > best.1 {
            best = (f, power);
        }
    }
    Some(best.0)
}

/// Writes the drag and lift coefficients against time (`cylinder_forces.png`).
pub fn plot_cylinder(path: &Path, results: &[WakeResult]) -> Result<()> {
    let mut series = Vec::new();
    for (k, r) in results.iter().enumerate() {
        series.push(Series {
            label: format!("C_D, dx = {} (filtered over {:.3})", r.dx, r.filter),
            points: r.filtered.iter().map(|h| (h.0, h.1)).collect(),
            mark: Mark::Line,
            colour: Some(2 * k),
        });
        series.push(Series {
            label: format!(
                "C_L, dx = {} (St {})",
                r.dx,
                r.strouhal.map_or("-".into(), |s| format!("{s:.3}"))
            ),
            points: r.filtered.iter().map(|h| (h.0, h.2)).collect(),
            mark: Mark::Line,
            colour: Some(2 * k + 1),
        });
    }
    line_plot_with_legend(
        path,
        &LinePlot {
            title: "Cylinder wake, Re = 100: drag and lift on the disc",
            x_label: "t",
            y_label: "C_D, C_L",
            log_y: false,
            series: &series,
        },
        Corner::LowerRight,
    )?;
    Ok(())
}

/// One resolution of the dam-break validation.
#[derive(Clone, Debug, Serialize)]
pub struct DamResult {
    /// Particle spacing.
    pub dx: f64,
    /// Fluid particles.
    pub n: usize,
    /// Wall particles.
    pub wall_particles: usize,
    /// Time step.
    pub dt: f64,
    /// Steps taken.
    pub steps: u64,
    /// The column's width `a` and height `H`.
    pub column: (f64, f64),
    /// `(T, Z)`: the surge front `Z = x_front / a` (the outermost particle's centre plus
    /// `dx / 2`, the fluid's edge; the wall behind the column at `x = 0`) against
    /// `T = t sqrt(g H) / a`
    /// (Martin & Moyce's `n t sqrt(g / a)`, `n^2 = H / a`), every 0.02 in `T`.
    pub front: Vec<(f64, f64)>,
    /// When (in `T`) the front reached the tank's far wall, if it did; the comparisons
    /// below stop there.
    pub wall_reached: Option<f64>,
    /// Against Martin & Moyce (1952), `n^2 = 2`, `a = 2.25 in`.
    pub martin_moyce: Option<FrontError>,
    /// Against Martin & Moyce (1952), `n^2 = 2`, `a = 1.125 in`.
    pub martin_moyce_small: Option<FrontError>,
    /// Against Koshizuka & Oka (1996), `n^2 = 2`.
    pub koshizuka_oka: Option<FrontError>,
    /// The largest fluid speed at the end, in units of `sqrt(g H)`.
    pub max_speed: f64,
    /// Wall time (s).
    pub wall_s: f64,
}

/// The dam-break column of `scene`: `(a, H, g)`, the fluid region's width along x and
/// height along y (its lower left corner on the floor and the wall behind it) and the
/// gravity along -y.
fn dam_column(scene: &Scene) -> Result<(f64, f64, f64)> {
    let fail = |what: &str| anyhow::anyhow!("scene `{}` is not a dam break: {what}", scene.name);
    let region = scene
        .fluid
        .region
        .as_ref()
        .ok_or_else(|| fail("it needs a fluid region (the column)"))?;
    if scene.dim() != 2 || scene.periodic.iter().any(|&p| p) {
        return Err(fail("it needs a 2D box with walls, not periodic"));
    }
    let g = match &scene.body_force {
        Some(BodyForce::Constant { acceleration }) if acceleration[0] == 0.0 => -acceleration[1],
        _ => 0.0,
    };
    if g <= 0.0 {
        return Err(fail("it needs a constant gravity along -y"));
    }
    if region.lo != [0.0, 0.0] {
        return Err(fail(
            "its column must stand on the floor against the left wall",
        ));
    }
    Ok((region.hi[0], region.hi[1], g))
}

/// Runs a dam break at each `dx` to `T = t sqrt(g H) / a = t_end` and compares its surge
/// front with the experiments (Martin & Moyce 1952, Koshizuka & Oka 1996, both of
/// `n^2 = H / a = 2`; for another column the comparison is in Martin & Moyce's scaling,
/// which collapses their columns' fronts onto one curve only roughly, so the error
/// measures the scaling too).
pub fn validate_dam(
    scene: &Scene,
    dxs: &[f64],
    t_end: f64,
    device: &Device,
    mut progress: impl FnMut(&str),
) -> Result<Vec<DamResult>> {
    let (a, height, g) = dam_column(scene)?;
    let to_t = a / (g * height).sqrt(); // time units per unit of T
    let mut results = Vec::new();
    for &dx in dxs {
        // eq. (17) at three times the shallow-water front speed 2 sqrt(g H)
        let (s, dt) = at_spacing(scene, dx, 3.0 * (g * height).sqrt());
        let start = std::time::Instant::now();
        let mut sim = start_run(&s, dt, t_end * to_t, device)?;
        let every = ((0.02 * to_t / dt).round() as u64).max(1);
        // the fluid's edge is half a spacing past the outermost particle's centre
        let sample = |sim: &Simulation| -> Result<(f64, f64)> {
            let p = sim.particles()?;
            let x = surge_front(&p.positions, 2, 0).unwrap_or(f64::NAN) + 0.5 * dx;
            Ok((sim.time / to_t, x / a))
        };
        let mut front = vec![sample(&sim)?];
        let steps = (t_end * to_t / dt).round() as u64;
        while sim.step < steps {
            sim.advance()?;
            if sim.step % every == 0 || sim.step == steps {
                front.push(sample(&sim)?);
            }
            if sim.step % (20 * every) == 0 {
                progress(&format!("dam break dx = {dx}: T = {:.2}", sim.time / to_t));
            }
        }
        // the comparison stops where the front reaches the tank's far wall
        let reach = (s.box_size[0] - dx) / a;
        let until = front
            .iter()
            .position(|f| f.1 >= reach)
            .map_or(front.len(), |k| k + 1);
        let span = &front[..until];
        let p = sim.particles()?;
        results.push(DamResult {
            dx,
            n: p.len(),
            wall_particles: mrflow_sph::walls::WallParticles::of(&s).len(),
            dt,
            steps: sim.step,
            column: (a, height),
            martin_moyce: front_error(span, &MARTIN_MOYCE_N2_2),
            martin_moyce_small: front_error(span, &MARTIN_MOYCE_N2_2_SMALL),
            koshizuka_oka: front_error(span, &KOSHIZUKA_OKA),
            wall_reached: (until < front.len()).then(|| front[until - 1].0),
            front,
            max_speed: mrflow_sph::forces::max_norm(&p.velocities, 2) / (g * height).sqrt(),
            wall_s: start.elapsed().as_secs_f64(),
        });
    }
    Ok(results)
}

/// Writes the surge front against time (`dam_front.png`): the experiments as dots, every
/// resolution as a line.
pub fn plot_dam(path: &Path, results: &[DamResult]) -> Result<()> {
    let mut series = vec![
        Series {
            label: "Martin & Moyce (1952), a = 2.25 in".into(),
            points: MARTIN_MOYCE_N2_2.to_vec(),
            mark: Mark::Dots,
            colour: Some(0),
        },
        Series {
            label: "Martin & Moyce (1952), a = 1.125 in".into(),
            points: MARTIN_MOYCE_N2_2_SMALL.to_vec(),
            mark: Mark::Dots,
            colour: Some(1),
        },
        Series {
            label: "Koshizuka & Oka (1996)".into(),
            points: KOSHIZUKA_OKA.to_vec(),
            mark: Mark::Dots,
            colour: Some(2),
        },
    ];
    let span = results
        .iter()
        .filter_map(|r| r.front.last().map(|f| f.0))
        .fold(0.0f64, f64::max);
    for s in &mut series {
        s.points.retain(|p| p.0 <= span);
    }
    for (k, r) in results.iter().enumerate() {
        series.push(Series {
            label: format!(
                "SPH dx = {} (H / a = {}), rms vs M&M {:.3}",
                r.dx,
                r.column.1 / r.column.0,
                r.martin_moyce.map_or(f64::NAN, |e| e.rms)
            ),
            points: r.front.clone(),
            mark: Mark::Line,
            colour: Some(k + 3),
        });
    }
    line_plot_with_legend(
        path,
        &LinePlot {
            title: "Dam break: surge front",
            x_label: "T = t sqrt(g H) / a",
            y_label: "Z = x_front / a",
            log_y: false,
            series: &series,
        },
        Corner::UpperLeft,
    )?;
    Ok(())
}

/// Writes the cavity's two centre-line plots into `dir` (`ldc_u.png`: `u(0.5, y)`,
/// `ldc_v.png`: `v(x, 0.5)`): Ghia et al.'s points as dots, the time-averaged SPH lines
/// of every resolution.
pub fn plot_ldc(dir: &Path, results: &[LdcResult]) -> Result<()> {
    for (name, table, title, x_label, y_label, pick) in [
        (
            "ldc_u.png",
            &GHIA_RE100_U,
            "Lid-driven cavity, Re = 100: u on the vertical centre line",
            "u / U",
            "y / L",
            (|d: &(f64, f64, f64)| (d.1, d.0)) as fn(&(f64, f64, f64)) -> (f64, f64),
        ),
        (
            "ldc_v.png",
            &GHIA_RE100_V,
            "Lid-driven cavity, Re = 100: v on the horizontal centre line",
            "x / L",
            "v / U",
            |d: &(f64, f64, f64)| (d.0, d.2),
        ),
    ] {
        let flip = name == "ldc_u.png";
        let mut series = vec![Series {
            label: "Ghia, Ghia & Shin (1982)".into(),
            points: table
                .iter()
                .map(|&(c, v)| if flip { (v, c) } else { (c, v) })
                .collect(),
            mark: Mark::Dots,
            colour: Some(0),
        }];
        for (k, r) in results.iter().enumerate() {
            let line = if flip { &r.mean.u } else { &r.mean.v };
            series.push(Series {
                label: format!(
                    "SPH dx = {} (rms {:.3}), t = {}-{}",
                    r.dx,
                    line.rms,
                    r.average_from,
                    r.history.last().map_or(0.0, |h| h.0)
                ),
                points: r.dense.iter().map(pick).collect(),
                mark: Mark::Line,
                colour: Some(k + 1),
            });
        }
        line_plot_with_legend(
            &dir.join(name),
            &LinePlot {
                title,
                x_label,
                y_label,
                log_y: false,
                series: &series,
            },
            // the lid's steep profile fills the top right of the u plot
            if flip {
                Corner::LowerRight
            } else {
                Corner::UpperRight
            },
        )?;
    }
    Ok(())
}

/// Writes the RPF profile plot: SPH bins as dots, the analytic series as lines, one pair
/// per time, for the finest resolution given.
pub fn plot_rpf(path: &Path, result: &RpfResult) -> Result<()> {
    let mut series = Vec::new();
    for (k, p) in result.profiles.iter().enumerate() {
        series.push(Series {
            label: format!("analytic t = {}", p.time),
            points: p.y.iter().zip(&p.analytic).map(|(&y, &u)| (y, u)).collect(),
            mark: Mark::Line,
            colour: Some(k),
        });
        series.push(Series {
            label: format!("SPH t = {} ({:.2}%)", p.time, 100.0 * p.rel_l2),
            points: p.y.iter().zip(&p.sph).map(|(&y, &u)| (y, u)).collect(),
            mark: Mark::Dots,
            colour: Some(k),
        });
    }
    line_plot(
        path,
        &LinePlot {
            title: &format!(
                "Reverse Poiseuille u_x(y), dx = {}, {} particles",
                result.dx, result.n
            ),
            x_label: "y",
            y_label: "u_x",
            log_y: false,
            series: &series,
        },
    )?;
    Ok(())
}

/// Writes the Taylor-Green kinetic-energy decay plot for every resolution.
pub fn plot_tgv(path: &Path, results: &[TgvResult]) -> Result<()> {
    let mut series = Vec::new();
    if let Some(r) = results.first() {
        series.push(Series {
            label: "analytic 0.25 exp(-16 pi^2 nu t)".into(),
            points: r.energy.iter().map(|e| (e.0, e.2)).collect(),
            mark: Mark::Line,
            colour: None,
        });
    }
    for r in results {
        series.push(Series {
            label: format!("SPH dx = {} ({} particles)", r.dx, r.n),
            points: r.energy.iter().map(|e| (e.0, e.1)).collect(),
            mark: Mark::LineDots,
            colour: None,
        });
    }
    line_plot(
        path,
        &LinePlot {
            title: "Taylor-Green vortex, Re = 100: mean kinetic energy",
            x_label: "t",
            y_label: "E_kin per unit mass",
            log_y: true,
            series: &series,
        },
    )?;
    Ok(())
}

/// A validation case.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Case {
    /// Reverse Poiseuille flow against the analytic series.
    Rpf,
    /// The Taylor-Green vortex's energy decay.
    Tgv,
    /// The lid-driven cavity against Ghia et al. (1982).
    Ldc,
    /// Stokes flow through a square array of cylinders against Sangani & Acrivos (1982).
    Array,
    /// A dam break's surge front against Martin & Moyce (1952) and Koshizuka & Oka (1996).
    Dam,
    /// A cylinder wake's drag, lift and Strouhal number.
    Cylinder,
}

/// The cylinder array's run length: `U` approaches its steady value with a time constant
/// of about 0.6, so by t = 5 it moves by 0.1% over the last fifth of the run (measured at
/// dx = 0.025).
pub const ARRAY_T_END: f64 = 5.0;

/// The dam break's run length in `T = t sqrt(g H) / a`: the experiments' front has
/// travelled three column widths (`Z = 3.6`), still short of the far wall of
/// `dam2d_column.yaml` (`Z = 5`).
pub const DAM_T_END: f64 = 3.0;

/// The resolutions and times of a validation run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Plan {
    /// RPF spacings.
    pub rpf_dx: Vec<f64>,
    /// RPF comparison times.
    pub rpf_times: Vec<f64>,
    /// Taylor-Green spacings.
    pub tgv_dx: Vec<f64>,
    /// Taylor-Green comparison times.
    pub tgv_times: Vec<f64>,
    /// Lid-driven cavity spacings.
    pub ldc_dx: Vec<f64>,
    /// The cavity's end time.
    pub ldc_t_end: f64,
    /// Start of the cavity's steady-state average.
    pub ldc_average_from: f64,
    /// Cylinder-array spacings.
    pub array_dx: Vec<f64>,
    /// The cylinder array's end time.
    pub array_t_end: f64,
    /// Dam-break spacings.
    pub dam_dx: Vec<f64>,
    /// The dam break's end, in `T = t sqrt(g H) / a`.
    pub dam_t_end: f64,
    /// Cylinder-wake spacings.
    pub cylinder_dx: Vec<f64>,
    /// The wake's end time.
    pub cylinder_t_end: f64,
    /// Start of the wake's averages.
    pub cylinder_average_from: f64,
}

impl Plan {
    /// The full validation or, with `quick`, a subset. On the 2 cores, shared with other
    /// jobs, the full run took about 6 minutes for RPF and Taylor-Green, 64 for the cavity
    /// (55 of them at dx = 0.01) and 13 for the cylinder array (12 at dx = 0.0125); the
    /// subset's cavity and array take 2 to 4 minutes. The cavity is steady by t = 8 at
    /// dx = 0.02 (its kinetic energy moves by less than 0.3% between t = 8 and 20) and is
    /// averaged from there.
    pub fn new(quick: bool) -> Self {
        if quick {
            Self {
                rpf_dx: vec![0.05, 0.025],
                rpf_times: vec![1.0, 2.0],
                tgv_dx: vec![0.04, 0.02],
                tgv_times: vec![0.05, 0.5],
                ldc_dx: vec![0.05],
                ldc_t_end: 6.0,
                ldc_average_from: 4.0,
                array_dx: vec![0.05, 0.025],
                array_t_end: ARRAY_T_END,
                dam_dx: vec![0.04],
                dam_t_end: DAM_T_END,
                cylinder_dx: vec![0.04],
                cylinder_t_end: 6.0,
                cylinder_average_from: 3.0,
            }
        } else {
            Self {
                rpf_dx: vec![0.05, 0.025, 0.0125],
                rpf_times: vec![1.0, 2.0, 5.0],
                tgv_dx: vec![0.04, 0.02, 0.01],
                tgv_times: vec![0.05, 0.1, 0.5, 1.0],
                ldc_dx: vec![0.04, 0.02, 0.01],
                ldc_t_end: 12.0,
                ldc_average_from: 8.0,
                array_dx: vec![0.05, 0.025, 0.0125],
                array_t_end: ARRAY_T_END,
                dam_dx: vec![0.04, 0.02, 0.01],
                dam_t_end: DAM_T_END,
                cylinder_dx: vec![0.02],
                cylinder_t_end: 12.0,
                cylinder_average_from: 6.0,
            }
        }
    }
}

/// The scenes a validation run simulates.
#[derive(Clone, Debug)]
pub struct Scenes {
    /// Reverse Poiseuille flow.
    pub rpf: Scene,
    /// Taylor-Green vortex.
    pub tgv: Scene,
    /// Lid-driven cavity at Re = 100.
    pub ldc: Scene,
    /// Square array of cylinders in Stokes flow.
    pub array: Scene,
    /// Dam break.
    pub dam: Scene,
    /// Cylinder wake.
    pub cylinder: Scene,
}

/// What a validation run measured (an empty list for a case not run).
#[derive(Clone, Debug, Serialize)]
pub struct Validation {
    /// The resolutions and times.
    pub plan: Plan,
    /// The cases run.
    pub cases: Vec<Case>,
    /// RPF, one entry per spacing.
    pub rpf: Vec<RpfResult>,
    /// Taylor-Green, one entry per spacing.
    pub tgv: Vec<TgvResult>,
    /// Lid-driven cavity, one entry per spacing.
    pub ldc: Vec<LdcResult>,
    /// Cylinder array, one entry per spacing.
    pub array: Vec<ArrayResult>,
    /// Dam break, one entry per spacing.
    pub dam: Vec<DamResult>,
    /// Cylinder wake, one entry per spacing.
    pub cylinder: Vec<WakeResult>,
}

/// Runs `plan` on the `cases` of `scenes` and draws their plots into `out`.
///
/// # Errors
/// A solver failure or a picture that cannot be written.
pub fn validate(
    scenes: &Scenes,
    plan: Plan,
    cases: &[Case],
    out: &Path,
    device: &Device,
) -> Result<Validation> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let log = |m: &str| tracing::info!("{m}");
    let mut v = Validation {
        cases: cases.to_vec(),
        rpf: Vec::new(),
        tgv: Vec::new(),
        ldc: Vec::new(),
        array: Vec::new(),
        dam: Vec::new(),
        cylinder: Vec::new(),
        plan,
    };
    let plan = &v.plan;
    if cases.contains(&Case::Rpf) {
        v.rpf = validate_rpf(&scenes.rpf, &plan.rpf_dx, &plan.rpf_times, device, log)?;
        for r in &v.rpf {
            plot_rpf(&out.join(format!("rpf_profile_dx{}.png", r.dx)), r)?;
        }
    }
    if cases.contains(&Case::Tgv) {
        v.tgv = validate_tgv(&scenes.tgv, &plan.tgv_dx, &plan.tgv_times, device, log)?;
        plot_tgv(&out.join("tgv_energy.png"), &v.tgv)?;
    }
    if cases.contains(&Case::Ldc) {
        let (t_end, from) = (plan.ldc_t_end, plan.ldc_average_from);
        v.ldc = validate_ldc(&scenes.ldc, &plan.ldc_dx, t_end, from, device, log)?;
        plot_ldc(out, &v.ldc)?;
    }
    if cases.contains(&Case::Array) {
        let t_end = plan.array_t_end;
        v.array = validate_array(&scenes.array, &plan.array_dx, t_end, device, log)?;
    }
    if cases.contains(&Case::Dam) {
        v.dam = validate_dam(&scenes.dam, &plan.dam_dx, plan.dam_t_end, device, log)?;
        plot_dam(&out.join("dam_front.png"), &v.dam)?;
    }
    if cases.contains(&Case::Cylinder) {
        let (t_end, from) = (plan.cylinder_t_end, plan.cylinder_average_from);
        v.cylinder = validate_cylinder(
            &scenes.cylinder,
            &plan.cylinder_dx,
            t_end,
            from,
            device,
            log,
        )?;
        plot_cylinder(&out.join("cylinder_forces.png"), &v.cylinder)?;
    }
    Ok(v)
}

/// A Markdown table with one row per resolution and one column per time.
fn markdown_table(
    times: &[f64],
    rows: impl Iterator<Item = (f64, usize, f64, f64, Vec<String>)>,
) -> String {
    let mut out = String::from("| dx | particles | dt | wall s |");
    for t in times {
        out += &format!(" t = {t} |");
    }
    out += &format!("\n|---|---|---|---|{}\n", "---|".repeat(times.len()));
    for (dx, n, dt, wall, cells) in rows {
        out += &format!("| {dx} | {n} | {dt:.3e} | {wall:.1} |");
        for c in cells {
            out += &format!(" {c} |");
        }
        out += "\n";
    }
    out
}

impl Validation {
    /// The tables of the cases run, as Markdown.
    pub fn markdown(&self) -> String {
        let mut report = String::new();
        if !self.rpf.is_empty() {
            report += &self.rpf_markdown();
        }
        if !self.tgv.is_empty() {
            report += &self.tgv_markdown();
        }
        if !self.ldc.is_empty() {
            report += &self.ldc_markdown();
        }
        if !self.array.is_empty() {
            report += &self.array_markdown();
        }
        if !self.dam.is_empty() {
            report += &self.dam_markdown();
        }
        if !self.cylinder.is_empty() {
            report += &self.cylinder_markdown();
        }
        report
    }

    fn rpf_markdown(&self) -> String {
        let mut report = String::from(
            "Reverse Poiseuille flow: relative L2 error of u_x(y) in 40 bins (peak SPH vs \
             analytic)\n\n",
        );
        report += &markdown_table(
            &self.plan.rpf_times,
            self.rpf.iter().map(|r| {
                let cells = r.profiles.iter().map(|p| {
                    format!(
                        "{:.2}% ({:.3} vs {:.3})",
                        100.0 * p.rel_l2,
                        p.peak.0,
                        p.peak.1
                    )
                });
                (r.dx, r.n, r.dt, r.wall_s, cells.collect())
            }),
        );
        report + "\n"
    }

    fn tgv_markdown(&self) -> String {
        let mut report = String::from(
            "Taylor-Green vortex (Re = 100): relative error of the mean kinetic energy\n\n",
        );
        report += &markdown_table(
            &self.plan.tgv_times,
            self.tgv.iter().map(|r| {
                let cells = r
                    .rel_error
                    .iter()
                    .map(|(_, e)| format!("{:.3}%", 100.0 * e));
                (r.dx, r.n, r.dt, r.wall_s, cells.collect())
            }),
        );
        report + "\n"
    }

    fn array_markdown(&self) -> String {
        let mut report = format!(
            "\nSquare array of cylinders, Stokes flow: drag F / (mu U) at t = {} against \
             Sangani & Acrivos (1982)\n\n| dx | fluid particles | wall particles | dt | wall s \
             | phi | Re | F / (mu U) | reference | error | U drift over the last 20% | disc force \
             / body force |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
            self.plan.array_t_end
        );
        for r in &self.array {
            report += &format!(
                "| {} | {} | {} | {:.3e} | {:.1} | {:.4} | {:.3} | {:.2} | {:.2} | {:+.2}% | \
                 {:+.2e} | {:.4} |\n",
                r.dx,
                r.n,
                r.wall_particles,
                r.dt,
                r.wall_s,
                r.phi,
                r.reynolds,
                r.drag,
                r.reference,
                100.0 * r.rel_error,
                r.drift,
                r.force_balance
            );
        }
        report
    }

    fn cylinder_markdown(&self) -> String {
        let three = |x: Option<f64>| x.map_or("-".into(), |s| format!("{s:.3}"));
        let r0 = SCHAEFER_TUREK_2D2;
        let mut report = format!(
            "\nCylinder wake: from t = {} to {}; Schaefer & Turek 2D-2 (blockage 0.24, \
             inflow/outflow): C_D max {:?}, C_L max {:?}, St {:?}. Max: of the filtered \
             forces; fit: of the sinusoid fitted to the unfiltered ones\n\n\
             | dx | fluid particles | wall particles | dt | wall s | Re | C_D mean | C_D max | \
             C_D max (fit) | C_L max | C_L max (fit) | St | St (periodogram) | periods |\n\
             |---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
            self.plan.cylinder_average_from,
            self.plan.cylinder_t_end,
            r0.drag_max,
            r0.lift_max,
            r0.strouhal
        );
        for r in &self.cylinder {
            report += &format!(
                "| {} | {} | {} | {:.3e} | {:.1} | {:.0} | {:.3} | {:.3} | {} | {:.3} | {} | {} | {} | {} |\n",
                r.dx,
                r.n,
                r.wall_particles,
                r.dt,
                r.wall_s,
                r.reynolds,
                r.drag_mean,
                r.drag_max,
                three(r.drag_max_fit),
                r.lift_max,
                three(r.lift_max_fit),
                three(r.strouhal),
                three(r.strouhal_spectral),
                r.periods
            );
        }
        report
    }

    fn dam_markdown(&self) -> String {
        let mut report = format!(
            "\nDam break: surge front Z = x / a to T = t sqrt(g H) / a = {} against the \
             experiments (n^2 = H / a = 2), rms (mean) of Z_sim - Z_exp\n\n| dx | fluid \
             particles | wall particles | dt | steps | wall s | H / a | Martin & Moyce a = \
             2.25 in | a = 1.125 in | Koshizuka & Oka |\n|---|---|---|---|---|---|---|---|---|\
             ---|\n",
            self.plan.dam_t_end
        );
        let cell = |e: &Option<FrontError>| {
            e.map_or_else(
                || "-".into(),
                |e| format!("{:.3} ({:+.3}), {} points", e.rms, e.mean, e.points),
            )
        };
        for r in &self.dam {
            report += &format!(
                "| {} | {} | {} | {:.3e} | {} | {:.1} | {} | {} | {} | {} |\n",
                r.dx,
                r.n,
                r.wall_particles,
                r.dt,
                r.steps,
                r.wall_s,
                r.column.1 / r.column.0,
                cell(&r.martin_moyce),
                cell(&r.martin_moyce_small),
                cell(&r.koshizuka_oka)
            );
        }
        report
    }

    fn ldc_markdown(&self) -> String {
        let mut report = format!(
            "Lid-driven cavity (Re = 100): centre-line velocities averaged over t = {} to {} \
             against Ghia, Ghia & Shin (1982), rms (max) over their 15 inner points, in units \
             of the lid speed\n\n| dx | fluid particles | wall particles | dt | wall s | u(0.5, y) \
             | v(x, 0.5) |\n|---|---|---|---|---|---|---|\n",
            self.plan.ldc_average_from, self.plan.ldc_t_end
        );
        for r in &self.ldc {
            report += &format!(
                "| {} | {} | {} | {:.3e} | {:.1} | {:.4} ({:.4}) | {:.4} ({:.4}) |\n",
                r.dx,
                r.n,
                r.wall_particles,
                r.dt,
                r.wall_s,
                r.mean.u.rms,
                r.mean.u.max,
                r.mean.v.rms,
                r.mean.v.max
            );
        }
        report
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The periodogram's peak finds a sinusoid's frequency to the grid step through noise
    /// that adds zero crossings, and the larger of two tones.
    #[test]
    fn the_harmonic_fit_recovers_a_tone_beside_noise_and_a_second_tone() {
        let t: Vec<f64> = (0..3000).map(|k| 5.0 + k as f64 * 0.001).collect();
        let x: Vec<f64> = t
            .iter()
            .enumerate()
            .map(|(k, &t)| {
                let noise = ((k as f64 * 12.9898).sin() * 43758.5453).rem_euclid(1.0) - 0.5;
                0.3 + 0.9 * (std::f64::consts::TAU * 3.0 * t + 0.7).sin()
                    + 0.2 * (std::f64::consts::TAU * 17.0 * t).cos()
                    + 0.05 * noise
            })
            .collect();
        let (c, a) = harmonic_fit(&t, &x, 3.0);
        // 9 whole periods of the tone, 51 of the other: they are nearly orthogonal
        assert!((c - 0.3).abs() < 5e-3 && (a - 0.9).abs() < 5e-3, "{c} {a}");
    }

    #[test]
    fn the_dominant_frequency_is_the_largest_tone() {
        let t: Vec<f64> = (0..2400).map(|k| 6.0 + 0.0025 * k as f64).collect();
        let tone = |f: f64, a: f64, x: f64| a * (2.0 * std::f64::consts::PI * f * x).sin();
        let x: Vec<f64> = t
            .iter()
            .enumerate()
            .map(|(k, &x)| {
                let noise = 0.3 * ((k as f64 * 12.9898).sin() * 43758.5453).fract();
                tone(1.337, 1.0, x) + tone(3.1, 0.4, x) + noise
            })
            .collect();
        let f = dominant_frequency(&t, &x).unwrap();
        assert!((f - 1.337).abs() <= 0.0015, "{f}");
        assert_eq!(dominant_frequency(&t[..10], &x[..10]), None);
    }

    /// A jittered RPF lattice with every particle at the analytic velocity of time `t`,
    /// scaled by `scale`.
    fn exact(t: f64, scale: f64) -> (Particles, Scene) {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../configs/scenes/rpf2d.yaml");
        let scene = Scene::load(&path, &["position_noise=0.3".into()]).unwrap();
        let mut p = Particles::lattice(&scene);
        let nu = scene.kinematic_viscosity();
        for i in 0..p.len() {
            let y = p.positions[2 * i + 1];
            p.velocities[2 * i] = scale * reverse_poiseuille_ux(y, t, 1.0, nu, 1.0);
            p.velocities[2 * i + 1] = 0.0;
        }
        (p, scene)
    }

    fn scene(name: &str, overrides: &[&str]) -> Scene {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(format!("../../configs/scenes/{name}.yaml"));
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        Scene::load(&path, &o).unwrap()
    }

    /// The reference cases refuse scenes they have no reference for, naming the scene and
    /// what is missing, before simulating anything.
    #[test]
    fn the_reference_cases_refuse_scenes_they_do_not_fit() {
        let dev = burn::tensor::Device::default();
        let e = validate_ldc(
            &scene("ldc2d", &["fluid.viscosity=0.02"]),
            &[0.05],
            1.0,
            0.5,
            &dev,
            |_| {},
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("Re = U L / nu = 50") && e.contains("ldc2d"),
            "{e}"
        );
        let e = validate_ldc(&scene("ldc2d", &[]), &[0.05], 1.0, 2.0, &dev, |_| {})
            .unwrap_err()
            .to_string();
        assert!(e.contains("after its end"), "{e}");
        let e = validate_array(&scene("rpf2d", &[]), &[0.05], 1.0, &dev, |_| {})
            .unwrap_err()
            .to_string();
        assert!(e.contains("rpf2d") && e.contains("one disc"), "{e}");
        let wide = "walls=[{kind: disc, centre: [0.5, 0.5], radius: 0.3}]";
        let e = validate_array(
            &scene("cylinder_array2d", &[wide]),
            &[0.05],
            1.0,
            &dev,
            |_| {},
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("solid fraction 0.28") && e.contains("phi <= 0.1"),
            "{e}"
        );
        assert!((array_reference(0.1).unwrap() - 24.83).abs() < 1e-12);
        assert!((array_reference(0.07).unwrap() - square_array_drag(0.07)).abs() < 1e-12);
    }

    #[test]
    fn exact_velocities_give_zero_profile_error_and_a_scaled_field_its_scale() {
        for t in [0.1, 1.0, 10.0] {
            let (p, scene) = exact(t, 1.0);
            let prof = rpf_profile(&p, &scene, t, PROFILE_BINS).unwrap();
            assert!(prof.rel_l2 < 1e-12, "t = {t}: {}", prof.rel_l2);
            assert_eq!(prof.y.len(), PROFILE_BINS);
            let (q, _) = exact(t, 1.1);
            let prof = rpf_profile(&q, &scene, t, PROFILE_BINS).unwrap();
            assert!(
                (prof.rel_l2 - 0.1).abs() < 1e-12,
                "t = {t}: {}",
                prof.rel_l2
            );
        }
    }
}
