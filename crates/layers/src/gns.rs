//! The graph network simulator: encoder, processor, decoder (Sanchez-Gonzalez et al. 2020,
//! sec. 2; LagrangeBench `GNS`).

use burn::module::Module;
use burn::tensor::{Device, Int, Tensor};
use serde::{Deserialize, Serialize};

use crate::decoder::{Decoder, DecoderKind, GnsOutput};
use crate::encoder::Encoder;
use crate::error::LayersError;
use crate::processor::{Processor, WeightMode};

/// Configuration of a [`Gns`]. Missing keys take the defaults, which are LagrangeBench's
/// GNS-10-128; unknown keys are an error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GnsConfig {
    /// Width of the node and edge latents and of every hidden layer (default: `128`).
    pub latent: usize,
    /// Hidden layers of every MLP (default: `2`).
    pub hidden_layers: usize,
    /// Message-passing steps and how they share weights
    /// (default: `{ kind: independent, layers: 10 }`).
    pub processor: WeightMode,
    /// What the decoder predicts (default: `{ kind: mean }`).
    pub decoder: DecoderKind,
}

impl Default for GnsConfig {
    fn default() -> Self {
        Self {
            latent: 128,
            hidden_layers: 2,
            processor: WeightMode::default(),
            decoder: DecoderKind::default(),
        }
    }
}

impl GnsConfig {
    /// Checks that the latent width is positive and that there is at least one
    /// message-passing step.
    pub fn validate(&self) -> Result<(), LayersError> {
        if self.latent == 0 {
            return Err(LayersError::Config {
                key: "latent",
                value: 0,
                reason: "must be at least 1",
            });
        }
        self.processor.validate()
    }

    /// A model with fresh weights for `f_node` node features, `f_edge` edge features and
    /// spatial dimension `dim`.
    ///
    /// # Panics
    /// If the configuration is invalid ([`GnsConfig::validate`] says why).
    pub fn init(&self, f_node: usize, f_edge: usize, dim: usize, device: &Device) -> Gns {
        if let Err(err) = self.validate() {
            panic!("invalid GNS configuration: {err}");
        }
        let (latent, hidden) = (self.latent, self.hidden_layers);
        Gns {
            encoder: Encoder::new(f_node, f_edge, latent, hidden, device),
            processor: Processor::new(self.processor, latent, hidden, device),
            decoder: Decoder::new(self.decoder, latent, hidden, dim, device),
        }
    }

    /// Exact number of parameters of the model [`GnsConfig::init`] builds, by formula.
    pub fn num_params(&self, f_node: usize, f_edge: usize, dim: usize) -> usize {
        let (latent, hidden) = (self.latent, self.hidden_layers);
        let [node, edge] = Encoder::mlp_configs(f_node, f_edge, latent, hidden);
        let (mean, cholesky) = Decoder::mlp_configs(self.decoder, latent, hidden, dim);
        node.num_params()
            + edge.num_params()
            + Processor::num_params(self.processor, latent, hidden)
            + mean.num_params()
            + cholesky.map_or(0, |c| c.num_params())
    }
}

/// Encoder, processor and decoder; built by [`GnsConfig::init`].
#[derive(Module, Debug)]
pub struct Gns {
    encoder: Encoder,
    processor: Processor,
    decoder: Decoder,
}

impl Gns {
    /// The prediction for every node of an already featurised graph. Padding edges point at
    /// a padding node, so the indices are always in bounds.
    ///
    /// # Shapes
    /// - `nodes`: `[n_node, f_node]`; `edges`: `[n_edge, f_edge]`;
    ///   `senders`, `receivers`: `[n_edge]` with values in `0..n_node`;
    ///   returns `mean [n_node, dim]` and, for a Gaussian decoder,
    ///   `cholesky [n_node, dim (dim + 1) / 2]`.
    pub fn forward(
        &self,
        nodes: Tensor<2>,
        edges: Tensor<2>,
        senders: Tensor<1, Int>,
        receivers: Tensor<1, Int>,
    ) -> GnsOutput {
        let (nodes, edges) = self.encoder.forward(nodes, edges); // [n_node, latent], [n_edge, latent]
        let nodes = self
            .processor
            .forward_nodes(nodes, edges, &senders, &receivers);
        self.decoder.forward(nodes)
    }

    /// The encoder.
    pub fn encoder(&self) -> &Encoder {
        &self.encoder
    }

    /// The processor.
    pub fn processor(&self) -> &Processor {
        &self.processor
    }

    /// The decoder.
    pub fn decoder(&self) -> &Decoder {
        &self.decoder
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{RandomGraph, host, index_tensor, max_abs_diff, randomize};
    use burn::tensor::{DType, TensorData};
    use rand::seq::SliceRandom;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn small(processor: WeightMode, decoder: DecoderKind) -> GnsConfig {
        GnsConfig {
            latent: 16,
            hidden_layers: 2,
            processor,
            decoder,
        }
    }

    fn run(model: &Gns, graph: &RandomGraph) -> GnsOutput {
        model.forward(
            graph.nodes.clone(),
            graph.edges.clone(),
            graph.senders.clone(),
            graph.receivers.clone(),
        )
    }

    #[test]
    fn config_defaults_are_gns_10_128_and_unknown_keys_fail() {
        let config: GnsConfig = serde_json::from_str("{}").unwrap();
        assert_eq!(config, GnsConfig::default());
        assert_eq!(config.latent, 128);
        assert_eq!(config.hidden_layers, 2);
        assert_eq!(config.processor, WeightMode::Independent { layers: 10 });
        assert_eq!(config.decoder, DecoderKind::Mean);
        let config: GnsConfig = serde_json::from_str(
            r#"{"latent": 64, "processor": {"kind": "mixed", "layers": 5, "repeat": 2},
                "decoder": {"kind": "gaussian"}}"#,
        )
        .unwrap();
        assert_eq!(config.processor.steps(), 10);
        assert_eq!(config.decoder, DecoderKind::Gaussian);
        let written = serde_json::to_string(&config).unwrap();
        assert_eq!(serde_json::from_str::<GnsConfig>(&written).unwrap(), config);
        assert!(serde_json::from_str::<GnsConfig>(r#"{"latnet": 64}"#).is_err());
        assert!(
            serde_json::from_str::<GnsConfig>(r#"{"decoder": {"kind": "mean", "x": 1}}"#).is_err()
        );
        let zero = GnsConfig {
            latent: 0,
            ..GnsConfig::default()
        };
        assert!(matches!(
            zero.validate(),
            Err(LayersError::Config { key: "latent", .. })
        ));
    }

    #[test]
    fn parameter_counts_match_the_formula_for_every_mode_and_decoder() {
        let device = Device::flex();
        let (f_node, f_edge, dim) = (13, 3, 2);
        let modes = [
            WeightMode::Independent { layers: 10 },
            WeightMode::Shared { steps: 10 },
            WeightMode::Mixed {
                layers: 5,
                repeat: 2,
            },
        ];
        for decoder in [DecoderKind::Mean, DecoderKind::Gaussian] {
            for processor in modes {
                let config = small(processor, decoder);
                let model = config.init(f_node, f_edge, dim, &device);
                assert_eq!(
                    config.num_params(f_node, f_edge, dim),
                    model.num_params(),
                    "{processor:?} {decoder:?}"
                );
            }
        }
        // processor parameters: shared 10 steps has 1/10 of independent 10, mixed 5x2 half
        let processor = |mode| Processor::num_params(mode, 128, 2);
        let independent = processor(modes[0]);
        assert_eq!(10 * processor(modes[1]), independent);
        assert_eq!(2 * processor(modes[2]), independent);
        // GNS-10-128 by hand: a 2-hidden-layer MLP d_in -> 128 -> 128 -> d_out has
        // (d_in + 1) 128 + 129 * 128 + 129 d_out weights and biases, plus 2 d_out LayerNorm
        let mlp = |d_in: usize, d_out: usize, norm: bool| {
            (d_in + 1) * 128 + 129 * 128 + 129 * d_out + if norm { 2 * d_out } else { 0 }
        };
        let expected = mlp(30, 128, true)
            + mlp(3, 128, true)
            + 10 * (mlp(384, 128, true) + mlp(256, 128, true))
            + mlp(128, 2, false);
        assert_eq!(GnsConfig::default().num_params(30, 3, 2), expected);
        assert_eq!(
            GnsConfig::default().init(30, 3, 2, &device).num_params(),
            expected
        );
    }

    #[test]
    fn gns_is_equivariant_under_node_and_edge_permutations() {
        let device = Device::flex();
        let (n, e, f_node, f_edge) = (30, 150, 7, 3);
        let graph = RandomGraph::new(n, e, f_node, f_edge, 4, &device);
        let mut rng = ChaCha8Rng::seed_from_u64(40);
        let mut node_perm: Vec<usize> = (0..n).collect(); // new node k is old node_perm[k]
        node_perm.shuffle(&mut rng);
        let mut edge_perm: Vec<usize> = (0..e).collect();
        edge_perm.shuffle(&mut rng);
        let mut new_label = vec![0i64; n];
        for (k, &old) in node_perm.iter().enumerate() {
            new_label[old] = k as i64;
        }
        let permuted = RandomGraph {
            nodes: graph
                .nodes
                .clone()
                .select(0, index_tensor(&as_i64(&node_perm), &device)),
            edges: graph
                .edges
                .clone()
                .select(0, index_tensor(&as_i64(&edge_perm), &device)),
            senders: relabel(&graph.senders_host, &edge_perm, &new_label, &device),
            receivers: relabel(&graph.receivers_host, &edge_perm, &new_label, &device),
            senders_host: Vec::new(),
            receivers_host: Vec::new(),
        };
        let config = small(WeightMode::Independent { layers: 3 }, DecoderKind::Gaussian);
        let model = randomize(config.init(f_node, f_edge, 2, &device), 41, None);
        let (out, out_permuted) = (run(&model, &graph), run(&model, &permuted));
        let back = |t: Tensor<2>| t.select(0, index_tensor(&as_i64(&node_perm), &device));
        let mean_gap = max_abs_diff(back(out.mean), out_permuted.mean);
        let chol_gap = max_abs_diff(back(out.cholesky.unwrap()), out_permuted.cholesky.unwrap());
        assert!(mean_gap < 1e-5 && chol_gap < 1e-5, "{mean_gap} {chol_gap}");
    }

    fn as_i64(v: &[usize]) -> Vec<i64> {
        v.iter().map(|&i| i as i64).collect()
    }

    /// Endpoints of the permuted edges, in the new node labels.
    fn relabel(
        endpoints: &[i64],
        edge_perm: &[usize],
        new_label: &[i64],
        device: &Device,
    ) -> Tensor<1, Int> {
        let v: Vec<i64> = edge_perm
            .iter()
            .map(|&old| new_label[endpoints[old] as usize])
            .collect();
        index_tensor(&v, device)
    }

    #[test]
    fn input_gradient_matches_central_differences_in_f64() {
        let device = Device::flex().autodiff();
        let (n, e, f_node, f_edge, dim) = (12, 40, 5, 3, 2);
        let graph = RandomGraph::new(n, e, f_node, f_edge, 5, &Device::flex());
        let config = small(
            WeightMode::Mixed {
                layers: 2,
                repeat: 2,
            },
            DecoderKind::Gaussian,
        );
        let model = randomize(
            config.init(f_node, f_edge, dim, &device),
            50,
            Some(DType::F64),
        );
        let f64_tensor = |v: Vec<f64>, shape: [usize; 2]| {
            Tensor::<2>::from_data(TensorData::new(v, shape), (&device, DType::F64))
        };
        let to_f64 = |t: Tensor<2>| t.into_data().convert::<f64>().try_to_vec::<f64>().unwrap();
        let nodes = to_f64(graph.nodes.clone());
        let edges = f64_tensor(to_f64(graph.edges.clone()), [e, f_edge]);
        let senders = index_tensor(&graph.senders_host, &device);
        let receivers = index_tensor(&graph.receivers_host, &device);
        let mut rng = ChaCha8Rng::seed_from_u64(51);
        let target = f64_tensor(
            (0..n * dim).map(|_| rng.random_range(-1.0..1.0)).collect(),
            [n, dim],
        );
        let mask: Vec<f64> = (0..n).map(|i| if i % 5 == 4 { 0.0 } else { 1.0 }).collect();
        let mask = Tensor::<1>::from_data(TensorData::new(mask, [n]), (&device, DType::F64));
        // a scalar loss through both decoder heads
        let loss = |x: Tensor<2>| {
            let out = model.forward(x, edges.clone(), senders.clone(), receivers.clone());
            crate::gaussian_nll(
                out.mean,
                out.cholesky.unwrap(),
                target.clone(),
                mask.clone(),
            )
        };
        let x = f64_tensor(nodes.clone(), [n, f_node]).require_grad();
        let grads = loss(x.clone()).backward();
        let grad = to_f64(x.grad(&grads).expect("input gradient"));
        let h = 1e-6;
        let mut worst = 0.0f64;
        for entry in (0..n * f_node).step_by(7) {
            let at = |delta: f64| {
                let mut v = nodes.clone();
                v[entry] += delta;
                let l: f64 = loss(f64_tensor(v, [n, f_node])).into_scalar();
                l
            };
            let numeric = (at(h) - at(-h)) / (2.0 * h);
            let error = (numeric - grad[entry]).abs() / grad[entry].abs().max(1e-3);
            worst = worst.max(error);
        }
        assert!(worst < 1e-5, "worst relative error {worst}");
    }

    #[test]
    fn zero_padding_nodes_and_edges_do_not_change_real_nodes() {
        // padding edges point at a padding node, which receives them but sends to nobody real
        let device = Device::flex();
        let (n, e) = (10, 30);
        let graph = RandomGraph::new(n, e, 4, 3, 6, &device);
        let model = randomize(
            small(WeightMode::Shared { steps: 2 }, DecoderKind::Mean).init(4, 3, 2, &device),
            60,
            None,
        );
        let out = host(run(&model, &graph).mean);
        let padded = RandomGraph {
            nodes: Tensor::cat(vec![graph.nodes.clone(), Tensor::zeros([2, 4], &device)], 0),
            edges: Tensor::cat(vec![graph.edges.clone(), Tensor::zeros([5, 3], &device)], 0),
            senders: Tensor::cat(
                vec![graph.senders.clone(), index_tensor(&[n as i64; 5], &device)],
                0,
            ),
            receivers: Tensor::cat(
                vec![
                    graph.receivers.clone(),
                    index_tensor(&[n as i64; 5], &device),
                ],
                0,
            ),
            senders_host: Vec::new(),
            receivers_host: Vec::new(),
        };
        let out_padded = host(run(&model, &padded).mean);
        let worst = out
            .iter()
            .zip(&out_padded[..out.len()])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(worst < 1e-6, "{worst}");
    }

    #[cfg(feature = "wgpu")]
    #[test]
    fn wgpu_forward_matches_flex() {
        // Mesa's software Vulkan driver in CI, a GPU elsewhere
        let gpu = Device::wgpu(burn::tensor::DeviceKind::DefaultDevice);
        let cpu = Device::flex();
        let (n, e, f_node, f_edge) = (24, 90, 6, 3);
        let graph = RandomGraph::new(n, e, f_node, f_edge, 7, &cpu);
        let config = small(
            WeightMode::Mixed {
                layers: 2,
                repeat: 2,
            },
            DecoderKind::Gaussian,
        );
        let model = randomize(config.init(f_node, f_edge, 2, &cpu), 70, None);
        let on_cpu = run(&model, &graph);
        let moved = RandomGraph {
            nodes: graph.nodes.clone().to_device(&gpu),
            edges: graph.edges.clone().to_device(&gpu),
            senders: index_tensor(&graph.senders_host, &gpu),
            receivers: index_tensor(&graph.receivers_host, &gpu),
            senders_host: Vec::new(),
            receivers_host: Vec::new(),
        };
        let on_gpu = run(&model.to_device(&gpu), &moved);
        let gap = |a: Tensor<2>, b: Tensor<2>| {
            host(a)
                .iter()
                .zip(&host(b))
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f32::max)
        };
        let mean_gap = gap(on_cpu.mean, on_gpu.mean);
        let chol_gap = gap(on_cpu.cholesky.unwrap(), on_gpu.cholesky.unwrap());
        eprintln!("GNS forward wgpu vs flex: mean {mean_gap:.2e}, cholesky {chol_gap:.2e}");
        assert!(mean_gap < 1e-4 && chol_gap < 1e-4, "{mean_gap} {chol_gap}");
    }
}
