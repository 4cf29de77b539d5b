//! Rollout metrics of LagrangeBench (Toshev et al. 2023, *LagrangeBench: A Lagrangian Fluid
//! Mechanics Benchmarking Suite*, NeurIPS Datasets and Benchmarks), computed on the host:
//! `f32` positions in, `f64` accumulation, no tensors.
//!
//! The definitions follow LagrangeBench's `MetricsComputer`
//! (`lagrangebench/evaluate/metrics.py`), which produced the published numbers quoted in
//! `docs/published.md` (LagrangeBench). A rollout is `[T, N, dim]`, row-major, and its frame 0 is
//! the first *predicted* frame (the input window is not part of it), as in LagrangeBench.
//! All displacements are minimum-image displacements in the box
//! ([`PeriodicBox`](mrflow_graphs::PeriodicBox)), which is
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
//!   definition with `m_i = 2 dx^dim` ([`lagrangebench_ekin_mass`]). **Ekin MSE** is the mean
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
//!   of the `x`–`y` plan is reported alongside ([`SinkhornDivergence::transport_cost`]); it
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
//! (`O(ΔC/ε)` iterations), and [`SinkhornDivergence::converged`] says whether it got there.
//!
//! [`rollout_metrics`] evaluates all of it on a predicted and a true trajectory. Kinetic
//! energy and Sinkhorn are evaluated at frames `k = 0, s, 2s, … < T − 1` (`s` the stride),
//! as LagrangeBench does (`rollout[0:-1:s]`, velocities from `rollout[1::s] − rollout[0:-1:s]`).
//!
//! Depends on `mrflow-graphs` (the box and its minimum image) and nothing else.
#![warn(missing_docs)]

/// Errors of inconsistent inputs.
pub mod error;
/// Position MSE and kinetic energy of frames.
pub mod position;
/// All metrics over a rollout.
pub mod rollout;
/// The debiased, log-domain Sinkhorn divergence.
pub mod sinkhorn;
#[cfg(test)]
mod testing;

pub use error::MetricsError;
pub use position::{kinetic_energy, lagrangebench_ekin_mass, masked_positions, position_mse};
pub use rollout::{RolloutMetrics, RolloutMetricsConfig, horizon, rollout_metrics};
pub use sinkhorn::{
    Epsilon, SinkhornDivergence, SinkhornOptions, SinkhornTransport, sinkhorn_divergence,
    sinkhorn_transport,
};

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
