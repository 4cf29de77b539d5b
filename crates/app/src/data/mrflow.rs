//! mrflow's own datasets (`metadata.json` + `trajectory.npz`, see [`crate::dataset`]) as
//! learning datasets: one trajectory per directory, cut in time into train, valid and test
//! parts as LagrangeBench does with its single long RPF-2D run (2:1:1).

use std::path::Path;

use anyhow::{Context, Result, bail};
use mrflow_sph::scene::BodyForce;

use super::{DatasetMeta, ExternalForce, LearnDataset, Sequence, Split};
use crate::dataset::{METADATA, Metadata, TRAJECTORY, read_trajectory};

/// Reads an mrflow dataset directory and splits its frames in time: the first
/// `fractions[0]` of the frames train, the next `fractions[1]` validate, the rest test.
///
/// # Errors
/// When the files are missing or malformed (naming the file), when the run has no fixed
/// time between frames (an automatic step writes uneven frames), when it is a
/// dual-resolution run (per-frame particle sets are not supported by this loader yet), or
/// when a part would have fewer than `min_frames` frames.
pub fn read(dir: &Path, fractions: [f64; 2], min_frames: usize) -> Result<LearnDataset> {
    let meta_path = dir.join(METADATA);
    let text = std::fs::read_to_string(&meta_path)
        .with_context(|| format!("reading {}", meta_path.display()))?;
    let meta: Metadata =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", meta_path.display()))?;
    if meta.multi_resolution {
        bail!(
            "{}: a dual-resolution dataset (particles split and merge) cannot be used for \
             single-resolution training",
            meta_path.display()
        );
    }
    let Some(dt) = meta.dt_frame else {
        bail!(
            "{}: frames are not evenly spaced (the scene used an automatic time step); set a \
             fixed `dt` in the scene to make a learning dataset",
            meta_path.display()
        );
    };
    let traj_path = dir.join(TRAJECTORY);
    let traj = read_trajectory(&traj_path)?;
    let (t, n, dim) = traj.shape;
    if dim != meta.dim || n != meta.n_particles {
        bail!(
            "{}: arrays are [{t}, {n}, {dim}] but the metadata says {} particles in {}D",
            traj_path.display(),
            meta.n_particles,
            meta.dim
        );
    }
    let [f_train, f_valid] = fractions;
    if !(f_train > 0.0 && f_valid >= 0.0 && f_train + f_valid <= 1.0) {
        bail!(
            "split fractions must satisfy 0 < train, 0 <= valid, train + valid <= 1, got {fractions:?}"
        );
    }
    let n_train = (t as f64 * f_train).round() as usize;
    let n_valid = (t as f64 * f_valid).round() as usize;
    let cuts = [0, n_train, (n_train + n_valid).min(t), t];
    let parts: Vec<Split> = cuts
        .windows(2)
        .map(|c| {
            let len = c[1] - c[0];
            Split {
                sequences: if len == 0 {
                    Vec::new()
                } else {
                    vec![Sequence {
                        positions: traj.positions[c[0] * n * dim..c[1] * n * dim]
                            .iter()
                            .map(|&x| x as f32)
                            .collect(),
                        particle_type: vec![0; n],
                        n_frames: len,
                        n_particles: n,
                    }]
                },
            }
        })
        .collect();
    if cuts[1] < min_frames {
        bail!(
            "{}: {t} frames give the training part {} frames, fewer than the {min_frames} a \
             window needs",
            traj_path.display(),
            cuts[1]
        );
    }
    let external_force = meta.scene.body_force.as_ref().map(|f| match f {
        BodyForce::Constant { acceleration } => ExternalForce::Constant {
            acceleration: acceleration.clone(),
        },
        BodyForce::ReversePoiseuille { magnitude } => ExternalForce::ReversePoiseuille {
            magnitude: *magnitude,
        },
    });
    let mut it = parts.into_iter();
    let (train, valid, test) = (
        it.next().unwrap_or_default(),
        it.next().unwrap_or_default(),
        it.next().unwrap_or_default(),
    );
    Ok(LearnDataset {
        meta: DatasetMeta {
            dim,
            bounds: meta
                .box_lo
                .iter()
                .zip(&meta.box_hi)
                .map(|(&lo, &hi)| [lo, hi])
                .collect(),
            periodic: meta.periodic.clone(),
            dt,
            dx: meta.dx,
            connectivity_radius: meta.connectivity_radius,
            external_force,
            stats: None,
        },
        train,
        valid,
        test,
    })
}
