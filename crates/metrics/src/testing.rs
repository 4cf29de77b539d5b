//! Helpers shared by the metrics tests.

pub use mrflow_graphs::PeriodicBox;
pub use rand::{Rng, SeedableRng};
pub use rand_chacha::ChaCha8Rng;

use crate::sinkhorn::{Epsilon, SinkhornOptions};

/// Squared minimum-image distance between point `i` of `x` and point `j` of `y`.
pub fn pair_sq_dist(bx: &PeriodicBox, x: &[f32], i: usize, y: &[f32], j: usize) -> f64 {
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
pub fn open_box(dim: usize) -> PeriodicBox {
    PeriodicBox::new(vec![0.0; dim], vec![1.0; dim], vec![false; dim]).expect("box")
}

/// `n` uniform random points in the unit box.
pub fn random_points(n: usize, dim: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n * dim).map(|_| rng.random::<f32>()).collect()
}

/// The periodic unit box.
pub fn unit_periodic(dim: usize) -> PeriodicBox {
    PeriodicBox::new(vec![0.0; dim], vec![1.0; dim], vec![true; dim]).expect("valid box")
}

/// A tolerance well above the solver's floor (about 1e-8, set by the `f32` exponentials).
pub const TIGHT_TOLERANCE: f64 = 1e-7;

/// Options converged far below any tolerance the tests use.
pub fn tight(epsilon: Epsilon) -> SinkhornOptions {
    SinkhornOptions {
        epsilon,
        tolerance: TIGHT_TOLERANCE,
        max_iterations: 100_000,
    }
}

/// Exact optimal assignment cost `min_σ 1/N Σ_i C_iσ(i)` over all permutations.
pub fn brute_force_assignment(x: &[f32], y: &[f32], bx: &PeriodicBox) -> f64 {
    let dim = bx.dim();
    let n = x.len() / dim;
    let cost = |i: usize, j: usize| pair_sq_dist(bx, x, i, y, j);
    pub fn permute(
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
