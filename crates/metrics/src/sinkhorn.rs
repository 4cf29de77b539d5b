//! The Sinkhorn divergence between two particle sets (definition and solver in the crate
//! documentation).

use mrflow_graphs::PeriodicBox;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{MetricsError, bail, ensure};
use crate::position::particle_count;
use crate::{
    LAGRANGEBENCH_SINKHORN_THRESHOLD, OTT_DEFAULT_MAX_ITERATIONS, OTT_DEFAULT_RELATIVE_EPSILON,
};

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
    pub(crate) fn check(&self) -> Result<(), MetricsError> {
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
    fn resolve(&self, mean: f64) -> Result<Option<f64>, MetricsError> {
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
) -> Result<SinkhornTransport, MetricsError> {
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
/// three terms). Pass only valid particles ([`masked_positions`](crate::masked_positions)). Errors on inconsistent or
/// non-finite input.
pub fn sinkhorn_divergence(
    x: &[f32],
    y: &[f32],
    bx: &PeriodicBox,
    options: &SinkhornOptions,
) -> Result<SinkhornDivergence, MetricsError> {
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
    fn new(what: &str, points: &[f32], bx: &PeriodicBox) -> Result<Self, MetricsError> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::position::position_mse;
    use crate::testing::*;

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

    /// The cell centres of a `counts[0] × counts[1]` lattice of spacing `dx`, each
    /// coordinate jittered uniformly by up to `±jitter · dx / 2` (the timing tests' targets).
    fn jittered_lattice(
        counts: [usize; 2],
        dx: f32,
        jitter: f32,
        rng: &mut ChaCha8Rng,
    ) -> Vec<f32> {
        let mut out = Vec::with_capacity(2 * counts[0] * counts[1]);
        for j in 0..counts[1] {
            for i in 0..counts[0] {
                out.push((i as f32 + 0.5) * dx + jitter * dx * (rng.random::<f32>() - 0.5));
                out.push((j as f32 + 0.5) * dx + jitter * dx * (rng.random::<f32>() - 0.5));
            }
        }
        out
    }

    /// Iterations and time at LagrangeBench's TGV-2D size (2,500 particles, unit periodic
    /// box) for predictions at the errors of a 20-step window; run with
    /// `cargo test --profile ci -p mrflow-metrics sinkhorn_timing_tgv2d -- --ignored --nocapture`.
    #[test]
    #[ignore = "timing, run by hand"]
    fn sinkhorn_timing_tgv2d() {
        let bx = unit_periodic(2);
        let mut rng = ChaCha8Rng::seed_from_u64(15);
        let target = jittered_lattice([50, 50], 0.02, 0.5, &mut rng);
        for err in [1e-4f32, 1e-3, 1e-2] {
            let pred: Vec<f32> = target
                .iter()
                .map(|&p| p + 2.0 * err * (rng.random::<f32>() - 0.5))
                .collect();
            let t0 = std::time::Instant::now();
            let s = sinkhorn_divergence(&pred, &target, &bx, &SinkhornOptions::default())
                .expect("sinkhorn");
            let secs = t0.elapsed().as_secs_f64();
            let exact = sinkhorn_divergence(
                &pred,
                &target,
                &bx,
                &tight(Epsilon::RelativeToMeanCost(OTT_DEFAULT_RELATIVE_EPSILON)),
            )
            .expect("sinkhorn");
            println!(
                "N 2500 2D, error {err:e}: {secs:.3} s, divergence {:.6e} (tolerance 1e-7: {:.6e}), iterations {:?} ({:?}), converged {}",
                s.divergence, exact.divergence, s.iterations, exact.iterations, s.converged
            );
        }
    }

    /// Timing at LagrangeBench's RPF-2D size (3,200 particles); run with
    /// `cargo test --profile ci --workspace --all-features sinkhorn_timing -- --ignored --nocapture`.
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
        let target = jittered_lattice([40, 80], 0.025, 0.3, &mut rng);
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
