//! mrflow's own datasets (`metadata.json` + `trajectory.npz`, see [`crate::trajectory`]) as
//! learning datasets: one trajectory per directory, cut in time into train, valid and test
//! parts as LagrangeBench does with its single long RPF-2D run (2:1:1).

use std::path::Path;

use crate::dataset::{DatasetMeta, LearnDataset, Sequence, Split};
use crate::error::DataError;
use crate::trajectory::{METADATA, Metadata, TRAJECTORY, Trajectory, read_trajectory};

/// Reads an mrflow dataset directory and splits its frames in time: the first
/// `fractions[0]` of the frames train, the next `fractions[1]` validate, the rest test.
///
/// # Errors
/// When the files are missing or malformed (naming the file), when the run has no fixed
/// time between frames (an automatic step writes uneven frames), when it is a
/// dual-resolution run (per-frame particle sets are not supported by this loader yet), or
/// when a part would have fewer than `min_frames` frames.
pub fn read(dir: &Path, fractions: [f64; 2], min_frames: usize) -> Result<LearnDataset, DataError> {
    let (meta, traj) = read_one(dir)?;
    let traj_path = dir.join(TRAJECTORY);
    let t = traj.shape.0;
    let [train, valid, test] = split_in_time(&traj, fractions)?;
    if train.sequences.first().map_or(0, |s| s.n_frames) < min_frames {
        return Err(DataError::unusable(
            traj_path.display().to_string(),
            format!(
                "{t} frames give the training part {} frames, fewer than the {min_frames} a \
                 window needs",
                train.sequences.first().map_or(0, |s| s.n_frames)
            ),
        ));
    }
    Ok(LearnDataset {
        meta,
        train,
        valid,
        test,
    })
}

/// One single-resolution trajectory directory with evenly spaced frames: the learning
/// metadata and the trajectory, checked against each other.
///
/// # Errors
/// See [`read`].
pub fn read_one(dir: &Path) -> Result<(DatasetMeta, Trajectory), DataError> {
    let meta_path = dir.join(METADATA);
    let meta = Metadata::read(dir)?;
    let unusable = |reason: &str| DataError::unusable(meta_path.display().to_string(), reason);
    if meta.multi_resolution {
        return Err(unusable(
            "a dual-resolution dataset (particles split and merge) cannot be used for \
             single-resolution training",
        ));
    }
    let Some(dt) = meta.dt_frame else {
        return Err(unusable(
            "frames are not evenly spaced (the scene used an automatic time step); set a \
             fixed `dt` in the scene to make a learning dataset",
        ));
    };
    let traj_path = dir.join(TRAJECTORY);
    let traj = read_trajectory(&traj_path)?;
    let (t, n, dim) = traj.shape;
    if dim != meta.dim || n != meta.n_particles {
        return Err(DataError::Format {
            path: traj_path,
            reason: format!(
                "arrays are [{t}, {n}, {dim}] but the metadata says {} particles in {}D",
                meta.n_particles, meta.dim
            ),
        });
    }
    let external_force = meta.body_force().map_err(|e| DataError::Format {
        path: meta_path.clone(),
        reason: format!("scene.body_force: {e}"),
    })?;
    let bodies = meta.bodies().map_err(|(key, reason)| DataError::Format {
        path: meta_path.clone(),
        reason: format!("{key}: {reason}"),
    })?;
    let learn = DatasetMeta {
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
        bodies,
        stats: None,
    };
    Ok((learn, traj))
}

/// All frames of `traj` as one f32 sequence of fluid particles.
pub fn sequence(traj: &Trajectory) -> Sequence {
    let (t, n, _) = traj.shape;
    Sequence {
        positions: traj.positions.iter().map(|&x| x as f32).collect(),
        particle_type: traj.particle_type.clone(),
        n_frames: t,
        n_particles: n,
        external_force: None,
    }
}

/// The frames of `traj` cut in time: the first `fractions[0]` train, the next
/// `fractions[1]` validate, the rest test (a part with no frames has no sequence).
fn split_in_time(traj: &Trajectory, fractions: [f64; 2]) -> Result<[Split; 3], DataError> {
    let (t, n, dim) = traj.shape;
    let [f_train, f_valid] = fractions;
    if !(f_train > 0.0 && f_valid >= 0.0 && f_train + f_valid <= 1.0) {
        return Err(DataError::unusable(
            "split",
            format!(
                "fractions must satisfy 0 < train, 0 <= valid, train + valid <= 1, got \
                 {fractions:?}"
            ),
        ));
    }
    let n_train = (t as f64 * f_train).round() as usize;
    let n_valid = (t as f64 * f_valid).round() as usize;
    let cuts = [0, n_train, (n_train + n_valid).min(t), t];
    Ok(std::array::from_fn(|k| {
        let (a, b) = (cuts[k], cuts[k + 1]);
        Split {
            sequences: if a == b {
                Vec::new()
            } else {
                vec![Sequence {
                    positions: traj.positions[a * n * dim..b * n * dim]
                        .iter()
                        .map(|&x| x as f32)
                        .collect(),
                    particle_type: traj.particle_type.clone(),
                    n_frames: b - a,
                    n_particles: n,
                    external_force: None,
                }]
            },
        }
    }))
}
