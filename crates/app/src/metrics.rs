//! Rollout metrics of LagrangeBench (Toshev et al. 2023, *LagrangeBench: A Lagrangian Fluid
//! Mechanics Benchmarking Suite*, NeurIPS Datasets and Benchmarks), computed on the host:
//! `f32` positions in, `f64` accumulation, no tensors.
//!
//! The definitions follow LagrangeBench's `MetricsComputer`
//! (`lagrangebench/evaluate/metrics.py`), which produced the published numbers quoted in
//! `shared/REFERENCE.md` section 4. A rollout is `[T, N, dim]`, row-major, and its frame 0 is
//! the first *predicted* frame (the input window is not part of it), as in LagrangeBench.
//! All displacements are minimum-image displacements in the box ([`PeriodicBox`](mrflow_graphs::PeriodicBox)), which is
//! what LagrangeBench's `dist_fn` (jax-md `space.periodic`) computes. Masked-out particles
//! (padding, empty slots) take no part in any metric; `N_v` below is the number of valid ones.
//!
//! * **Position MSE** of frame `t`: `mse_t = 1/(N_v dim) Σ_i Σ_a d_ia²`, `d_i` the displacement
//!   of the predicted from the true position of particle `i` (LagrangeBench:
//!   `(dist_fn(pred, target)**2).mean()`, a mean over particles *and* axes). Horizon averages
//!   `mse_n = 1/n Σ_{t<n} mse_t` (`MSE5`, `MSE20`: LagrangeBench averages `mse[:n]`), and
//!   `mse_all` over the whole rollout (LagrangeBench's `loss`).
//! * **Kinetic energy** of frame `k`: `E_k = ½ Σ_i m_i |v_i|²` with the finite-difference
//!   velocity `v_i = d(x_i^{k+1}, x_i^k) / Δt`, `Δt` the time between two frames
//!   (`dt · write_every` of LagrangeBench's metadata) and `m_i = 1` unless masses are given.
//!   LagrangeBench's `e_kin` is `dx^dim Σ_i |v_i|²` (unit density, and no ½), which is this
//!   definition with `m_i = 2 dx^dim` ([`lagrangebench_ekin_mass`](crate::metrics::lagrangebench_ekin_mass)). **Ekin MSE** is the mean
//!   over the evaluated frames of `(E_pred − E_true)²`.
//! * **Sinkhorn divergence** (entropic optimal transport, Cuturi 2013, *Sinkhorn Distances*,
//!   NeurIPS; debiased as in Feydy et al. 2019, *Interpolating between Optimal Transport and
//!   MMD using Sinkhorn Divergences*, AISTATS) between the predicted and the true particle sets
//!   of one frame, uniform weights `a_i = 1/N`, `b_j = 1/M`, squared minimum-image cost
//!   `C_ij = |d(x_i, y_j)|²`:
//!   `S_ε(x, y) = OT_ε(x, y) − ½ OT_ε(x, x) − ½ OT_ε(y, y)` with
//!   `OT_ε(x, y) = min_{P ∈ Π(a, b)} ⟨P, C⟩ + ε KL(P ‖ a⊗b)`. This is what LagrangeBench
//!   reports: ott-jax's `sinkhorn_divergence(...).divergence` on the three cost matrices, with
//!   ott-jax's default `ε = 0.05 · mean(C_xy)` shared by the three terms (`share_epsilon`),
//!   threshold `1e-4` on the marginal error. The debiased value is the natural choice: it is 0
//!   for identical sets (exactly 0 here, the three solves being bit-identical then), it is
//!   non-negative and definite (Feydy et al. 2019, Theorem 1), and it removes the entropic bias
//!   `OT_ε(x, x) > 0`, which at the default `ε` is orders of magnitude larger than the errors
//!   being measured (LagrangeBench's GNS on RPF-2D: `2.5e-7`). The transport cost `⟨P, C⟩`
//!   of the `x`–`y` plan is reported alongside ([`SinkhornDivergence::transport_cost`](crate::metrics::SinkhornDivergence::transport_cost)); it
//!   tends to the exact optimal-assignment cost as `ε → 0`.
//!
//! The Sinkhorn solver works in the log domain (scaled potentials `u = f/ε`, `v = g/ε`):
//! `u_i = ln M − LSE_j(v_j − C_ij/ε)`, `v_j = ln N − LSE_i(u_i − C_ij/ε)`, each log-sum-exp
//! shifted by its maximum, so nothing overflows at any `ε`; the plan is
//! `P_ij = exp(u_i + v_j − C_ij/ε) / (N M)`. It stops when the L1 error of the plan's column
//! marginals before a `v` update (`Σ_j |b_j e^{v_j − v_j'} − b_j|`, free from the update) is at
//! most the tolerance, as ott-jax does; the returned plan then has exact column marginals.
//! `OT_ε` is the dual value `ε(⟨u, a⟩ + ⟨v, b⟩)`. Costs are evaluated on the fly per row into
//! an `f32` buffer (no `N × M` matrix: 3D datasets have 8,000+ particles), bit-for-bit
//! symmetric; the exponents `v_j − C_ij/ε − max` are formed in `f64` (potentials of size
//! `C/ε` keep their precision at any `ε`) and only then rounded to `f32` for a vectorisable
//! polynomial `exp` (Cephes `expf`), summed in `f32` lanes flushed to `f64` every 16 terms per
//! lane. Rows run in parallel with rayon, each row in a fixed order, so results do not depend
//! on the thread count. The `f32` exponentials put a floor of about `1e-8` under the reachable
//! marginal error. At LagrangeBench's setting (RPF-2D, 3,200 particles, `ε = 0.05 mean(C)`,
//! tolerance `1e-4`) each solve converges in 3 iterations; small `ε` (comparable to the gaps
//! between assignment costs) puts plain Sinkhorn in its slow, auction-like regime
//! (`O(ΔC/ε)` iterations), and [`SinkhornDivergence::converged`](crate::metrics::SinkhornDivergence::converged) says whether it got there.
//!
//! [`rollout_metrics`](crate::metrics::rollout_metrics) evaluates all of it on a predicted and a true trajectory. Kinetic
//! energy and Sinkhorn are evaluated at frames `k = 0, s, 2s, … < T − 1` (`s` the stride),
//! as LagrangeBench does (`rollout[0:-1:s]`, velocities from `rollout[1::s] − rollout[0:-1:s]`).

use anyhow::{Result, bail, ensure};
use mrflow_graphs::PeriodicBox;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Short horizon of the position MSE (LagrangeBench's `MSE5`).
pub const MSE_HORIZON_SHORT: usize = 5;
/// Long horizon of the position MSE (LagrangeBench's `MSE20`: its published tables use
/// 20-step rollouts, `eval.n_rollout_steps: 20` in `lagrangebench/defaults.yaml`).
pub const MSE_HORIZON_LONG: usize = 20;
/// ott-jax's default entropic regularisation of a cost-matrix `Geometry`, relative to the mean
/// cost: `ε = 0.05 · mean(C)` (ott-jax `Geometry._epsilon`: `5e-2` times `mean_cost_matrix`
/// when neither `epsilon` nor `relative_epsilon` is given). LagrangeBench passes neither.
pub const OTT_DEFAULT_RELATIVE_EPSILON: f64 = 0.05;
/// Marginal-error threshold LagrangeBench gives ott-jax's Sinkhorn
/// (`sinkhorn_kwargs={"threshold": 1e-4}` in `lagrangebench/evaluate/metrics.py`).
pub const LAGRANGEBENCH_SINKHORN_THRESHOLD: f64 = 1e-4;
/// ott-jax's default iteration cap of `Sinkhorn` (`max_iterations=2000`).
pub const OTT_DEFAULT_MAX_ITERATIONS: usize = 2000;
/// Stride of the kinetic-energy and Sinkhorn metrics at inference
/// (`eval.infer.metrics_stride: 1` in `lagrangebench/defaults.yaml`).
pub const LAGRANGEBENCH_INFER_METRICS_STRIDE: usize = 1;
/// Stride of the kinetic-energy and Sinkhorn metrics during training-time validation
/// (`eval.train.metrics_stride: 10` in `lagrangebench/defaults.yaml`).
pub const LAGRANGEBENCH_TRAIN_METRICS_STRIDE: usize = 10;

// ---------------------------------------------------------------------------------------
// Box and minimum image
// ---------------------------------------------------------------------------------------

/// Squared minimum-image distance between particle `i` of `a` and of `b` (`[N, dim]`
/// frames), in f64: the box's own [`PeriodicBox::distance_squared`].
fn sq_dist(bx: &PeriodicBox, a: &[f32], b: &[f32], i: usize) -> f64 {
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
fn particle_count(what: &str, len: usize, dim: usize) -> Result<usize> {
    ensure!(
        dim > 0 && len.is_multiple_of(dim),
        "{what}: {len} values are not a whole number of {dim}-dimensional positions"
    );
    Ok(len / dim)
}

/// Particles of two frames that must match, checked.
fn paired_count(what: &str, a: &[f32], b: &[f32], dim: usize) -> Result<usize> {
    ensure!(
        a.len() == b.len(),
        "{what}: the two frames have {} and {} values (dim {dim})",
        a.len(),
        b.len()
    );
    particle_count(what, a.len(), dim)
}

/// Number of valid particles under a mask of `n` particles (all when there is none).
fn valid_count(what: &str, mask: Option<&[bool]>, n: usize) -> Result<usize> {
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

fn is_valid(mask: Option<&[bool]>, i: usize) -> bool {
    mask.is_none_or(|m| m[i])
}

/// The positions of the valid particles of a frame `[N, dim]`, in order, as a flat
/// `[N_v, dim]` vector. Errors on a frame that is not whole positions or a mask of another
/// length.
pub fn masked_positions(frame: &[f32], dim: usize, mask: Option<&[bool]>) -> Result<Vec<f32>> {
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
) -> Result<f64> {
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
) -> Result<f64> {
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

// ---------------------------------------------------------------------------------------
// Sinkhorn
// ---------------------------------------------------------------------------------------

/// The entropic regularisation `ε` of the Sinkhorn metrics.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Epsilon {
    /// `ε` in units of the cost (length²).
    Absolute(f64),
    /// `ε = r · mean(C_xy)`, the mean over all pairs of the cross cost (ott-jax's default rule,
    /// with `r` = [`OTT_DEFAULT_RELATIVE_EPSILON`]); shared by the three terms of the
    /// divergence.
    RelativeToMeanCost(f64),
}

/// Options of the Sinkhorn solver. The default is LagrangeBench's setting.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SinkhornOptions {
    /// Entropic regularisation.
    pub epsilon: Epsilon,
    /// Stop when the L1 error of the plan's column marginals is at most this (reachable down
    /// to about `1e-8`; LagrangeBench: [`LAGRANGEBENCH_SINKHORN_THRESHOLD`]).
    pub tolerance: f64,
    /// Iteration cap (one iteration = one row and one column update).
    pub max_iterations: usize,
}

impl Default for SinkhornOptions {
    fn default() -> Self {
        Self {
            epsilon: Epsilon::RelativeToMeanCost(OTT_DEFAULT_RELATIVE_EPSILON),
            tolerance: LAGRANGEBENCH_SINKHORN_THRESHOLD,
            max_iterations: OTT_DEFAULT_MAX_ITERATIONS,
        }
    }
}

impl SinkhornOptions {
    fn check(&self) -> Result<()> {
        let value = match self.epsilon {
            Epsilon::Absolute(e) | Epsilon::RelativeToMeanCost(e) => e,
        };
        ensure!(
            value.is_finite() && value > 0.0,
            "sinkhorn: epsilon {value} is not > 0"
        );
        ensure!(
            self.tolerance.is_finite() && self.tolerance > 0.0,
            "sinkhorn: tolerance {} is not > 0",
            self.tolerance
        );
        ensure!(self.max_iterations > 0, "sinkhorn: max_iterations is 0");
        Ok(())
    }

    /// `ε` for a cross mean cost `mean`; `None` when the relative rule meets a zero mean cost
    /// (all points coincide: every cost and every transport value is 0).
    fn resolve(&self, mean: f64) -> Result<Option<f64>> {
        let eps = match self.epsilon {
            Epsilon::Absolute(e) => e,
            Epsilon::RelativeToMeanCost(_) if mean == 0.0 => return Ok(None),
            Epsilon::RelativeToMeanCost(r) => r * mean,
        };
        ensure!(
            eps.is_finite() && eps > 0.0 && (1.0 / eps).is_finite(),
            "sinkhorn: epsilon {eps} (mean cost {mean}) is out of range"
        );
        Ok(Some(eps))
    }
}

/// The Sinkhorn divergence of two particle sets, with the parts it is made of.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SinkhornDivergence {
    /// `S_ε = OT_ε(x, y) − ½ OT_ε(x, x) − ½ OT_ε(y, y)`, the reported metric (not clipped: it
    /// may be a rounding error below 0).
    pub divergence: f64,
    /// The transport cost `⟨P, C⟩` of the `x`–`y` plan.
    pub transport_cost: f64,
    /// `OT_ε(x, y)`, `OT_ε(x, x)`, `OT_ε(y, y)` (regularised objectives, dual values).
    pub regularised: [f64; 3],
    /// `ε` used by all three terms.
    pub epsilon: f64,
    /// Mean cross cost `mean(C_xy)`.
    pub mean_cost: f64,
    /// Iterations of the three solves.
    pub iterations: [usize; 3],
    /// Final L1 marginal errors of the three solves.
    pub marginal_error: [f64; 3],
    /// Whether all three solves reached the tolerance.
    pub converged: bool,
}

/// One entropic transport plan between two particle sets, summarised.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SinkhornTransport {
    /// Transport cost `⟨P, C⟩`.
    pub cost: f64,
    /// Regularised objective `OT_ε = ⟨P, C⟩ + ε KL(P ‖ a⊗b)` (dual value).
    pub regularised: f64,
    /// `ε` used.
    pub epsilon: f64,
    /// Mean cost `mean(C)`.
    pub mean_cost: f64,
    /// Iterations run.
    pub iterations: usize,
    /// Final L1 error of the column marginals (measured before the last column update).
    pub marginal_error: f64,
    /// Whether the tolerance was reached.
    pub converged: bool,
    /// Row sums of `P` (each `≈ 1/N`).
    pub row_marginals: Vec<f64>,
    /// Column sums of `P` (each `1/M` up to rounding: the last update is a column update).
    pub column_marginals: Vec<f64>,
}

/// Entropic optimal transport between the point sets `x` `[N, dim]` and `y` `[M, dim]`
/// (uniform weights, squared minimum-image cost), with its plan's cost and marginals.
/// Errors on inconsistent or non-finite input.
pub fn sinkhorn_transport(
    x: &[f32],
    y: &[f32],
    bx: &PeriodicBox,
    options: &SinkhornOptions,
) -> Result<SinkhornTransport> {
    options.check()?;
    let geo = Geometry::new(bx);
    let xc = Cloud::new("sinkhorn x", x, bx)?;
    let yc = Cloud::new("sinkhorn y", y, bx)?;
    let mean = geo.mean_cost(&xc, &yc);
    let Some(eps) = options.resolve(mean)? else {
        return Ok(SinkhornTransport {
            cost: 0.0,
            regularised: 0.0,
            epsilon: 0.0,
            mean_cost: mean,
            iterations: 0,
            marginal_error: 0.0,
            converged: true,
            row_marginals: vec![1.0 / xc.len as f64; xc.len],
            column_marginals: vec![1.0 / yc.len as f64; yc.len],
        });
    };
    let s = geo.solve(&xc, &yc, eps, options);
    let (cost, row_marginals) = geo.plan_rows(&xc, &yc, &s.u, &s.v, eps);
    let (_, column_marginals) = geo.plan_rows(&yc, &xc, &s.v, &s.u, eps);
    Ok(SinkhornTransport {
        cost,
        regularised: s.regularised(eps),
        epsilon: eps,
        mean_cost: mean,
        iterations: s.iterations,
        marginal_error: s.marginal_error,
        converged: s.converged,
        row_marginals,
        column_marginals,
    })
}

/// The Sinkhorn divergence `S_ε(x, y)` between the point sets `x` `[N, dim]` and `y`
/// `[M, dim]` (module docs: uniform weights, squared minimum-image cost, `ε` shared by the
/// three terms). Pass only valid particles ([`masked_positions`]). Errors on inconsistent or
/// non-finite input.
pub fn sinkhorn_divergence(
    x: &[f32],
    y: &[f32],
    bx: &PeriodicBox,
    options: &SinkhornOptions,
) -> Result<SinkhornDivergence> {
    options.check()?;
    let geo = Geometry::new(bx);
    let xc = Cloud::new("sinkhorn x", x, bx)?;
    let yc = Cloud::new("sinkhorn y", y, bx)?;
    let mean = geo.mean_cost(&xc, &yc);
    let Some(eps) = options.resolve(mean)? else {
        return Ok(SinkhornDivergence {
            divergence: 0.0,
            transport_cost: 0.0,
            regularised: [0.0; 3],
            epsilon: 0.0,
            mean_cost: mean,
            iterations: [0; 3],
            marginal_error: [0.0; 3],
            converged: true,
        });
    };
    let xy = geo.solve(&xc, &yc, eps, options);
    let xx = geo.solve(&xc, &xc, eps, options);
    let yy = geo.solve(&yc, &yc, eps, options);
    let (transport_cost, _) = geo.plan_rows(&xc, &yc, &xy.u, &xy.v, eps);
    let regularised = [
        xy.regularised(eps),
        xx.regularised(eps),
        yy.regularised(eps),
    ];
    Ok(SinkhornDivergence {
        divergence: regularised[0] - 0.5 * (regularised[1] + regularised[2]),
        transport_cost,
        regularised,
        epsilon: eps,
        mean_cost: mean,
        iterations: [xy.iterations, xx.iterations, yy.iterations],
        marginal_error: [xy.marginal_error, xx.marginal_error, yy.marginal_error],
        converged: xy.converged && xx.converged && yy.converged,
    })
}

/// A point set ready for cost rows: coordinates per axis (structure of arrays), wrapped into
/// `[lo, hi)` on periodic axes so that every coordinate difference lies within `(−L, L]`.
struct Cloud {
    axes: Vec<Vec<f32>>,
    len: usize,
}

impl Cloud {
    fn new(what: &str, points: &[f32], bx: &PeriodicBox) -> Result<Self> {
        let dim = bx.dim();
        let len = particle_count(what, points.len(), dim)?;
        ensure!(len > 0, "{what}: no particle");
        if let Some(k) = points.iter().position(|p| !p.is_finite()) {
            bail!(
                "{what}: particle {} has a non-finite coordinate {}",
                k / dim,
                points[k]
            );
        }
        let axes = (0..dim)
            .map(|a| {
                let col = points.iter().skip(a).step_by(dim);
                if bx.periodic()[a] {
                    let (lo, l) = (bx.lo()[a], bx.lengths()[a]);
                    col.map(|&p| (lo + (f64::from(p) - lo).rem_euclid(l)) as f32)
                        .collect()
                } else {
                    col.copied().collect()
                }
            })
            .collect();
        Ok(Self { axes, len })
    }
}

/// Per-axis period `(L, L/2)` of the periodic axes, in `f32`, for the cost rows.
struct Geometry {
    period: Vec<Option<(f32, f32)>>,
}

/// Below this many rows a half-iteration runs on the calling thread (the pool's hand-off
/// costs more than the work).
const PAR_MIN_ROWS: usize = 64;
/// Lanes of the `f32` accumulators (two SSE or one AVX register).
const LANES: usize = 8;
/// Lane chunks summed in `f32` before a flush to `f64` (16 terms per lane).
const FLUSH_CHUNKS: usize = 16;

/// The solver's state after convergence: scaled potentials `u = f/ε`, `v = g/ε`.
struct Solved {
    u: Vec<f64>,
    v: Vec<f64>,
    iterations: usize,
    marginal_error: f64,
    converged: bool,
}

impl Solved {
    /// `OT_ε = ε(⟨u, a⟩ + ⟨v, b⟩)` (the last update being a column update, `Σ P = 1`).
    fn regularised(&self, eps: f64) -> f64 {
        let mean = |p: &[f64]| p.iter().sum::<f64>() / p.len() as f64;
        eps * (mean(&self.u) + mean(&self.v))
    }
}

impl Geometry {
    fn new(bx: &PeriodicBox) -> Self {
        let period = (0..bx.dim())
            .map(|a| {
                bx.periodic()[a].then(|| {
                    let l = bx.lengths()[a];
                    (l as f32, (0.5 * l) as f32)
                })
            })
            .collect();
        Self { period }
    }

    /// `buf[j] = |d(rows_i, cols_j)|²`, in `f32`. Exactly symmetric: the cost of `(j, i)`
    /// computed from `cols` against `rows` has the same bits.
    fn sq_dist_row(&self, rows: &Cloud, i: usize, cols: &Cloud, buf: &mut [f32]) {
        buf.fill(0.0);
        for ((xs, ys), period) in rows.axes.iter().zip(&cols.axes).zip(&self.period) {
            let p = xs[i];
            match *period {
                Some((l, h)) => {
                    for (b, &y) in buf.iter_mut().zip(ys) {
                        let d = p - y;
                        let d = if d > h {
                            d - l
                        } else if d < -h {
                            d + l
                        } else {
                            d
                        };
                        *b += d * d;
                    }
                }
                None => {
                    for (b, &y) in buf.iter_mut().zip(ys) {
                        let d = p - y;
                        *b += d * d;
                    }
                }
            }
        }
    }

    /// Mean cost over all pairs (row sums in parallel, added in row order: deterministic).
    fn mean_cost(&self, x: &Cloud, y: &Cloud) -> f64 {
        let rows: Vec<f64> = (0..x.len)
            .into_par_iter()
            .map_init(
                || vec![0.0f32; y.len],
                |buf, i| {
                    self.sq_dist_row(x, i, y, buf);
                    buf.iter().map(|&c| f64::from(c)).sum::<f64>()
                },
            )
            .collect();
        rows.iter().sum::<f64>() / (x.len as f64 * y.len as f64)
    }

    /// One half-iteration: `out_i = ln M − LSE_j(pot_j − C_ij/ε)` for every row `i` of `rows`.
    fn update(&self, rows: &Cloud, cols: &Cloud, pot: &[f64], inv_eps: f64, out: &mut [f64]) {
        let ln_cols = (cols.len as f64).ln();
        let row = |buf: &mut Vec<f32>, (i, o): (usize, &mut f64)| {
            self.sq_dist_row(rows, i, cols, buf);
            let m = shift_row(pot, inv_eps, buf);
            *o = ln_cols - (m + sum_exp_in_place(buf).ln());
        };
        if out.len() < PAR_MIN_ROWS {
            let mut buf = vec![0.0f32; cols.len];
            out.iter_mut().enumerate().for_each(|io| row(&mut buf, io));
        } else {
            out.par_iter_mut()
                .enumerate()
                .for_each_init(|| vec![0.0f32; cols.len], row);
        }
    }

    /// Log-domain Sinkhorn from zero potentials (module docs).
    fn solve(&self, x: &Cloud, y: &Cloud, eps: f64, options: &SinkhornOptions) -> Solved {
        let inv_eps = 1.0 / eps;
        let m = y.len;
        let mut u = vec![0.0f64; x.len];
        let mut v = vec![0.0f64; m];
        let mut v_new = vec![0.0f64; m];
        let mut iterations = 0;
        let mut marginal_error = f64::INFINITY;
        let mut converged = false;
        while iterations < options.max_iterations {
            iterations += 1;
            self.update(x, y, &v, inv_eps, &mut u);
            self.update(y, x, &u, inv_eps, &mut v_new);
            // Column marginal of the plan (u, v) before the update: b_j exp(v_j − v_new_j).
            marginal_error = v
                .iter()
                .zip(&v_new)
                .map(|(&o, &w)| (o - w).exp_m1().abs())
                .sum::<f64>()
                / m as f64;
            std::mem::swap(&mut v, &mut v_new);
            if marginal_error <= options.tolerance {
                converged = true;
                break;
            }
        }
        Solved {
            u,
            v,
            iterations,
            marginal_error,
            converged,
        }
    }

    /// Row sums of the plan `P_ij = exp(u_i + v_j − C_ij/ε)/(N M)` and its cost `⟨P, C⟩`.
    fn plan_rows(&self, x: &Cloud, y: &Cloud, u: &[f64], v: &[f64], eps: f64) -> (f64, Vec<f64>) {
        let inv_eps = 1.0 / eps;
        let ln_nm = (x.len as f64).ln() + (y.len as f64).ln();
        let rows: Vec<(f64, f64)> = (0..x.len)
            .into_par_iter()
            .map_init(
                || (vec![0.0f32; y.len], vec![0.0f32; y.len]),
                |(cost, terms), i| {
                    self.sq_dist_row(x, i, y, cost);
                    terms.copy_from_slice(cost);
                    let m = shift_row(v, inv_eps, terms);
                    let mass = sum_exp_in_place(terms);
                    let moment: f64 = terms
                        .iter()
                        .zip(cost.iter())
                        .map(|(&e, &c)| f64::from(e) * f64::from(c))
                        .sum();
                    let scale = (u[i] + m - ln_nm).exp();
                    (scale * mass, scale * moment)
                },
            )
            .collect();
        let cost = rows.iter().map(|r| r.1).sum();
        (cost, rows.into_iter().map(|r| r.0).collect())
    }
}

/// Lanes of the `f64` maximum in [`shift_row`] (two SSE registers).
const MAX_LANES: usize = 4;

/// In place `buf_j ← f32(w_j − max_k w_k)` with `w_j = pot_j − scale · buf_j`, the exponents
/// of a shifted log-sum-exp (all `≤ 0`); returns the maximum. `w` is formed in `f64`, so the
/// potentials keep their precision at any `ε` (in `f32` the rounding of potentials of size
/// `C/ε` would put a floor under the marginal error); only the final, small exponents are
/// rounded to `f32`.
fn shift_row(pot: &[f64], scale: f64, buf: &mut [f32]) -> f64 {
    let w = |p: f64, c: f32| p - scale * f64::from(c);
    let (bc, br) = buf.as_chunks::<MAX_LANES>();
    let (pc, pr) = pot.as_chunks::<MAX_LANES>();
    let mut lane_max = [f64::NEG_INFINITY; MAX_LANES];
    for (b, p) in bc.iter().zip(pc) {
        for ((mx, &c), &pv) in lane_max.iter_mut().zip(b).zip(p) {
            let v = w(pv, c);
            *mx = if v > *mx { v } else { *mx };
        }
    }
    let mut m = lane_max
        .iter()
        .fold(f64::NEG_INFINITY, |a, &b| if b > a { b } else { a });
    for (&c, &pv) in br.iter().zip(pr) {
        let v = w(pv, c);
        m = if v > m { v } else { m };
    }
    for (b, &pv) in buf.iter_mut().zip(pot) {
        *b = (w(pv, *b) - m) as f32;
    }
    m
}

/// `Σ_j exp(buf_j)` for exponents `buf_j ≤ 0`, overwriting `buf` with the terms: a plain map
/// (which vectorises), then `f32` lane sums flushed to `f64` every [`FLUSH_CHUNKS`] terms.
fn sum_exp_in_place(buf: &mut [f32]) -> f64 {
    for b in buf.iter_mut() {
        *b = exp_nonpositive(*b);
    }
    let (bc, br) = buf.as_chunks::<LANES>();
    let mut total = 0.0f64;
    for block in bc.chunks(FLUSH_CHUNKS) {
        let mut acc = [0.0f32; LANES];
        for b in block {
            for (a, &e) in acc.iter_mut().zip(b) {
                *a += e;
            }
        }
        total += acc.iter().map(|&a| f64::from(a)).sum::<f64>();
    }
    total + br.iter().map(|&e| f64::from(e)).sum::<f64>()
}

/// Below this `exp_nonpositive` returns `e^-87 ≈ 1.6e-38`, the last value whose `2^k` scale is
/// a normal `f32` (`2^-126`); next to the largest term of a shifted sum (1) it is nothing.
const EXP_MIN_ARG: f32 = -87.0;
/// `1.5 · 2^23`: adding and subtracting it rounds an `f32` below `2^22` to an integer, which
/// then sits in the low mantissa bits of the sum.
const ROUND_MAGIC: f32 = 12_582_912.0;
/// Bits of [`ROUND_MAGIC`].
const ROUND_MAGIC_BITS: i32 = 0x4B40_0000;
/// `ln 2` split in a short high part (355/512, exact in `f32`) and a correction (Cephes
/// `expf`: `C1`, `C2`).
const LN2_HI: f32 = 0.693_359_4;
/// See [`LN2_HI`].
const LN2_LO: f32 = -2.121_944_4e-4;
/// Minimax polynomial of `(e^r − 1 − r)/r²` on `|r| ≤ ln2/2`, highest degree first
/// (Cephes `expf`, relative error about 1e-7).
const EXP_POLY: [f32; 6] = [
    1.987_569_2e-4,
    1.398_199_9e-3,
    8.333_452e-3,
    4.166_579_6e-2,
    1.666_666_5e-1,
    0.5,
];

/// `e^x` for `x ≤ 0` in `f32`, branch-free so that the lane loops vectorise: `x = k ln2 + r`,
/// `e^r` by the Cephes polynomial, `2^k` built in the exponent bits.
#[inline(always)]
fn exp_nonpositive(x: f32) -> f32 {
    let x = if x < EXP_MIN_ARG { EXP_MIN_ARG } else { x };
    let t = x * std::f32::consts::LOG2_E + ROUND_MAGIC;
    let k = t - ROUND_MAGIC;
    let r = x - k * LN2_HI - k * LN2_LO;
    let p = EXP_POLY[1..]
        .iter()
        .fold(EXP_POLY[0], |acc, &c| acc * r + c);
    let e = p * r * r + r + 1.0;
    let ki = (t.to_bits() as i32).wrapping_sub(ROUND_MAGIC_BITS);
    e * f32::from_bits(((ki + 127) << 23) as u32)
}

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

fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

/// All metrics of a predicted rollout `pred` against the true `target`, both `[T, N, dim]`
/// flat (`dim = bx.dim()`, `N = n_particles`), frame 0 the first predicted frame. `mask`
/// (length `N`) excludes padding, `masses` (length `N`) enter the kinetic energy (unit
/// without). Errors on inconsistent lengths or settings.
pub fn rollout_metrics(
    pred: &[f32],
    target: &[f32],
    n_particles: usize,
    bx: &PeriodicBox,
    mask: Option<&[bool]>,
    masses: Option<&[f64]>,
    config: &RolloutMetricsConfig,
) -> Result<RolloutMetrics> {
    let dim = bx.dim();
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
    let steps = pred.len() / frame;
    let pf = |t: usize| &pred[t * frame..(t + 1) * frame];
    let tf = |t: usize| &target[t * frame..(t + 1) * frame];

    let mse_per_step = (0..steps)
        .map(|t| position_mse(pf(t), tf(t), bx, mask))
        .collect::<Result<Vec<_>>>()?;
    let horizon = |n: usize| (steps >= n).then(|| mse_per_step[..n].iter().sum::<f64>() / n as f64);
    let (mse5, mse20) = (horizon(MSE_HORIZON_SHORT), horizon(MSE_HORIZON_LONG));
    let mse_all = mse_per_step.iter().sum::<f64>() / steps as f64;

    let metric_steps: Vec<usize> = (0..steps - 1).step_by(config.stride).collect();
    let mut ekin_pred = Vec::with_capacity(metric_steps.len());
    let mut ekin_true = Vec::with_capacity(metric_steps.len());
    for &k in &metric_steps {
        ekin_pred.push(kinetic_energy(
            pf(k),
            pf(k + 1),
            config.frame_dt,
            bx,
            mask,
            masses,
        )?);
        ekin_true.push(kinetic_energy(
            tf(k),
            tf(k + 1),
            config.frame_dt,
            bx,
            mask,
            masses,
        )?);
    }
    let sq_err: Vec<f64> = ekin_pred
        .iter()
        .zip(&ekin_true)
        .map(|(p, t)| (p - t) * (p - t))
        .collect();
    let ekin_mse = mean(&sq_err);

    let mut sinkhorn_per_step = Vec::new();
    let mut sinkhorn_epsilon = Vec::new();
    let mut sinkhorn_iterations = Vec::new();
    let mut sinkhorn_converged = true;
    if let Some(options) = &config.sinkhorn {
        for &k in &metric_steps {
            let x = masked_positions(pf(k), dim, mask)?;
            let y = masked_positions(tf(k), dim, mask)?;
            if x.iter().any(|p| !p.is_finite()) {
                sinkhorn_per_step.push(f64::NAN);
                sinkhorn_epsilon.push(f64::NAN);
                sinkhorn_iterations.push([0; 3]);
                sinkhorn_converged = false;
                continue;
            }
            let s = sinkhorn_divergence(&x, &y, bx, options)?;
            sinkhorn_per_step.push(s.divergence);
            sinkhorn_epsilon.push(s.epsilon);
            sinkhorn_iterations.push(s.iterations);
            sinkhorn_converged &= s.converged;
        }
    }
    let sinkhorn_mean = mean(&sinkhorn_per_step);
    Ok(RolloutMetrics {
        steps,
        particles,
        mse_per_step,
        mse5,
        mse20,
        mse_all,
        metric_steps,
        ekin_pred,
        ekin_true,
        ekin_mse,
        sinkhorn_per_step,
        sinkhorn_mean,
        sinkhorn_epsilon,
        sinkhorn_iterations,
        sinkhorn_converged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Squared minimum-image distance between point `i` of `x` and point `j` of `y`.
    fn pair_sq_dist(bx: &PeriodicBox, x: &[f32], i: usize, y: &[f32], j: usize) -> f64 {
        let dim = bx.dim();
        let p: Vec<f64> = x[i * dim..(i + 1) * dim]
            .iter()
            .map(|&v| f64::from(v))
            .collect();
        let q: Vec<f64> = y[j * dim..(j + 1) * dim]
            .iter()
            .map(|&v| f64::from(v))
            .collect();
        bx.distance_squared(&p, &q)
    }

    /// A box without periodic axes (plain Euclidean displacements).
    fn open_box(dim: usize) -> PeriodicBox {
        PeriodicBox::new(vec![0.0; dim], vec![1.0; dim], vec![false; dim]).expect("box")
    }

    fn random_points(n: usize, dim: usize, seed: u64) -> Vec<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n * dim).map(|_| rng.random::<f32>()).collect()
    }

    fn unit_periodic(dim: usize) -> PeriodicBox {
        PeriodicBox::new(vec![0.0; dim], vec![1.0; dim], vec![true; dim]).expect("valid box")
    }

    /// A tolerance well above the solver's floor (about 1e-8, set by the `f32` exponentials).
    const TIGHT_TOLERANCE: f64 = 1e-7;

    fn tight(epsilon: Epsilon) -> SinkhornOptions {
        SinkhornOptions {
            epsilon,
            tolerance: TIGHT_TOLERANCE,
            max_iterations: 100_000,
        }
    }

    /// Exact optimal assignment cost `min_σ 1/N Σ_i C_iσ(i)` over all permutations.
    fn brute_force_assignment(x: &[f32], y: &[f32], bx: &PeriodicBox) -> f64 {
        let dim = bx.dim();
        let n = x.len() / dim;
        let cost = |i: usize, j: usize| pair_sq_dist(bx, x, i, y, j);
        fn permute(
            k: usize,
            perm: &mut Vec<usize>,
            best: &mut f64,
            cost: &dyn Fn(usize, usize) -> f64,
        ) {
            if k == perm.len() {
                let c = perm
                    .iter()
                    .enumerate()
                    .map(|(i, &j)| cost(i, j))
                    .sum::<f64>();
                *best = best.min(c);
                return;
            }
            for s in k..perm.len() {
                perm.swap(k, s);
                permute(k + 1, perm, best, cost);
                perm.swap(k, s);
            }
        }
        let mut perm: Vec<usize> = (0..n).collect();
        let mut best = f64::INFINITY;
        permute(0, &mut perm, &mut best, &cost);
        best / n as f64
    }

    #[test]
    fn fast_exp_is_accurate() {
        let mut worst = 0.0f64;
        for k in 0..=200_000 {
            let x = -87.0f32 * k as f32 / 200_000.0;
            let exact = f64::from(x).exp();
            let rel = (f64::from(exp_nonpositive(x)) - exact).abs() / exact;
            worst = worst.max(rel);
        }
        assert!(worst < 3e-7, "worst relative error {worst}");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert!(exp_nonpositive(-1e4) < 2e-38);
    }

    #[test]
    fn identical_sets_give_zero() {
        let bx = unit_periodic(2);
        let x = random_points(40, 2, 1);
        assert_eq!(position_mse(&x, &x, &bx, None).expect("mse"), 0.0);
        let s = sinkhorn_divergence(&x, &x, &bx, &SinkhornOptions::default()).expect("sinkhorn");
        assert!(s.converged);
        assert!(s.divergence.abs() <= 1e-9 * s.regularised[1].abs(), "{s:?}");
        assert!(s.regularised[1] > 0.0);
    }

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
    fn sinkhorn_is_invariant_to_permutation() {
        let bx = unit_periodic(2);
        let x = random_points(50, 2, 2);
        let y = random_points(50, 2, 3);
        let mut perm: Vec<usize> = (0..50).collect();
        perm.reverse();
        perm.swap(3, 17);
        let yp: Vec<f32> = perm
            .iter()
            .flat_map(|&j| [y[2 * j], y[2 * j + 1]])
            .collect();
        let opts = tight(Epsilon::RelativeToMeanCost(OTT_DEFAULT_RELATIVE_EPSILON));
        let a = sinkhorn_divergence(&x, &y, &bx, &opts).expect("sinkhorn");
        let b = sinkhorn_divergence(&x, &yp, &bx, &opts).expect("sinkhorn");
        assert!(a.divergence > 1e-3, "{a:?}");
        assert!(
            (a.divergence - b.divergence).abs() <= 1e-6 * a.divergence,
            "{a:?} {b:?}"
        );
        assert!((a.transport_cost - b.transport_cost).abs() <= 1e-6 * a.transport_cost);
    }

    #[test]
    fn translation_cost_tends_to_shift_squared() {
        // Jittered 5 x 5 grid of spacing 0.1, translated by d with |d| well below the spacing:
        // the optimal plan is the identity, of cost |d|².
        let bx = open_box(2);
        let jitter = random_points(25, 2, 4);
        let x: Vec<f32> = (0..25)
            .flat_map(|p| [(p % 5) as f32, (p / 5) as f32])
            .zip(&jitter)
            .map(|(g, &j)| 0.1 * g + 0.01 * j)
            .collect();
        let d = [0.01f32, 0.005];
        let y: Vec<f32> = x.iter().enumerate().map(|(k, &p)| p + d[k % 2]).collect();
        let d2 = f64::from(d[0]).powi(2) + f64::from(d[1]).powi(2);
        // y = x + d is rounded to f32: the realised shifts differ from d by ~1e-5 relative.
        let floor = 1e-5 * d2;
        let mut last = f64::INFINITY;
        // (At ε ≈ 1e-3 plain Sinkhorn needs ~2e5 iterations here: ε is then comparable to the
        // cost gaps, its slow auction-like regime. Below and above it converges in a few.)
        for eps in [3e-2, 1e-2, 3e-4, 1e-4] {
            let t = sinkhorn_transport(&x, &y, &bx, &tight(Epsilon::Absolute(eps))).expect("ot");
            assert!(t.converged, "{eps}: {t:?}");
            let err = (t.cost - d2).abs();
            assert!(
                err <= last + floor,
                "eps {eps}: error {err} did not decrease from {last}"
            );
            last = err;
        }
        assert!(last < floor, "cost error {last} at eps 1e-4, |d|² {d2}");
    }

    #[test]
    fn small_sets_converge_to_exact_assignment() {
        // Stated tolerance, rigorous without converged marginals: the iterate P (exact column
        // marginals b, row marginals r, δ = ‖r − a‖₁) is the entropic optimum between its own
        // marginals, so W(r, b) ≤ ⟨P, C⟩ ≤ W(r, b) + ε ln(N²) (0 ≤ entropy ≤ ln N²), and
        // |W(r, b) − W(a, b)| ≤ δ max C. At small ε plain Sinkhorn is slow (O(ΔC/ε) iterations),
        // hence the bound rather than a converged flag.
        for (n, seed, periodic) in [(4, 5, false), (5, 6, true), (6, 7, false), (6, 8, true)] {
            let bx = if periodic {
                unit_periodic(2)
            } else {
                open_box(2)
            };
            let x = random_points(n, 2, seed);
            let y = random_points(n, 2, seed + 100);
            let exact = brute_force_assignment(&x, &y, &bx);
            let c_max = (0..n)
                .flat_map(|i| (0..n).map(move |j| (i, j)))
                .map(|(i, j)| pair_sq_dist(&bx, &x, i, &y, j))
                .fold(0.0, f64::max);
            let mut gaps = Vec::new();
            for rel in [1e-1, 1e-2, 1e-3] {
                let opts = SinkhornOptions {
                    epsilon: Epsilon::RelativeToMeanCost(rel),
                    tolerance: TIGHT_TOLERANCE,
                    max_iterations: 20_000,
                };
                let t = sinkhorn_transport(&x, &y, &bx, &opts).expect("ot");
                let delta: f64 = t
                    .row_marginals
                    .iter()
                    .map(|r| (r - 1.0 / n as f64).abs())
                    .sum();
                let slack = delta * c_max + 1e-9;
                let gap = t.cost - exact;
                let bound = 2.0 * t.epsilon * (n as f64).ln();
                assert!(
                    gap >= -slack && gap <= bound + slack,
                    "n {n} rel {rel}: gap {gap}, bound {bound}, slack {slack}"
                );
                gaps.push((gap.abs(), slack));
            }
            for w in gaps.windows(2) {
                assert!(
                    w[1].0 <= w[0].0 + w[1].1,
                    "n {n}: gaps {gaps:?} do not decrease"
                );
            }
            let (last, _) = gaps[gaps.len() - 1];
            assert!(
                last <= 1e-3 * exact,
                "n {n}: final gap {last}, exact {exact}"
            );
        }
    }

    #[test]
    fn plan_marginals_are_uniform() {
        let bx = unit_periodic(2);
        let x = random_points(30, 2, 9);
        let y = random_points(20, 2, 10);
        let opts = SinkhornOptions {
            tolerance: 1e-8,
            ..SinkhornOptions::default()
        };
        let t = sinkhorn_transport(&x, &y, &bx, &opts).expect("ot");
        assert!(t.converged);
        let row_err: f64 = t.row_marginals.iter().map(|r| (r - 1.0 / 30.0).abs()).sum();
        let col_err: f64 = t
            .column_marginals
            .iter()
            .map(|c| (c - 1.0 / 20.0).abs())
            .sum();
        assert!(row_err < 1e-6, "row marginal L1 error {row_err}");
        assert!(col_err < 1e-6, "column marginal L1 error {col_err}");
        assert!(t.cost > 0.0 && t.cost <= t.regularised, "{t:?}");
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

    /// Timing at LagrangeBench's RPF-2D size (3,200 particles); run with
    /// `cargo test --profile ci -p mrflow-app --lib metrics -- --ignored --nocapture`.
    #[test]
    #[ignore = "timing, run by hand"]
    fn sinkhorn_timing_rpf2d() {
        let bx = PeriodicBox::new(
            [0.0, 0.0].to_vec(),
            [1.0, 2.0].to_vec(),
            [true, true].to_vec(),
        )
        .expect("box");
        let mut rng = ChaCha8Rng::seed_from_u64(14);
        let dx = 0.025f32;
        let mut target = Vec::new();
        for j in 0..80 {
            for i in 0..40 {
                target.push((i as f32 + 0.5) * dx + 0.3 * dx * (rng.random::<f32>() - 0.5));
                target.push((j as f32 + 0.5) * dx + 0.3 * dx * (rng.random::<f32>() - 0.5));
            }
        }
        let pred: Vec<f32> = target
            .iter()
            .map(|&p| p + 2e-3 * (rng.random::<f32>() - 0.5))
            .collect();
        for threads in [1, 0] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            for tolerance in [LAGRANGEBENCH_SINKHORN_THRESHOLD, 1e-6, 1e-8] {
                let opts = SinkhornOptions {
                    tolerance,
                    ..SinkhornOptions::default()
                };
                let t0 = std::time::Instant::now();
                let s = pool
                    .install(|| sinkhorn_divergence(&pred, &target, &bx, &opts))
                    .expect("sinkhorn");
                println!(
                    "N 3200 2D, threads {}, tolerance {tolerance:e}: {:.3} s, {s:?}",
                    pool.current_num_threads(),
                    t0.elapsed().as_secs_f64()
                );
            }
        }
    }
}
