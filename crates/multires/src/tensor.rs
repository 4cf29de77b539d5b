//! Tensor helpers shared by the solver and the learned model.

use burn::tensor::{IndexingUpdateOp, Int, Tensor};

/// Most indices one `select_assign` call gets. Burn 0.22.1's wgpu `select_assign` returns
/// wrong sums from 65,536 indices on (seen on Mesa lavapipe: exact at 65,535, wrong at
/// 65,536; `select` is fine at 300k), so larger scatter-adds are split into chunks.
pub const SCATTER_CHUNK: usize = 65_535;

/// `target[index[e], :] += values[e, :]` for every row `e`, in chunks of at most
/// [`SCATTER_CHUNK`] rows. Differentiable in `target` and `values`.
///
/// # Shapes
/// - `target`: `[n, c]`; `index`: `[n_edge]`; `values`: `[n_edge, c]`; returns `[n, c]`.
pub fn scatter_add_rows(target: Tensor<2>, index: Tensor<1, Int>, values: Tensor<2>) -> Tensor<2> {
    let [e, _] = values.dims();
    if e <= SCATTER_CHUNK {
        return target.select_assign(0, index, values, IndexingUpdateOp::Add);
    }
    let mut out = target;
    let mut start = 0;
    while start < e {
        let end = (start + SCATTER_CHUNK).min(e);
        out = out.select_assign(
            0,
            index.clone().narrow(0, start, end - start),
            values.clone().narrow(0, start, end - start),
            IndexingUpdateOp::Add,
        );
        start = end;
    }
    out
}
