//! Benchmarks: neighbour search (`neighbors`), solver throughput
//! per engine, precision and device (`sph`), the cost of
//! a split/merge pass against a solver step (`multires`), and the learned simulator's
//! rollout and training steps (`gns`). Every figure is a median of repeats with the
//! range over them, timed in one process against a baseline of the same run.

use std::time::Instant;

use anyhow::Result;
use serde::Serialize;

/// Learned-simulator speed.
pub mod gns;
/// Split/merge pass cost.
pub mod multires;
/// Neighbour-search speed.
pub mod neighbors;
/// Solver throughput.
pub mod sph;

pub use gns::{GnsBench, RPF_BENCHMARK_RADIUS, bench_gns, rpf_benchmark_state};
pub use multires::{MultiresBench, bench_multires};
pub use neighbors::{NeighborBench, bench_neighbors};
pub use sph::{BenchCase, SphBench, SphRow, bench_sph};

/// The median of repeated timings and the range they spanned.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Timing {
    /// Median.
    pub median: f64,
    /// Fastest repeat.
    pub min: f64,
    /// Slowest repeat.
    pub max: f64,
    /// Repeats.
    pub repeats: usize,
}

impl Timing {
    /// The median and range of `values` (at least one).
    pub fn of(mut values: Vec<f64>) -> Self {
        values.sort_by(f64::total_cmp);
        let n = values.len();
        Self {
            median: values.get(n / 2).copied().unwrap_or(f64::NAN),
            min: values.first().copied().unwrap_or(f64::NAN),
            max: values.last().copied().unwrap_or(f64::NAN),
            repeats: n,
        }
    }
}

/// Wall milliseconds of `f` over `repeats` runs after one warm-up.
///
/// # Errors
/// Whatever `f` returns.
pub fn time_ms(repeats: usize, mut f: impl FnMut() -> Result<()>) -> Result<Timing> {
    let mut ms = Vec::with_capacity(repeats.max(1));
    for r in 0..repeats.max(1) + 1 {
        let t = Instant::now();
        f()?;
        if r > 0 {
            ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    Ok(Timing::of(ms))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_is_the_median_and_range() {
        let t = Timing::of(vec![3.0, 1.0, 10.0, 2.0, 4.0]);
        assert_eq!((t.median, t.min, t.max, t.repeats), (3.0, 1.0, 10.0, 5));
        let mut calls = 0;
        let t = time_ms(3, || {
            calls += 1;
            Ok(())
        })
        .unwrap();
        assert_eq!((calls, t.repeats), (4, 3), "one warm-up, three timed");
    }
}
