//! Per-frame metrics: position MSE and kinetic energy (definitions in the crate
//! documentation), with the input checks every metric shares.

use mrflow_graphs::PeriodicBox;

use crate::error::{MetricsError, ensure};

// ---------------------------------------------------------------------------------------
// Box and minimum image
// ---------------------------------------------------------------------------------------

/// Squared minimum-image distance between particle `i` of `a` and of `b` (`[N, dim]`
/// frames), in f64: the box's own [`PeriodicBox::distance_squared`].
pub(crate) fn sq_dist(bx: &PeriodicBox, a: &[f32], b: &[f32], i: usize) -> f64 {
    let dim = bx.dim();
    let (mut p, mut q) = ([0.0f64; 3], [0.0f64; 3]);
    for ax in 0..dim {
        p[ax] = f64::from(a[i * dim + ax]);
        q[ax] = f64::from(b[i * dim + ax]);
    }
    bx.distance_squared(&p[..dim], &q[..dim])
}

// ---------------------------------------------------------------------------------------
// Input checks
// ---------------------------------------------------------------------------------------

/// Number of particles of a frame of `len` values in `dim` dimensions.
pub(crate) fn particle_count(what: &str, len: usize, dim: usize) -> Result<usize, MetricsError> {
    ensure!(
        dim > 0 && len.is_multiple_of(dim),
        "{what}: {len} values are not a whole number of {dim}-dimensional positions"
    );
    Ok(len / dim)
}

/// Particles of two frames that must match, checked.
pub(crate) fn paired_count(
    what: &str,
    a: &[f32],
    b: &[f32],
    dim: usize,
) -> Result<usize, MetricsError> {
    ensure!(
        a.len() == b.len(),
        "{what}: the two frames have {} and {} values (dim {dim})",
        a.len(),
        b.len()
    );
    particle_count(what, a.len(), dim)
}

/// Number of valid particles under a mask of `n` particles (all when there is none).
pub(crate) fn valid_count(
    what: &str,
    mask: Option<&[bool]>,
    n: usize,
) -> Result<usize, MetricsError> {
    let valid = match mask {
        None => n,
        Some(m) => {
            ensure!(
                m.len() == n,
                "{what}: mask has {} entries for {n} particles",
                m.len()
            );
            m.iter().filter(|&&v| v).count()
        }
    };
    ensure!(
        valid > 0,
        "{what}: no valid particle ({n} particles, all masked out)"
    );
    Ok(valid)
}

pub(crate) fn is_valid(mask: Option<&[bool]>, i: usize) -> bool {
    mask.is_none_or(|m| m[i])
}

/// The positions of the valid particles of a frame `[N, dim]`, in order, as a flat
/// `[N_v, dim]` vector. Errors on a frame that is not whole positions or a mask of another
/// length.
pub fn masked_positions(
    frame: &[f32],
    dim: usize,
    mask: Option<&[bool]>,
) -> Result<Vec<f32>, MetricsError> {
    let n = particle_count("masked_positions", frame.len(), dim)?;
    match mask {
        None => Ok(frame.to_vec()),
        Some(m) => {
            ensure!(
                m.len() == n,
                "masked_positions: mask has {} entries for {n} particles",
                m.len()
            );
            Ok(frame
                .chunks_exact(dim)
                .zip(m)
                .filter(|&(_, &v)| v)
                .flat_map(|(p, _)| p.iter().copied())
                .collect())
        }
    }
}

// ---------------------------------------------------------------------------------------
// Position MSE and kinetic energy
// ---------------------------------------------------------------------------------------

/// Position MSE of one frame: `1/(N_v dim) Σ_{i valid} Σ_a d_ia²`, `d_i` the minimum-image
/// displacement of `pred` from `target` (both `[N, dim]` with `dim = bx.dim()`). A mean over
/// particles and axes, as LagrangeBench's `mse`. Non-finite predictions give a non-finite MSE.
pub fn position_mse(
    pred: &[f32],
    target: &[f32],
    bx: &PeriodicBox,
    mask: Option<&[bool]>,
) -> Result<f64, MetricsError> {
    let dim = bx.dim();
    let n = paired_count("position_mse", pred, target, dim)?;
    let valid = valid_count("position_mse", mask, n)?;
    let sum: f64 = (0..n)
        .filter(|&i| is_valid(mask, i))
        .map(|i| sq_dist(bx, pred, target, i))
        .sum();
    Ok(sum / (valid * dim) as f64)
}

/// Kinetic energy `½ Σ_{i valid} m_i |v_i|²` of the finite-difference velocities
/// `v_i = d(next_i, prev_i) / frame_dt` (minimum image), `m_i = 1` without `masses`.
/// `prev` and `next` are consecutive frames `[N, dim]`; `frame_dt` is the time between them.
/// LagrangeBench's `e_kin` is this with `masses = 2 dx^dim` ([`lagrangebench_ekin_mass`]).
pub fn kinetic_energy(
    prev: &[f32],
    next: &[f32],
    frame_dt: f64,
    bx: &PeriodicBox,
    mask: Option<&[bool]>,
    masses: Option<&[f64]>,
) -> Result<f64, MetricsError> {
    let dim = bx.dim();
    let n = paired_count("kinetic_energy", prev, next, dim)?;
    valid_count("kinetic_energy", mask, n)?;
    ensure!(
        frame_dt.is_finite() && frame_dt > 0.0,
        "kinetic_energy: frame dt {frame_dt} is not > 0"
    );
    if let Some(m) = masses {
        ensure!(
            m.len() == n,
            "kinetic_energy: {} masses for {n} particles",
            m.len()
        );
    }
    let sum: f64 = (0..n)
        .filter(|&i| is_valid(mask, i))
        .map(|i| masses.map_or(1.0, |m| m[i]) * sq_dist(bx, next, prev, i))
        .sum();
    Ok(0.5 * sum / (frame_dt * frame_dt))
}

/// The particle mass that makes [`kinetic_energy`] equal LagrangeBench's `e_kin`
/// (`dx^dim Σ_i |v_i|²`: unit density, no ½): `2 dx^dim`.
pub fn lagrangebench_ekin_mass(dx: f64, dim: usize) -> f64 {
    2.0 * (0..dim).map(|_| dx).product::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sinkhorn::{SinkhornOptions, sinkhorn_divergence};
    use crate::testing::*;

    #[test]
    fn uniform_shift_mse_is_mean_squared_component() {
        // Dyadic positions and shift: every f32 value and difference is exact.
        let bx = open_box(2);
        let x: Vec<f32> = (0..32).map(|k| k as f32 / 64.0).collect();
        let d = [1.0f32 / 32.0, -3.0 / 64.0];
        let y: Vec<f32> = x.iter().enumerate().map(|(k, &p)| p + d[k % 2]).collect();
        let expected = (f64::from(d[0]).powi(2) + f64::from(d[1]).powi(2)) / 2.0;
        assert_eq!(expected, 13.0 / 8192.0);
        assert_eq!(position_mse(&y, &x, &bx, None).expect("mse"), expected);
    }

    #[test]
    fn minimum_image_in_periodic_box() {
        let a = [0.01f32, 0.5];
        let b = [0.99f32, 0.5];
        let periodic = unit_periodic(2);
        let mse = position_mse(&a, &b, &periodic, None).expect("mse");
        assert!((mse - 0.02f64.powi(2) / 2.0).abs() < 1e-9, "{mse}");
        let open = open_box(2);
        let mse = position_mse(&a, &b, &open, None).expect("mse");
        assert!((mse - 0.98f64.powi(2) / 2.0).abs() < 1e-7, "{mse}");
        // Only the periodic axis wraps.
        let mixed = PeriodicBox::new(
            [0.0, 0.0].to_vec(),
            [1.0, 1.0].to_vec(),
            [false, true].to_vec(),
        )
        .expect("box");
        let mse = position_mse(&[0.5, 0.01], &[0.5, 0.99], &mixed, None).expect("mse");
        assert!((mse - 0.02f64.powi(2) / 2.0).abs() < 1e-9, "{mse}");
    }

    #[test]
    fn kinetic_energy_of_uniform_motion() {
        // Dyadic positions, velocity and dt; particles crossing the periodic boundary.
        let bx = unit_periodic(2);
        let u = [0.25f64, -0.5];
        let dt = 0.125;
        let x0: Vec<f32> = (0..16).map(|k| (k as f32 + 0.5) / 16.0).collect();
        let x1: Vec<f32> = x0
            .iter()
            .enumerate()
            .map(|(k, &p)| (f64::from(p) + u[k % 2] * dt).rem_euclid(1.0) as f32)
            .collect();
        let u2 = u[0] * u[0] + u[1] * u[1];
        let e = kinetic_energy(&x0, &x1, dt, &bx, None, None).expect("ekin");
        assert!((e - 0.5 * 8.0 * u2).abs() < 1e-12, "{e}");
        let masses = [3.0; 8];
        let e = kinetic_energy(&x0, &x1, dt, &bx, None, Some(&masses)).expect("ekin");
        assert!((e - 0.5 * 8.0 * 3.0 * u2).abs() < 1e-12, "{e}");
        assert_eq!(lagrangebench_ekin_mass(0.5, 2), 0.5);
    }

    #[test]
    fn masks_exclude_padding() {
        let bx = unit_periodic(2);
        let x = random_points(12, 2, 11);
        let y = random_points(12, 2, 12);
        let mut xp = x.clone();
        let mut yp = y.clone();
        xp.extend([f32::NAN, 7.0, 0.3, 0.3]);
        yp.extend([0.0, f32::INFINITY, 0.9, 0.9]);
        let mask: Vec<bool> = (0..14).map(|i| i < 12).collect();
        let mse = position_mse(&x, &y, &bx, None).expect("mse");
        assert_eq!(position_mse(&xp, &yp, &bx, Some(&mask)).expect("mse"), mse);
        let e = kinetic_energy(&x, &y, 0.1, &bx, None, None).expect("ekin");
        assert_eq!(
            kinetic_energy(&xp, &yp, 0.1, &bx, Some(&mask), None).expect("ekin"),
            e
        );
        let opts = SinkhornOptions::default();
        let s = sinkhorn_divergence(&x, &y, &bx, &opts).expect("sinkhorn");
        let xm = masked_positions(&xp, 2, Some(&mask)).expect("mask");
        let ym = masked_positions(&yp, 2, Some(&mask)).expect("mask");
        assert_eq!(
            sinkhorn_divergence(&xm, &ym, &bx, &opts).expect("sinkhorn"),
            s
        );
        assert!(sinkhorn_divergence(&xp, &yp, &bx, &opts).is_err());
    }
}
