//! Accuracy against cost of the dual-resolution solver: on the reverse Poiseuille flow,
//! fine-only, coarse-only and dual-resolution runs (bands along the flow, interface across
//! it) against the analytic series; on the cylinder wake, coarse-only and dual-resolution
//! runs against the fine-only one (drag, Strouhal number, the wake's velocity profile);
//! each with its run time per simulated time unit.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use burn::tensor::Device;
use serde::Serialize;

use mrflow_multires::Region;
use mrflow_sph::{Particles, Scene};

use crate::plot::{LinePlot, Mark, Series, line_plot};
use crate::validate::{
    PROFILE_BINS, Profile, WakeResult, rpf_profile, validate_cylinder, validation_dt,
};

/// Profile errors of one run at one time.
#[derive(Clone, Debug, Serialize)]
pub struct TradePoint {
    /// Simulated time.
    pub time: f64,
    /// Relative L2 error of `u_x(y)` over all particles.
    pub all: f64,
    /// The same over the particles inside the reference fine region.
    pub fine_region: f64,
    /// The same over the particles outside it.
    pub coarse_region: f64,
    /// The whole profile (for the plot).
    pub profile: Profile,
}

/// One run of the comparison.
#[derive(Clone, Debug, Serialize)]
pub struct TradeRun {
    /// What it is (`fine only`, ...).
    pub label: String,
    /// Particles at the start and at the end.
    pub particles: (usize, usize),
    /// Time step.
    pub dt: f64,
    /// Wall time of the run (s), without set-up and measurement.
    pub wall_s: f64,
    /// Wall seconds per simulated time unit.
    pub wall_per_time: f64,
    /// Errors at the requested times.
    pub points: Vec<TradePoint>,
    /// Splits and merges (dual runs).
    pub splits: u64,
    /// Merges.
    pub merges: u64,
    /// Kinetic energy removed by merges, relative to the final kinetic energy.
    pub merge_energy_loss: f64,
    /// Worst relative mass and momentum change of one split/merge pass.
    pub conservation: (f64, f64),
}

/// Scenes of the comparison.
pub struct TradeScenes<'a> {
    /// Single-resolution RPF (`rpf2d.yaml`).
    pub single: &'a Scene,
    /// Dual resolution with bands along the flow (`rpf2d_mr.yaml`).
    pub bands: &'a Scene,
    /// Dual resolution with the interface across the flow (`rpf2d_cross.yaml`).
    pub crossing: &'a Scene,
}

fn subset(p: &Particles, keep: impl Fn(&[f64]) -> bool) -> Particles {
    let d = p.dim;
    let idx: Vec<usize> = (0..p.len())
        .filter(|&i| keep(&p.positions[i * d..(i + 1) * d]))
        .collect();
    Particles {
        dim: d,
        positions: idx
            .iter()
            .flat_map(|&i| p.positions[i * d..(i + 1) * d].to_vec())
            .collect(),
        velocities: idx
            .iter()
            .flat_map(|&i| p.velocities[i * d..(i + 1) * d].to_vec())
            .collect(),
        mass: idx.iter().map(|&i| p.mass[i]).collect(),
    }
}

fn point(p: &Particles, scene: &Scene, region: &Region, time: f64) -> Result<TradePoint> {
    let profile = rpf_profile(p, scene, time, PROFILE_BINS)?;
    let inside = subset(p, |x| region.depth(x, time) > 0.0);
    let outside = subset(p, |x| region.depth(x, time) <= 0.0);
    let err = |q: &Particles| -> Result<f64> {
        if q.is_empty() {
            Ok(f64::NAN)
        } else {
            Ok(rpf_profile(q, scene, time, PROFILE_BINS)?.rel_l2)
        }
    };
    Ok(TradePoint {
        time,
        all: profile.rel_l2,
        fine_region: err(&inside)?,
        coarse_region: err(&outside)?,
        profile,
    })
}

fn region_of(scene: &Scene) -> Result<Region> {
    let mr = scene
        .multi_resolution
        .as_ref()
        .with_context(|| format!("scene `{}` has no multi_resolution section", scene.name))?;
    let geometry = mrflow_graphs::PeriodicBox::new(
        vec![0.0; scene.dim()],
        scene.box_size.clone(),
        scene.periodic.clone(),
    )?;
    Ok(Region::new(
        mr.fine_region.clone(),
        geometry,
        "multi_resolution.fine_region",
    )?)
}

fn kinetic(p: &Particles) -> f64 {
    (0..p.len())
        .map(|i| {
            let v = &p.velocities[i * p.dim..(i + 1) * p.dim];
            0.5 * p.mass[i] * v.iter().map(|x| x * x).sum::<f64>()
        })
        .sum()
}

/// Runs `scene` on the solver it needs to each of `times` (fixed `dt`) and measures it
/// against the analytic profile inside and outside `region`.
fn measure(
    label: &str,
    scene: &Scene,
    region: &Region,
    times: &[f64],
    device: &Device,
    progress: &mut dyn FnMut(&str),
) -> Result<TradeRun> {
    let dt = scene.dt.context("a trade-off run needs a fixed dt")?;
    let mut sim = mrflow_sph::start(scene, device)?;
    let n0 = sim.n_particles();
    let mut points = Vec::new();
    let mut wall = 0.0;
    for &t in times {
        let start = Instant::now();
        let target = (t / dt).round() as u64;
        while sim.step() < target {
            sim.advance()?;
            if sim.step().is_multiple_of(1000) {
                progress(&format!("{label}: t = {:.3}", sim.time()));
            }
        }
        wall += start.elapsed().as_secs_f64();
        points.push(point(&sim.frame()?.particles(), scene, region, sim.time())?);
    }
    let t_end = times.last().copied().unwrap_or(1.0);
    let snap = sim.snapshot()?;
    let totals = snap.counters.totals;
    Ok(TradeRun {
        label: label.into(),
        particles: (n0, sim.n_particles()),
        dt,
        wall_s: wall,
        wall_per_time: wall / t_end,
        points,
        splits: totals.splits,
        merges: totals.merges,
        merge_energy_loss: totals.kinetic_energy_lost / kinetic(&snap.frame.particles()),
        conservation: (totals.max_mass_error, totals.max_momentum_error),
    })
}

/// Runs the six configurations (fine only, coarse only, each dual scene with and
/// without the transport velocity) to each of `times` and measures them. The fine-only
/// run uses the dual scenes' fine `dx`, the coarse-only one twice that; the dual runs use
/// the fine-only run's time step (eq. 17 at the fine h), the coarse-only run its own.
///
/// # Errors
/// Times that do not ascend, a scene without `multi_resolution`, a solver failure.
pub fn run_tradeoff(
    scenes: &TradeScenes<'_>,
    times: &[f64],
    device: &Device,
    mut progress: impl FnMut(&str),
) -> Result<Vec<TradeRun>> {
    let t_end = times.last().copied().context("no times given")?;
    if times.windows(2).any(|w| w[1] <= w[0]) {
        bail!("times must ascend: {times:?}");
    }
    let dx = scenes.bands.dx;
    let bands_region = region_of(scenes.bands)?;
    let mut runs = Vec::new();
    for (label, spacing) in [("fine only", dx), ("coarse only", 2.0 * dx)] {
        let mut s = scenes.single.clone();
        s.dx = spacing;
        s.dt = Some(validation_dt(&s, 1.3));
        s.t_end = t_end;
        s.revalidate(Path::new(&format!("{} (dx = {spacing})", s.name)))?;
        runs.push(measure(
            label,
            &s,
            &bands_region,
            times,
            device,
            &mut progress,
        )?);
    }
    // each dual scene as given and with the transport velocity (tau = 0.5 h/c0), at the
    // fine-only run's time step
    let with_tv = |scene: &Scene| {
        let mut s = scene.clone();
        s.transport_velocity = Some(mrflow_sph::scene::TransportVelocity {
            background_pressure: None,
            time_scale: 0.5,
        });
        s
    };
    let (bands_tv, crossing_tv) = (with_tv(scenes.bands), with_tv(scenes.crossing));
    for (label, scene) in [
        ("dual, bands along the flow", scenes.bands),
        ("dual, bands, transport velocity", &bands_tv),
        ("dual, interface across the flow", scenes.crossing),
        ("dual, across, transport velocity", &crossing_tv),
    ] {
        let mut s = scene.clone();
        s.dt = Some(runs[0].dt);
        s.t_end = t_end;
        runs.push(measure(
            label,
            &s,
            &region_of(&s)?,
            times,
            device,
            &mut progress,
        )?);
    }
    Ok(runs)
}

/// The comparison as a Markdown table: one row per run, the errors at each time as
/// `all (fine region / coarse region)`.
pub fn markdown(runs: &[TradeRun]) -> String {
    let Some(first) = runs.first() else {
        return String::new();
    };
    let fine_cost = first.wall_per_time;
    let mut s = String::from("| run | particles | dt | wall s per time unit | cost vs fine only |");
    for p in &first.points {
        s += &format!(" t = {} all (fine / coarse region) |", p.time);
    }
    s += " splits | merges | KE removed by merges |\n|---|---|---|---|---|";
    s += &"---|".repeat(first.points.len() + 3);
    s += "\n";
    for r in runs {
        s += &format!(
            "| {} | {} -> {} | {:.3e} | {:.1} | {:.2} |",
            r.label,
            r.particles.0,
            r.particles.1,
            r.dt,
            r.wall_per_time,
            r.wall_per_time / fine_cost
        );
        for p in &r.points {
            s += &format!(
                " {:.2}% ({:.2}% / {:.2}%) |",
                100.0 * p.all,
                100.0 * p.fine_region,
                100.0 * p.coarse_region
            );
        }
        s += &format!(
            " {} | {} | {:.2}% |\n",
            r.splits,
            r.merges,
            100.0 * r.merge_energy_loss
        );
    }
    s
}

/// Two plots: the profiles at the last time against the analytic series, and error
/// against cost.
pub fn plot(dir: &Path, runs: &[TradeRun]) -> Result<()> {
    let mut series = Vec::new();
    if let Some(p) = runs.first().and_then(|r| r.points.last()) {
        series.push(Series {
            label: format!("analytic t = {}", p.time),
            points: p
                .profile
                .y
                .iter()
                .zip(&p.profile.analytic)
                .map(|(&y, &u)| (y, u))
                .collect(),
            mark: Mark::Line,
            colour: Some(0),
        });
    }
    for (k, r) in runs.iter().enumerate() {
        if let Some(p) = r.points.last() {
            series.push(Series {
                label: format!("{} ({:.2}%)", r.label, 100.0 * p.all),
                points: p
                    .profile
                    .y
                    .iter()
                    .zip(&p.profile.sph)
                    .map(|(&y, &u)| (y, u))
                    .collect(),
                mark: Mark::Dots,
                colour: Some(k + 1),
            });
        }
    }
    line_plot(
        &dir.join("tradeoff_profiles.png"),
        &LinePlot {
            title: "RPF u_x(y): fine only, coarse only, dual resolution",
            x_label: "y",
            y_label: "u_x",
            log_y: false,
            series: &series,
        },
    )?;
    let cost: Vec<Series> = runs
        .iter()
        .enumerate()
        .map(|(k, r)| Series {
            label: r.label.clone(),
            points: r
                .points
                .iter()
                .map(|p| (r.wall_per_time, 100.0 * p.all))
                .collect(),
            mark: Mark::Dots,
            colour: Some(k + 1),
        })
        .collect();
    line_plot(
        &dir.join("tradeoff_cost.png"),
        &LinePlot {
            title: "RPF: profile error (all requested times) against run time",
            x_label: "wall seconds per simulated time unit",
            y_label: "relative L2 error of u_x(y) [%]",
            log_y: true,
            series: &cost,
        },
    )?;
    Ok(())
}

/// One run of the wake comparison and how far it is from the fine-only run.
#[derive(Clone, Debug, Serialize)]
pub struct WakeTradeRun {
    /// What it is (`fine only`, ...).
    pub label: String,
    /// Wall seconds per simulated time unit.
    pub wall_per_time: f64,
    /// That over the fine-only run's.
    pub cost: f64,
    /// `|C_D - C_D,fine| / C_D,fine` of the mean drag.
    pub drag_error: f64,
    /// `|St - St_fine| / St_fine` of the periodogram's Strouhal numbers.
    pub strouhal_error: Option<f64>,
    /// Relative L2 distance of the wake's mean `u_x` profile from the fine-only run's.
    pub mean_u_error: f64,
    /// The same of the `u_y` fluctuation's profile.
    pub rms_v_error: f64,
    /// The drag, mean `u_x` and `u_y` fluctuation errors against the dual solver's
    /// all-fine run instead (the same particles as fine only, the dual solver's density),
    /// when one was given.
    pub vs_dual_all_fine: Option<(f64, f64, f64)>,
    /// This run's cost over the dual solver's all-fine run's, when one was given.
    pub cost_vs_dual_all_fine: Option<f64>,
    /// The run's drag, lift, Strouhal number and profile.
    pub wake: WakeResult,
}

/// The scenes of the wake comparison.
pub struct WakeScenes<'a> {
    /// Single resolution (`cylinder2d.yaml`), run at the dual scene's `dx` and twice it.
    pub single: &'a Scene,
    /// Dual-resolution set-ups (`cylinder2d_dual.yaml`, ...), all at one fine `dx`.
    pub dual: &'a [Scene],
    /// The dual solver with everything fine (`cylinder2d_dual_allfine.yaml`), the second
    /// reference: it separates what the resolution changes from what the dual solver's
    /// density does. It also runs at twice the spacing and step: coarse only on the dual
    /// solver's density.
    pub dual_all_fine: Option<&'a Scene>,
}

/// Runs the cylinder wake fine only (the dual scenes' `dx` and time step), coarse only
/// (twice the spacing, twice the step where eq. 17 allows it) and each dual-resolution
/// set-up to `t_end`, and compares them with the fine-only run from `average_from` on.
///
/// # Errors
/// No dual scene, dual scenes of different `dx`, a scene that is not a cylinder wake, a
/// solver failure.
pub fn run_wake_tradeoff(
    scenes: &WakeScenes<'_>,
    t_end: f64,
    average_from: f64,
    device: &Device,
    mut progress: impl FnMut(&str),
) -> Result<Vec<WakeTradeRun>> {
    let first = scenes
        .dual
        .first()
        .context("no dual-resolution scene given")?;
    let dx = first.dx;
    if let Some(s) = scenes.dual.iter().find(|s| s.dx != dx) {
        bail!(
            "the dual scenes differ in dx: `{}` has {}, `{}` {dx}",
            s.name,
            s.dx,
            first.name
        );
    }
    let mut single = scenes.single.clone();
    single.dt = first.dt;
    let mut coarse = scenes.single.clone();
    coarse.dt = first.dt.map(|dt| 2.0 * dt);
    let mut runs: Vec<(String, &Scene, f64)> = scenes
        .dual
        .iter()
        .map(|s| (format!("dual, {}", s.name), s, dx))
        .collect();
    let coarse_all = scenes.dual_all_fine.map(|s| {
        let mut c = s.clone();
        c.dt = s.dt.map(|dt| 2.0 * dt);
        c
    });
    if let (Some(fine), Some(coarse)) = (scenes.dual_all_fine, &coarse_all) {
        runs.push((
            format!("dual solver, all at 2 dx ({})", fine.name),
            coarse,
            2.0 * dx,
        ));
        runs.push((format!("dual, {}", fine.name), fine, dx));
    }
    let duals = runs.len();
    // the dual runs first: a failure shows before the long fine-only run
    runs.push(("fine only".into(), &single, dx));
    runs.push(("coarse only".into(), &coarse, 2.0 * dx));
    let mut wakes = Vec::new();
    for (label, scene, spacing) in runs {
        let mut r = validate_cylinder(scene, &[spacing], t_end, average_from, device, |m| {
            progress(&format!("{label}: {m}"))
        })?;
        wakes.push((label, r.remove(0)));
    }
    wakes.rotate_left(duals);
    let fine = wakes[0].1.clone();
    let all_fine = scenes
        .dual_all_fine
        .map(|_| wakes[wakes.len() - 1].1.clone());
    let all_fine_cost = all_fine.as_ref().map(|a| a.wall_s / t_end);
    let fine_cost = fine.wall_s / t_end;
    Ok(wakes
        .into_iter()
        .map(|(label, w)| {
            let (mean_u_error, rms_v_error) = w.profile.distance(&fine.profile);
            WakeTradeRun {
                label,
                wall_per_time: w.wall_s / t_end,
                cost: w.wall_s / t_end / fine_cost,
                drag_error: (w.drag_mean - fine.drag_mean).abs() / fine.drag_mean.abs(),
                strouhal_error: w
                    .strouhal_spectral
                    .zip(fine.strouhal_spectral)
                    .map(|(a, b)| (a - b).abs() / b),
                mean_u_error,
                rms_v_error,
                cost_vs_dual_all_fine: all_fine_cost.map(|c| w.wall_s / t_end / c),
                vs_dual_all_fine: all_fine.as_ref().map(|a| {
                    let (u, v) = w.profile.distance(&a.profile);
                    ((w.drag_mean - a.drag_mean).abs() / a.drag_mean.abs(), u, v)
                }),
                wake: w,
            }
        })
        .collect())
}

/// The wake comparison as a Markdown table.
pub fn wake_markdown(runs: &[WakeTradeRun]) -> String {
    let mut s = String::from(
        "| run | particles | dt | wall s per time unit | cost vs fine only | mean C_D (error) | \
         St (error) | max C_L | wake mean u_x error | wake u_y rms error | vs dual all fine: \
         cost, C_D, mean u_x, u_y rms | splits | merges |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in runs {
        let w = &r.wake;
        let st = match (w.strouhal_spectral, r.strouhal_error) {
            (Some(st), Some(e)) => format!("{st:.3} ({:.1}%)", 100.0 * e),
            (Some(st), None) => format!("{st:.3}"),
            _ => "no shedding".into(),
        };
        s += &format!(
            "| {} | {} | {:.2e} | {:.1} | {:.2} | {:.3} ({:.1}%) | {} | {:.2} | {:.1}% | {:.1}% | {} | {} | {} |\n",
            r.label,
            w.n,
            w.dt,
            r.wall_per_time,
            r.cost,
            w.drag_mean,
            100.0 * r.drag_error,
            st,
            w.lift_max,
            100.0 * r.mean_u_error,
            100.0 * r.rms_v_error,
            r.vs_dual_all_fine.zip(r.cost_vs_dual_all_fine).map_or(
                "".into(),
                |((d, u, v), c)| format!(
                    "{c:.2}, {:.1}%, {:.1}%, {:.1}%",
                    100.0 * d,
                    100.0 * u,
                    100.0 * v
                )
            ),
            w.splits,
            w.merges
        );
    }
    s
}

/// Each run's wake against Schaefer & Turek's 2D-2 bounds (the runs' own reference):
/// the largest drag and lift of the fitted sinusoids and the periodogram's Strouhal
/// number, each with its error from the bounds' midpoint (0 inside the bounds is not
/// claimed: the midpoint is the figure).
pub fn wake_reference_markdown(runs: &[WakeTradeRun]) -> String {
    let mid = |b: (f64, f64)| 0.5 * (b.0 + b.1);
    let cell = |x: Option<f64>, bounds: (f64, f64)| {
        x.map_or("-".into(), |x| {
            format!("{x:.3} ({:+.1}%)", 100.0 * (x / mid(bounds) - 1.0))
        })
    };
    let mut s = String::new();
    if let Some(r) = runs.first() {
        let b = r.wake.reference;
        s += &format!(
            "| run | D / dx | C_D mean | C_D max, fit (vs {:?}) | C_L max, fit (vs {:?}) | \
             St (vs {:?}) | C_D max, C_L max filtered over {:.3} |\n\
             |---|---|---|---|---|---|---|\n",
            b.drag_max, b.lift_max, b.strouhal, r.wake.filter
        );
    }
    for r in runs {
        let w = &r.wake;
        let b = w.reference;
        s += &format!(
            "| {} | {:.1} | {:.3} | {} | {} | {} | {:.3}, {:.3} |\n",
            r.label,
            w.diameter / w.dx,
            w.drag_mean,
            cell(w.drag_max_fit, b.drag_max),
            cell(w.lift_max_fit, b.lift_max),
            cell(w.strouhal_spectral, b.strouhal),
            w.drag_max,
            w.lift_max
        );
    }
    s
}

/// The wake's mean `u_x` and `u_y` fluctuation profiles of every run
/// (`tradeoff_wake_profiles.png`).
pub fn wake_plot(dir: &Path, runs: &[WakeTradeRun]) -> Result<()> {
    let mut series = Vec::new();
    for (k, r) in runs.iter().enumerate() {
        let p = &r.wake.profile;
        series.push(Series {
            label: format!("{}: mean u_x", r.label),
            points: p.y.iter().zip(&p.mean_u).map(|(&y, &u)| (y, u)).collect(),
            mark: Mark::Line,
            colour: Some(k),
        });
        series.push(Series {
            label: format!("{}: rms u_y", r.label),
            points: p.y.iter().zip(&p.rms_v).map(|(&y, &v)| (y, v)).collect(),
            mark: Mark::Dots,
            colour: Some(k),
        });
    }
    line_plot(
        &dir.join("tradeoff_wake_profiles.png"),
        &LinePlot {
            title: "cylinder wake 2 D behind the disc: fine only, coarse only, dual",
            x_label: "y",
            y_label: "u_x mean, u_y rms",
            log_y: false,
            series: &series,
        },
    )?;
    Ok(())
}
