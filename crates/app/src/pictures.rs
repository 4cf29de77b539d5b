//! Pictures of a dataset: particle snapshots coloured by speed, kinetic energy over time,
//! and for reverse Poiseuille scenes the velocity profile against the analytic series.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::plot::{LinePlot, Mark, ParticlePlot, Series, line_plot, panels};
use crate::validate::{PROFILE_BINS, rpf_profile};
use mrflow_data::trajectory::{METADATA, Metadata, TRAJECTORY, read_trajectory};
use mrflow_graphs::BodyForce;
use mrflow_sph::analytic::taylor_green_kinetic_energy;
use mrflow_sph::scene::InitialVelocity;
use mrflow_sph::{Particles, Scene};

/// Writes `snapshots.png`, `kinetic_energy.png` and, for RPF scenes, `profile.png` into
/// the dataset directory `dir`; returns their paths.
pub fn dataset_pictures(dir: &Path) -> Result<Vec<PathBuf>> {
    let meta = Metadata::read(dir)?;
    let scene: Scene = serde_json::from_value(meta.scene.clone())
        .with_context(|| format!("the scene in {}", dir.join(METADATA).display()))?;
    let traj = read_trajectory(&dir.join(TRAJECTORY))?;
    let (t_count, _, dim) = traj.shape;
    let frame = |t: usize| {
        let f = traj.frame(t);
        Particles {
            dim,
            positions: f.positions,
            velocities: f.velocities,
            mass: f.mass,
        }
    };
    let mut written = Vec::new();
    if t_count == 0 {
        return Ok(written);
    }
    if dim == 2 {
        // four snapshots evenly spaced over the run, one colour scale
        let picks: Vec<usize> = (0..4).map(|k| k * (t_count - 1) / 3).collect();
        let mut picks = picks;
        picks.dedup();
        let frames: Vec<(f64, Vec<[f64; 2]>, Vec<f64>)> = picks
            .iter()
            .map(|&t| {
                let p = frame(t);
                let pos = p.positions.chunks_exact(2).map(|x| [x[0], x[1]]).collect();
                let speed = p
                    .velocities
                    .chunks_exact(2)
                    .map(|v| (v[0] * v[0] + v[1] * v[1]).sqrt())
                    .collect();
                (traj.times[t], pos, speed)
            })
            .collect();
        let titles: Vec<String> = frames.iter().map(|f| format!("t = {:.2}", f.0)).collect();
        let plots: Vec<ParticlePlot> = frames
            .iter()
            .zip(&titles)
            .map(|(f, title)| ParticlePlot {
                title,
                positions: &f.1,
                values: &f.2,
                value_label: "|v|",
                x_range: (meta.box_lo[0], meta.box_hi[0]),
                y_range: (meta.box_lo[1], meta.box_hi[1]),
            })
            .collect();
        let path = dir.join("snapshots.png");
        panels(
            &path,
            &format!("{}: particles coloured by speed", scene.name),
            &plots,
            None,
        )?;
        written.push(path);
    }
    // kinetic energy over time, with the analytic curve where one exists
    let scene = &scene;
    let mut series = vec![Series {
        label: "SPH".into(),
        points: (0..t_count)
            .map(|t| (traj.times[t], frame(t).mean_kinetic_energy()))
            .collect(),
        mark: Mark::LineDots,
        colour: None,
    }];
    let nu = scene.kinematic_viscosity();
    let mut log_y = false;
    if let Some(InitialVelocity::TaylorGreen { amplitude }) = scene.initial_velocity {
        series.push(Series {
            label: "analytic".into(),
            points: traj
                .times
                .iter()
                .map(|&t| (t, taylor_green_kinetic_energy(t, amplitude, nu)))
                .collect(),
            mark: Mark::Line,
            colour: None,
        });
        log_y = true;
    }
    let is_rpf = matches!(scene.body_force, Some(BodyForce::ReversePoiseuille { .. }))
        && scene.initial_velocity.is_none()
        && dim == 2;
    if is_rpf {
        let mut analytic = Vec::new();
        for t in 0..t_count {
            let prof = rpf_profile(&frame(t), scene, traj.times[t], PROFILE_BINS)?;
            let e =
                prof.analytic.iter().map(|u| 0.5 * u * u).sum::<f64>() / prof.analytic.len() as f64;
            analytic.push((traj.times[t], e));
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
    written.push(path);
    if is_rpf {
        // profiles at up to four frames spread over the run
        let mut picks: Vec<usize> = (1..=4).map(|k| k * (t_count - 1) / 4).collect();
        picks.dedup();
        let mut series = Vec::new();
        for (k, &t) in picks.iter().enumerate() {
            let prof = rpf_profile(&frame(t), scene, traj.times[t], PROFILE_BINS)?;
            series.push(Series {
                label: format!("analytic t = {:.2}", prof.time),
                points: prof
                    .y
                    .iter()
                    .zip(&prof.analytic)
                    .map(|(&y, &u)| (y, u))
                    .collect(),
                mark: Mark::Line,
                colour: Some(k),
            });
            series.push(Series {
                label: format!(
                    "SPH t = {:.2} (rel. L2 {:.2}%)",
                    prof.time,
                    100.0 * prof.rel_l2
                ),
                points: prof
                    .y
                    .iter()
                    .zip(&prof.sph)
                    .map(|(&y, &u)| (y, u))
                    .collect(),
                mark: Mark::Dots,
                colour: Some(k),
            });
        }
        let path = dir.join("profile.png");
        line_plot(
            &path,
            &LinePlot {
                title: &format!("{}: u_x(y) in {PROFILE_BINS} bins", scene.name),
                x_label: "y",
                y_label: "u_x",
                log_y: false,
                series: &series,
            },
        )?;
        written.push(path);
    }
    Ok(written)
}
