//! Pictures of a dataset: particle snapshots coloured by speed, kinetic energy over time,
//! and for reverse Poiseuille scenes the velocity profile against the analytic series.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::plot::{LinePlot, Mark, ParticlePlot, Series, line_plot, panels};
use crate::validate::{PROFILE_BINS, rpf_profile};
use mrflow_data::trajectory::{METADATA, Metadata, TRAJECTORY, Trajectory, read_trajectory};
use mrflow_graphs::BodyForce;
use mrflow_sph::analytic::taylor_green_kinetic_energy;
use mrflow_sph::scene::InitialVelocity;
use mrflow_sph::{Particles, Scene};

/// A dataset read back for its pictures.
struct Dataset {
    scene: Scene,
    meta: Metadata,
    traj: Trajectory,
}

/// The live particles of frame `t` of `traj`.
pub(crate) fn frame_particles(traj: &Trajectory, t: usize) -> Particles {
    let f = traj.frame(t);
    Particles {
        dim: traj.shape.2,
        positions: f.positions,
        velocities: f.velocities,
        mass: f.mass,
    }
}

impl Dataset {
    /// The live particles of frame `t`.
    fn frame(&self, t: usize) -> Particles {
        frame_particles(&self.traj, t)
    }

    fn frames(&self) -> usize {
        self.traj.shape.0
    }

    /// A reverse Poiseuille flow from rest in 2D, which has an analytic profile.
    fn is_rpf(&self) -> bool {
        matches!(
            self.scene.body_force,
            Some(BodyForce::ReversePoiseuille { .. })
        ) && self.scene.initial_velocity.is_none()
            && self.traj.shape.2 == 2
    }
}

/// Writes `snapshots.png` (2D), `kinetic_energy.png` and, for RPF scenes, `profile.png`
/// into the dataset directory `dir`; returns their paths.
///
/// # Errors
/// When the dataset cannot be read or a picture cannot be written.
pub fn dataset_pictures(dir: &Path) -> Result<Vec<PathBuf>> {
    let meta = Metadata::read(dir)?;
    let scene: Scene = serde_json::from_value(meta.scene.clone())
        .with_context(|| format!("the scene in {}", dir.join(METADATA).display()))?;
    let traj = read_trajectory(&dir.join(TRAJECTORY))?;
    let ds = Dataset { scene, meta, traj };
    let mut written = Vec::new();
    if ds.frames() == 0 {
        return Ok(written);
    }
    if ds.traj.shape.2 == 2 {
        written.push(snapshots(dir, &ds)?);
    }
    written.push(kinetic_energy(dir, &ds)?);
    if ds.is_rpf() {
        written.push(profiles(dir, &ds)?);
    }
    Ok(written)
}

/// `snapshots.png`: four frames evenly spaced over the run, one colour scale.
fn snapshots(dir: &Path, ds: &Dataset) -> Result<PathBuf> {
    let t_count = ds.frames();
    let mut picks: Vec<usize> = (0..4).map(|k| k * (t_count - 1) / 3).collect();
    picks.dedup();
    let frames: Vec<(f64, Vec<[f64; 2]>, Vec<f64>)> = picks
        .iter()
        .map(|&t| {
            let p = ds.frame(t);
            let pos = p.positions.chunks_exact(2).map(|x| [x[0], x[1]]).collect();
            let speed = p
                .velocities
                .chunks_exact(2)
                .map(|v| (v[0] * v[0] + v[1] * v[1]).sqrt())
                .collect();
            (ds.traj.times[t], pos, speed)
        })
        .collect();
    let titles: Vec<String> = frames.iter().map(|f| format!("t = {:.2}", f.0)).collect();
    let (lo, hi) = (&ds.meta.box_lo, &ds.meta.box_hi);
    let plots: Vec<ParticlePlot> = frames
        .iter()
        .zip(&titles)
        .map(|(f, title)| ParticlePlot {
            title,
            positions: &f.1,
            values: &f.2,
            value_label: "|v|",
            x_range: (lo[0], hi[0]),
            y_range: (lo[1], hi[1]),
        })
        .collect();
    let path = dir.join("snapshots.png");
    let title = format!("{}: particles coloured by speed", ds.scene.name);
    panels(&path, &title, &plots, None)?;
    Ok(path)
}

/// `kinetic_energy.png`: the mean kinetic energy over time, with the analytic curve where
/// one exists (Taylor-Green decay, the binned RPF series).
fn kinetic_energy(dir: &Path, ds: &Dataset) -> Result<PathBuf> {
    let (scene, times) = (&ds.scene, &ds.traj.times);
    let mut series = vec![Series {
        label: "SPH".into(),
        points: (0..ds.frames())
            .map(|t| (times[t], ds.frame(t).mean_kinetic_energy()))
            .collect(),
        mark: Mark::LineDots,
        colour: None,
    }];
    let nu = scene.kinematic_viscosity();
    let mut log_y = false;
    if let Some(InitialVelocity::TaylorGreen { amplitude }) = scene.initial_velocity {
        series.push(Series {
            label: "analytic".into(),
            points: times
                .iter()
                .map(|&t| (t, taylor_green_kinetic_energy(t, amplitude, nu)))
                .collect(),
            mark: Mark::Line,
            colour: None,
        });
        log_y = true;
    }
    if ds.is_rpf() {
        let mut analytic = Vec::new();
        for (t, &time) in times.iter().enumerate() {
            let prof = rpf_profile(&ds.frame(t), scene, time, PROFILE_BINS)?;
            let e =
                prof.analytic.iter().map(|u| 0.5 * u * u).sum::<f64>() / prof.analytic.len() as f64;
            analytic.push((time, e));
        }
        series.push(Series {
            label: "analytic (binned series)".into(),
            points: analytic,
            mark: Mark::Line,
            colour: None,
        });
    }
    let path = dir.join("kinetic_energy.png");
    line_plot(
        &path,
        &LinePlot {
            title: &format!("{}: mean kinetic energy per unit mass", scene.name),
            x_label: "t",
            y_label: "E_kin",
            log_y,
            series: &series,
        },
    )?;
    Ok(path)
}

/// `profile.png`: `u_x(y)` of the SPH run and the analytic series at up to four frames
/// spread over the run.
fn profiles(dir: &Path, ds: &Dataset) -> Result<PathBuf> {
    let t_count = ds.frames();
    let mut picks: Vec<usize> = (1..=4).map(|k| k * (t_count - 1) / 4).collect();
    picks.dedup();
    let mut series = Vec::new();
    for (k, &t) in picks.iter().enumerate() {
        let prof = rpf_profile(&ds.frame(t), &ds.scene, ds.traj.times[t], PROFILE_BINS)?;
        let curve = |u: &[f64]| prof.y.iter().zip(u).map(|(&y, &u)| (y, u)).collect();
        series.push(Series {
            label: format!("analytic t = {:.2}", prof.time),
            points: curve(&prof.analytic),
            mark: Mark::Line,
            colour: Some(k),
        });
        series.push(Series {
            label: format!(
                "SPH t = {:.2} (rel. L2 {:.2}%)",
                prof.time,
                100.0 * prof.rel_l2
            ),
            points: curve(&prof.sph),
            mark: Mark::Dots,
            colour: Some(k),
        });
    }
    let path = dir.join("profile.png");
    line_plot(
        &path,
        &LinePlot {
            title: &format!("{}: u_x(y) in {PROFILE_BINS} bins", ds.scene.name),
            x_label: "y",
            y_label: "u_x",
            log_y: false,
            series: &series,
        },
    )?;
    Ok(path)
}
