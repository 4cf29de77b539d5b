use anyhow::Result;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use mrflow_graphs::{PeriodicBox, Radius, SearchMethod, search};

use super::Timing;

/// Neighbours per particle are about `pi * CUTOFF_FACTOR^2`.
pub const CUTOFF_FACTOR: f64 = 3.0;

/// Seed of the random points.
pub const SEED: u64 = 2024;

/// One search method at one size.
#[derive(Clone, Debug, Serialize)]
pub struct NeighborBench {
    /// Points.
    pub n: usize,
    /// `cell_list` or `kd_tree`.
    pub method: String,
    /// Directed edges found.
    pub edges: usize,
    /// Milliseconds per search (building the structure and the CSR list).
    pub ms: Timing,
    /// Median over the cell list's median at the same size.
    pub vs_cell_list: f64,
}

/// Times the cell list and the k-d tree on `n` uniform random points in the periodic unit
/// square with cutoff `3 / sqrt(n)` (about 28 neighbours per point), `repeats` searches each
/// after one warm-up; the points are the same for both methods.
///
/// # Errors
/// A search failure.
pub fn bench_neighbors(n: usize, repeats: usize) -> Result<Vec<NeighborBench>> {
    let bx = PeriodicBox::new(vec![0.0, 0.0], vec![1.0, 1.0], vec![true, true])?;
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    let positions: Vec<f64> = (0..2 * n).map(|_| rng.random::<f64>()).collect();
    let r = CUTOFF_FACTOR / (n as f64).sqrt();
    let mut out: Vec<NeighborBench> = Vec::new();
    for (name, method) in [
        ("cell_list", SearchMethod::CellList),
        ("kd_tree", SearchMethod::KdTree),
    ] {
        let mut edges = 0;
        let ms = super::time_ms(repeats, || {
            let list = search(&positions, Radius::Uniform(r), &bx, method, false)?;
            edges = list.n_edges();
            std::hint::black_box(list);
            Ok(())
        })?;
        let base = out.first().map_or(ms.median, |b| b.ms.median);
        out.push(NeighborBench {
            n,
            method: name.into(),
            edges,
            vs_cell_list: ms.median / base,
            ms,
        });
    }
    Ok(out)
}

/// The Markdown table of `rows`.
pub fn markdown(rows: &[NeighborBench]) -> String {
    let mut out = String::from(
        "| N | method | edges | ms, median (range) | vs cell list |\n|---|---|---|---|---|\n",
    );
    for r in rows {
        out += &format!(
            "| {} | {} | {} | {:.2} ({:.2}-{:.2}) | {:.2} |\n",
            r.n, r.method, r.edges, r.ms.median, r.ms.min, r.ms.max, r.vs_cell_list
        );
    }
    out
}
