//! Helpers of the unit tests: seeded random graphs and weights.

use burn::module::{Module, ModuleMapper, Param};
use burn::tensor::{DType, Device, Int, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random graph with uniform features in `[-1, 1)`, and its indices on the host as well.
pub struct RandomGraph {
    pub nodes: Tensor<2>,
    pub edges: Tensor<2>,
    pub senders: Tensor<1, Int>,
    pub receivers: Tensor<1, Int>,
    pub senders_host: Vec<i64>,
    pub receivers_host: Vec<i64>,
}

impl RandomGraph {
    pub fn new(
        n_node: usize,
        n_edge: usize,
        f_node: usize,
        f_edge: usize,
        seed: u64,
        device: &Device,
    ) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut index = || -> Vec<i64> {
            (0..n_edge)
                .map(|_| rng.random_range(0..n_node as i64))
                .collect()
        };
        let (senders_host, receivers_host) = (index(), index());
        Self {
            nodes: random_matrix(n_node, f_node, seed + 1, device),
            edges: random_matrix(n_edge, f_edge, seed + 2, device),
            senders: index_tensor(&senders_host, device),
            receivers: index_tensor(&receivers_host, device),
            senders_host,
            receivers_host,
        }
    }
}

/// A `[rows, cols]` matrix, uniform in `[-1, 1)`, from a host generator.
pub fn random_matrix(rows: usize, cols: usize, seed: u64, device: &Device) -> Tensor<2> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let values: Vec<f32> = (0..rows * cols)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    Tensor::from_data(TensorData::new(values, [rows, cols]), device)
}

pub fn index_tensor(values: &[i64], device: &Device) -> Tensor<1, Int> {
    Tensor::from_data(TensorData::new(values.to_vec(), [values.len()]), device)
}

pub fn host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
}

pub fn max_abs_diff<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> f32 {
    (a - b).abs().max().into_scalar::<f32>()
}

/// Replaces every parameter by host-generated values, so that tests do not depend on the
/// device generator (shared by the tests running in parallel; parameters are also drawn
/// lazily, at first use). Matrices `[fan_in, d_out]` get a uniform distribution of standard
/// deviation `1 / sqrt(fan_in)`; vectors (biases, LayerNorm scales and offsets) are uniform
/// in `[0.5, 1.5)`, so that none of them is trivial. `dtype` casts the parameters.
pub fn randomize<M: Module>(module: M, seed: u64, dtype: Option<DType>) -> M {
    struct Randomizer {
        rng: ChaCha8Rng,
        dtype: Option<DType>,
    }
    impl ModuleMapper for Randomizer {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            param.map(|t| {
                let dims = t.dims();
                let (device, dtype) = (t.device(), self.dtype.unwrap_or(t.dtype()));
                let count: usize = dims.iter().product();
                let values: Vec<f32> = if D == 2 {
                    let bound = (3.0 / dims[0] as f32).sqrt();
                    (0..count)
                        .map(|_| self.rng.random_range(-bound..bound))
                        .collect()
                } else {
                    (0..count)
                        .map(|_| self.rng.random_range(0.5..1.5))
                        .collect()
                };
                let new = Tensor::<D>::from_data(TensorData::new(values, dims), (&device, dtype));
                if t.is_require_grad() {
                    new.require_grad()
                } else {
                    new
                }
            })
        }
    }
    module.map(&mut Randomizer {
        rng: ChaCha8Rng::seed_from_u64(seed),
        dtype,
    })
}
