//! All metrics over a rollout, at LagrangeBench's frames (see the crate documentation).

use mrflow_graphs::PeriodicBox;
use serde::{Deserialize, Serialize};

use crate::error::{MetricsError, ensure};
use crate::position::{kinetic_energy, masked_positions, position_mse, valid_count};
use crate::sinkhorn::{SinkhornOptions, sinkhorn_divergence};
use crate::{LAGRANGEBENCH_INFER_METRICS_STRIDE, MSE_HORIZON_LONG, MSE_HORIZON_SHORT};

// ---------------------------------------------------------------------------------------
// Rollouts
// ---------------------------------------------------------------------------------------

/// Settings of [`rollout_metrics`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RolloutMetricsConfig {
    /// Time between two frames (LagrangeBench: `dt · write_every`).
    pub frame_dt: f64,
    /// Kinetic energy and Sinkhorn at frames `0, s, 2s, … < T − 1`.
    pub stride: usize,
    /// Sinkhorn options, `None` to skip it (it is by far the most expensive metric).
    pub sinkhorn: Option<SinkhornOptions>,
}

impl RolloutMetricsConfig {
    /// LagrangeBench's inference setting: stride [`LAGRANGEBENCH_INFER_METRICS_STRIDE`] and
    /// the default Sinkhorn options.
    pub fn lagrangebench(frame_dt: f64) -> Self {
        Self {
            frame_dt,
            stride: LAGRANGEBENCH_INFER_METRICS_STRIDE,
            sinkhorn: Some(SinkhornOptions::default()),
        }
    }
}

/// Metrics of one predicted rollout against the true one (module docs for the definitions).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RolloutMetrics {
    /// Frames `T`.
    pub steps: usize,
    /// Valid particles `N_v`.
    pub particles: usize,
    /// Position MSE of every frame.
    pub mse_per_step: Vec<f64>,
    /// Mean of the first [`MSE_HORIZON_SHORT`] frames' MSE (`None` when the rollout is shorter).
    pub mse5: Option<f64>,
    /// Mean of the first [`MSE_HORIZON_LONG`] frames' MSE (`None` when the rollout is shorter).
    pub mse20: Option<f64>,
    /// Mean MSE over all frames.
    pub mse_all: f64,
    /// Frames at which kinetic energy and Sinkhorn were evaluated.
    pub metric_steps: Vec<usize>,
    /// Kinetic energy of the predicted rollout at `metric_steps`.
    pub ekin_pred: Vec<f64>,
    /// Kinetic energy of the true rollout at `metric_steps`.
    pub ekin_true: Vec<f64>,
    /// Mean of `(E_pred − E_true)²` over `metric_steps` (`None` for a one-frame rollout).
    pub ekin_mse: Option<f64>,
    /// Sinkhorn divergence at `metric_steps` (empty when skipped; NaN for a frame with
    /// non-finite predictions).
    pub sinkhorn_per_step: Vec<f64>,
    /// Mean of `sinkhorn_per_step`.
    pub sinkhorn_mean: Option<f64>,
    /// `ε` of each Sinkhorn evaluation.
    pub sinkhorn_epsilon: Vec<f64>,
    /// Iterations of the three solves of each Sinkhorn evaluation.
    pub sinkhorn_iterations: Vec<[usize; 3]>,
    /// Whether every Sinkhorn solve reached its tolerance.
    pub sinkhorn_converged: bool,
}

/// Mean of the first `k` (or all, when fewer) per-step errors; NaN for none.
pub fn horizon(mse: &[f64], k: usize) -> f64 {
    let h = &mse[..k.min(mse.len())];
    if h.is_empty() {
        f64::NAN
    } else {
        h.iter().sum::<f64>() / h.len() as f64
    }
}

fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

/// A predicted and a true rollout, frame by frame.
struct Pair<'a> {
    pred: &'a [f32],
    target: &'a [f32],
    frame: usize,
    bx: &'a PeriodicBox,
    mask: Option<&'a [bool]>,
}

impl Pair<'_> {
    fn pred(&self, t: usize) -> &[f32] {
        &self.pred[t * self.frame..(t + 1) * self.frame]
    }

    fn target(&self, t: usize) -> &[f32] {
        &self.target[t * self.frame..(t + 1) * self.frame]
    }

    /// Kinetic energies of the predicted and the true frames `k` (velocities from `k` to
    /// `k + 1`), and the mean squared difference.
    fn kinetic(
        &self,
        steps: &[usize],
        frame_dt: f64,
        masses: Option<&[f64]>,
    ) -> Result<Kinetic, MetricsError> {
        let frame = self.frame;
        let ekin = |all: &[f32], k: usize| {
            let f = |t: usize| &all[t * frame..(t + 1) * frame];
            kinetic_energy(f(k), f(k + 1), frame_dt, self.bx, self.mask, masses)
        };
        let pred = steps
            .iter()
            .map(|&k| ekin(self.pred, k))
            .collect::<Result<Vec<_>, _>>()?;
        let truth = steps
            .iter()
            .map(|&k| ekin(self.target, k))
            .collect::<Result<Vec<_>, _>>()?;
        let sq_err: Vec<f64> = pred
            .iter()
            .zip(&truth)
            .map(|(p, t)| (p - t) * (p - t))
            .collect();
        Ok(Kinetic {
            mse: mean(&sq_err),
            pred,
            truth,
        })
    }

    /// The Sinkhorn divergence at frames `steps` (NaN where the prediction is not finite):
    /// divergences, epsilons, iterations, and whether every solve converged.
    fn sinkhorn(
        &self,
        steps: &[usize],
        options: &SinkhornOptions,
    ) -> Result<Sinkhorns, MetricsError> {
        let dim = self.bx.dim();
        let mut out = Sinkhorns {
            converged: true,
            ..Default::default()
        };
        for &k in steps {
            let x = masked_positions(self.pred(k), dim, self.mask)?;
            let y = masked_positions(self.target(k), dim, self.mask)?;
            if x.iter().any(|p| !p.is_finite()) {
                out.divergence.push(f64::NAN);
                out.epsilon.push(f64::NAN);
                out.iterations.push([0; 3]);
                out.converged = false;
                continue;
            }
            let s = sinkhorn_divergence(&x, &y, self.bx, options)?;
            out.divergence.push(s.divergence);
            out.epsilon.push(s.epsilon);
            out.iterations.push(s.iterations);
            out.converged &= s.converged;
        }
        Ok(out)
    }
}

/// Kinetic energies of several predicted and true frames, and their mean squared error.
struct Kinetic {
    pred: Vec<f64>,
    truth: Vec<f64>,
    mse: Option<f64>,
}

/// Sinkhorn divergences of several frames.
#[derive(Default)]
struct Sinkhorns {
    divergence: Vec<f64>,
    epsilon: Vec<f64>,
    iterations: Vec<[usize; 3]>,
    converged: bool,
}

/// The inputs of [`rollout_metrics`] fit together; the number of valid particles.
fn check(
    pred: &[f32],
    target: &[f32],
    n_particles: usize,
    dim: usize,
    mask: Option<&[bool]>,
    masses: Option<&[f64]>,
    config: &RolloutMetricsConfig,
) -> Result<usize, MetricsError> {
    let frame = n_particles * dim;
    ensure!(
        pred.len() == target.len(),
        "rollout_metrics: predicted rollout has {} values, true rollout {}",
        pred.len(),
        target.len()
    );
    ensure!(
        frame > 0 && !pred.is_empty() && pred.len().is_multiple_of(frame),
        "rollout_metrics: {} values are not whole frames of {n_particles} particles in {dim} D",
        pred.len()
    );
    ensure!(config.stride > 0, "rollout_metrics: stride is 0");
    let particles = valid_count("rollout_metrics", mask, n_particles)?;
    if let Some(m) = masses {
        ensure!(
            m.len() == n_particles,
            "rollout_metrics: {} masses for {n_particles} particles",
            m.len()
        );
    }
    if let Some(s) = &config.sinkhorn {
        s.check()?;
    }
    Ok(particles)
}

/// All metrics of a predicted rollout `pred` against the true `target`, both `[T, N, dim]`
/// flat (`dim = bx.dim()`, `N = n_particles`), frame 0 the first predicted frame. `mask`
/// (length `N`) excludes padding, `masses` (length `N`) enter the kinetic energy (unit
/// without).
///
/// # Errors
/// Inconsistent lengths or settings.
pub fn rollout_metrics(
    pred: &[f32],
    target: &[f32],
    n_particles: usize,
    bx: &PeriodicBox,
    mask: Option<&[bool]>,
    masses: Option<&[f64]>,
    config: &RolloutMetricsConfig,
) -> Result<RolloutMetrics, MetricsError> {
    let dim = bx.dim();
    let particles = check(pred, target, n_particles, dim, mask, masses, config)?;
    let pair = Pair {
        pred,
        target,
        frame: n_particles * dim,
        bx,
        mask,
    };
    let steps = pred.len() / pair.frame;
    let mse_per_step = (0..steps)
        .map(|t| position_mse(pair.pred(t), pair.target(t), bx, mask))
        .collect::<Result<Vec<_>, MetricsError>>()?;
    let horizon = |n: usize| (steps >= n).then(|| mse_per_step[..n].iter().sum::<f64>() / n as f64);
    let (mse5, mse20) = (horizon(MSE_HORIZON_SHORT), horizon(MSE_HORIZON_LONG));
    let mse_all = mse_per_step.iter().sum::<f64>() / steps as f64;
    let metric_steps: Vec<usize> = (0..steps - 1).step_by(config.stride).collect();
    let ekin = pair.kinetic(&metric_steps, config.frame_dt, masses)?;
    let sinkhorn = match &config.sinkhorn {
        Some(options) => pair.sinkhorn(&metric_steps, options)?,
        None => Sinkhorns {
            converged: true,
            ..Default::default()
        },
    };
    Ok(RolloutMetrics {
        steps,
        particles,
        mse_per_step,
        mse5,
        mse20,
        mse_all,
        metric_steps,
        ekin_pred: ekin.pred,
        ekin_true: ekin.truth,
        ekin_mse: ekin.mse,
        sinkhorn_mean: mean(&sinkhorn.divergence),
        sinkhorn_per_step: sinkhorn.divergence,
        sinkhorn_epsilon: sinkhorn.epsilon,
        sinkhorn_iterations: sinkhorn.iterations,
        sinkhorn_converged: sinkhorn.converged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sinkhorn::Epsilon;
    use crate::testing::*;

    #[test]
    fn rollout_metrics_follow_the_definitions() {
        let (steps, n, dim) = (25, 10, 2);
        let bx = unit_periodic(dim);
        let base = random_points(n, dim, 13);
        let vel = [0.01f32, 0.02];
        // True: uniform motion; predicted: the same plus a drift growing by `e` per frame.
        let e = 1e-3f32;
        let mut target = Vec::new();
        let mut pred = Vec::new();
        for t in 0..steps {
            for (k, &p) in base.iter().enumerate() {
                target.push(p + vel[k % 2] * t as f32);
                pred.push(p + vel[k % 2] * t as f32 + e * t as f32);
            }
        }
        let config = RolloutMetricsConfig {
            frame_dt: 0.5,
            stride: 10,
            sinkhorn: Some(SinkhornOptions::default()),
        };
        let m = rollout_metrics(&pred, &target, n, &bx, None, None, &config).expect("metrics");
        assert_eq!(m.steps, steps);
        assert_eq!(m.particles, n);
        for (t, &v) in m.mse_per_step.iter().enumerate() {
            let want = f64::from(e * t as f32).powi(2);
            assert!(
                (v - want).abs() <= 1e-9 + 1e-3 * want,
                "frame {t}: {v} vs {want}"
            );
        }
        let h = |k: usize| m.mse_per_step[..k].iter().sum::<f64>() / k as f64;
        assert_eq!(m.mse5, Some(h(5)));
        assert_eq!(m.mse20, Some(h(20)));
        assert!((m.mse_all - h(steps)).abs() < 1e-15);
        assert_eq!(m.metric_steps, vec![0, 10, 20]);
        let v_true = f64::from(vel[0]).powi(2) + f64::from(vel[1]).powi(2);
        for &et in &m.ekin_true {
            assert!(
                (et - 0.5 * n as f64 * v_true / 0.25).abs() < 1e-4 * et,
                "{et}"
            );
        }
        let ekin_mse = m.ekin_mse.expect("ekin");
        let want = m
            .ekin_pred
            .iter()
            .zip(&m.ekin_true)
            .map(|(p, t)| (p - t).powi(2))
            .sum::<f64>()
            / 3.0;
        assert!((ekin_mse - want).abs() <= 1e-12 * want);
        assert_eq!(m.sinkhorn_per_step.len(), 3);
        assert!(m.sinkhorn_per_step[0].abs() < 1e-12);
        assert!(
            m.sinkhorn_per_step[2] > m.sinkhorn_per_step[1],
            "{:?}",
            m.sinkhorn_per_step
        );
        assert!(m.sinkhorn_converged);
        let json = serde_json::to_string(&m).expect("json");
        assert!(json.contains("\"mse20\""));
        // A short rollout has no MSE20.
        let short = rollout_metrics(
            &pred[..4 * n * dim],
            &target[..4 * n * dim],
            n,
            &bx,
            None,
            None,
            &config,
        )
        .expect("metrics");
        assert_eq!((short.mse5, short.mse20), (None, None));
    }

    #[test]
    fn inconsistent_inputs_are_errors() {
        let bx = unit_periodic(2);
        let err = position_mse(&[0.0; 6], &[0.0; 4], &bx, None).expect_err("mismatch");
        assert!(err.to_string().contains("6 and 4"), "{err}");
        let err = position_mse(&[0.0; 5], &[0.0; 5], &bx, None).expect_err("odd");
        assert!(err.to_string().contains('5'), "{err}");
        let err = position_mse(&[0.0; 4], &[0.0; 4], &bx, Some(&[true])).expect_err("mask");
        assert!(err.to_string().contains("1 entries for 2"), "{err}");
        assert!(position_mse(&[0.0; 4], &[0.0; 4], &bx, Some(&[false, false])).is_err());
        assert!(PeriodicBox::new([0.0].to_vec(), [1.0, 1.0].to_vec(), [true].to_vec()).is_err());
        assert!(PeriodicBox::new([1.0].to_vec(), [1.0].to_vec(), [true].to_vec()).is_err());
        assert!(kinetic_energy(&[0.0; 4], &[0.0; 4], 0.0, &bx, None, None).is_err());
        let config = RolloutMetricsConfig::lagrangebench(0.1);
        let err = rollout_metrics(&[0.0; 12], &[0.0; 12], 4, &bx, None, None, &config)
            .expect_err("frames");
        assert!(err.to_string().contains("12 values"), "{err}");
        let bad = SinkhornOptions {
            epsilon: Epsilon::Absolute(-1.0),
            ..SinkhornOptions::default()
        };
        assert!(sinkhorn_divergence(&[0.0; 4], &[0.0; 4], &bx, &bad).is_err());
        // Coincident points: zero mean cost, everything 0.
        let s = sinkhorn_divergence(&[0.5; 4], &[0.5; 4], &bx, &SinkhornOptions::default())
            .expect("zero");
        assert_eq!(s.divergence, 0.0);
    }
}
