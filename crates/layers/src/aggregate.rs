//! Sum aggregation of edge messages onto their receivers.

use burn::tensor::{IndexingUpdateOp, Int, Tensor};

/// Most edges one `select_assign` call gets. Burn 0.22.1's wgpu `select_assign` returns
/// wrong sums from 65,536 indices on (seen on Mesa lavapipe: exact at 65,535, wrong at
/// 65,536), so larger aggregations are split into chunks of this many edges. The same
/// workaround as `mrflow_multires::tensor::scatter_add_rows`, kept here so that the network
/// does not depend on the multi-resolution kit.
pub const AGGREGATE_CHUNK: usize = 65_535;

/// `out[i] = sum of messages[e] over the edges e with receivers[e] == i`, zero for nodes
/// without edges. Differentiable in `messages`.
///
/// # Shapes
/// - `messages`: `[n_edge, c]`; `receivers`: `[n_edge]` with values in `0..n_node`;
///   returns `[n_node, c]`.
pub fn aggregate(messages: Tensor<2>, receivers: Tensor<1, Int>, n_node: usize) -> Tensor<2> {
    let [n_edge, c] = messages.dims();
    let zeros = Tensor::<2>::zeros([n_node, c], (&messages.device(), messages.dtype()));
    if n_edge <= AGGREGATE_CHUNK {
        return zeros.select_assign(0, receivers, messages, IndexingUpdateOp::Add);
    }
    (0..n_edge)
        .step_by(AGGREGATE_CHUNK)
        .fold(zeros, |out, start| {
            let len = AGGREGATE_CHUNK.min(n_edge - start);
            out.select_assign(
                0,
                receivers.clone().narrow(0, start, len),
                messages.clone().narrow(0, start, len),
                IndexingUpdateOp::Add,
            )
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{host, index_tensor, max_abs_diff};
    use burn::tensor::{Device, TensorData};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_case(n_node: usize, n_edge: usize, c: usize, seed: u64) -> (Vec<f32>, Vec<i64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let messages = (0..n_edge * c)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        // few nodes, so receivers repeat many times
        let receivers = (0..n_edge)
            .map(|_| rng.random_range(0..n_node as i64))
            .collect();
        (messages, receivers)
    }

    #[test]
    fn aggregate_equals_a_host_loop_with_duplicate_receivers() {
        let device = Device::flex();
        let (n_node, n_edge, c) = (7, 60, 3);
        let (messages, receivers) = random_case(n_node, n_edge, c, 1);
        let mut expected = vec![0.0f32; n_node * c];
        for (e, &r) in receivers.iter().enumerate() {
            for k in 0..c {
                expected[r as usize * c + k] += messages[e * c + k];
            }
        }
        let out = aggregate(
            Tensor::from_data(TensorData::new(messages, [n_edge, c]), &device),
            index_tensor(&receivers, &device),
            n_node,
        );
        assert_eq!(out.dims(), [n_node, c]);
        let worst = host(out)
            .iter()
            .zip(&expected)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(worst < 1e-5, "{worst}");
    }

    #[test]
    fn chunked_aggregation_above_the_chunk_size_equals_one_call() {
        let device = Device::flex();
        let (n_node, n_edge, c) = (500, 2 * AGGREGATE_CHUNK + 1000, 2);
        let (messages, receivers) = random_case(n_node, n_edge, c, 2);
        let messages = Tensor::<2>::from_data(TensorData::new(messages, [n_edge, c]), &device);
        let receivers = index_tensor(&receivers, &device);
        let one_call = Tensor::<2>::zeros([n_node, c], &device).select_assign(
            0,
            receivers.clone(),
            messages.clone(),
            IndexingUpdateOp::Add,
        );
        let chunked = aggregate(messages, receivers, n_node);
        // only the summation order differs; sums of ~260 terms of size 1
        assert!(max_abs_diff(chunked, one_call) < 1e-4);
    }
}
