//! The GNS processor: message-passing steps with residuals on nodes and edges
//! (Sanchez-Gonzalez et al. 2020, sec. 2; LagrangeBench `GNS._processor`).
//!
//! One step, with node latents `h [n_node, latent]` and edge latents `e [n_edge, latent]`:
//! `e' = MLP_e([e, h_s, h_r])`, `agg_i = sum of e' over the edges received by i`,
//! `h' = MLP_n([h, agg])`, then `h + h'` and `e + e'`.
//!
//! The first layer of `MLP_e` is split into three blocks and the node blocks are applied
//! before the gather: `W [e; h_s; h_r] = W_e e + (W_s h)[senders] + (W_r h)[receivers]`. The
//! two node projections run on `n_node` rows instead of `n_edge`, and there is no
//! `Tensor::cat` (docs/build.md: 1.4x faster on flex). `MLP_n` is split the same
//! way into `W_h h + W_a agg`.

use burn::module::Module;
use burn::tensor::{Device, Int, Tensor};
use serde::{Deserialize, Serialize};

use crate::aggregate::aggregate;
use crate::error::LayersError;
use crate::mlp::{Mlp, MlpConfig};

/// How the message-passing steps share weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum WeightMode {
    /// One layer's weights applied `steps` times.
    Shared {
        /// Number of message-passing steps.
        steps: usize,
    },
    /// `layers` steps, each with its own weights (LagrangeBench GNS-10-128: 10).
    Independent {
        /// Number of message-passing steps.
        layers: usize,
    },
    /// `layers` layers with their own weights, each applied `repeat` times in a row
    /// (`layers * repeat` steps).
    Mixed {
        /// Number of distinct layers.
        layers: usize,
        /// Consecutive applications of each layer.
        repeat: usize,
    },
}

impl Default for WeightMode {
    /// `independent { layers: 10 }`, LagrangeBench's GNS-10-128.
    fn default() -> Self {
        Self::Independent { layers: 10 }
    }
}

impl WeightMode {
    /// Number of layers with their own weights.
    pub fn layers(&self) -> usize {
        match *self {
            Self::Shared { .. } => 1,
            Self::Independent { layers } | Self::Mixed { layers, .. } => layers,
        }
    }

    /// Consecutive applications of each layer.
    pub fn repeat(&self) -> usize {
        match *self {
            Self::Shared { steps } => steps,
            Self::Independent { .. } => 1,
            Self::Mixed { repeat, .. } => repeat,
        }
    }

    /// Number of message-passing steps.
    pub fn steps(&self) -> usize {
        self.layers() * self.repeat()
    }

    /// Checks that there is at least one step.
    pub fn validate(&self) -> Result<(), LayersError> {
        let at_least_one = |key, value| {
            if value == 0 {
                Err(LayersError::Config {
                    key,
                    value,
                    reason: "needs at least one message-passing step",
                })
            } else {
                Ok(())
            }
        };
        match *self {
            Self::Shared { steps } => at_least_one("processor.steps", steps),
            Self::Independent { layers } => at_least_one("processor.layers", layers),
            Self::Mixed { layers, repeat } => {
                at_least_one("processor.layers", layers)?;
                at_least_one("processor.repeat", repeat)
            }
        }
    }
}

/// The two MLPs of one message-passing step.
#[derive(Module, Debug)]
pub struct InteractionLayer {
    /// First layer in blocks `[edge, sender, receiver]`.
    edge_mlp: Mlp,
    /// First layer in blocks `[node, aggregated messages]`.
    node_mlp: Mlp,
}

impl InteractionLayer {
    /// Shape of the edge MLP: input blocks `[edge, sender, receiver]` of width `latent`.
    pub fn edge_mlp_config(latent: usize, hidden_layers: usize) -> MlpConfig {
        MlpConfig::new(0, latent, hidden_layers, latent).with_blocks(&[latent; 3])
    }

    /// Shape of the node MLP: input blocks `[node, aggregated messages]` of width `latent`.
    pub fn node_mlp_config(latent: usize, hidden_layers: usize) -> MlpConfig {
        MlpConfig::new(0, latent, hidden_layers, latent).with_blocks(&[latent; 2])
    }

    /// A layer with fresh weights; both MLPs end in a LayerNorm.
    pub fn new(latent: usize, hidden_layers: usize, device: &Device) -> Self {
        Self {
            edge_mlp: Self::edge_mlp_config(latent, hidden_layers).init(device),
            node_mlp: Self::node_mlp_config(latent, hidden_layers).init(device),
        }
    }

    /// The edge MLP; its first layer has the blocks `[edge, sender, receiver]`.
    pub fn edge_mlp(&self) -> &Mlp {
        &self.edge_mlp
    }

    /// The node MLP; its first layer has the blocks `[node, aggregated messages]`.
    pub fn node_mlp(&self) -> &Mlp {
        &self.node_mlp
    }

    /// One message-passing step with residuals: returns `(h + h', e + e')`.
    ///
    /// # Shapes
    /// - `nodes`: `[n_node, latent]`; `edges`: `[n_edge, latent]`;
    ///   `senders`, `receivers`: `[n_edge]` with values in `0..n_node`;
    ///   returns `([n_node, latent], [n_edge, latent])`.
    pub fn forward(
        &self,
        nodes: Tensor<2>,
        edges: Tensor<2>,
        senders: &Tensor<1, Int>,
        receivers: &Tensor<1, Int>,
    ) -> (Tensor<2>, Tensor<2>) {
        let messages = self.messages(&nodes, edges.clone(), senders, receivers);
        let nodes = self.update_nodes(nodes, messages.clone(), receivers);
        (nodes, edges + messages)
    }

    /// The edge update `e' = MLP_e([e, h_s, h_r])`, without the residual.
    ///
    /// # Shapes
    /// - `nodes`: `[n_node, latent]`; `edges`: `[n_edge, latent]`;
    ///   `senders`, `receivers`: `[n_edge]`; returns `[n_edge, latent]`.
    pub fn messages(
        &self,
        nodes: &Tensor<2>,
        edges: Tensor<2>,
        senders: &Tensor<1, Int>,
        receivers: &Tensor<1, Int>,
    ) -> Tensor<2> {
        let mlp = &self.edge_mlp;
        let from_senders = mlp
            .block(1)
            .forward(nodes.clone())
            .select(0, senders.clone());
        let from_receivers = mlp
            .block(2)
            .forward(nodes.clone())
            .select(0, receivers.clone());
        mlp.finish(mlp.block(0).forward(edges) + from_senders + from_receivers) // [n_edge, latent]
    }

    /// The node update with its residual, `h + MLP_n([h, agg])`, where `agg` sums `messages`
    /// over the edges each node receives.
    ///
    /// # Shapes
    /// - `nodes`: `[n_node, latent]`; `messages`: `[n_edge, latent]`; `receivers`:
    ///   `[n_edge]`; returns `[n_node, latent]`.
    pub fn update_nodes(
        &self,
        nodes: Tensor<2>,
        messages: Tensor<2>,
        receivers: &Tensor<1, Int>,
    ) -> Tensor<2> {
        let [n_node, _] = nodes.dims();
        let agg = aggregate(messages, receivers.clone(), n_node); // [n_node, latent]
        let mlp = &self.node_mlp;
        let update = mlp.finish(mlp.block(0).forward(nodes.clone()) + mlp.block(1).forward(agg));
        nodes + update
    }
}

/// Message-passing layers applied in the order a [`WeightMode`] gives.
#[derive(Module, Debug)]
pub struct Processor {
    layers: Vec<InteractionLayer>,
    /// Consecutive applications of each layer.
    repeat: usize,
}

impl Processor {
    /// A processor with fresh weights.
    ///
    /// # Panics
    /// If `mode` has no step ([`WeightMode::validate`]).
    pub fn new(mode: WeightMode, latent: usize, hidden_layers: usize, device: &Device) -> Self {
        if let Err(err) = mode.validate() {
            panic!("invalid processor: {err}");
        }
        let layers = (0..mode.layers())
            .map(|_| InteractionLayer::new(latent, hidden_layers, device))
            .collect();
        Self::from_layers(layers, mode.repeat())
    }

    /// A processor that applies each of `layers` `repeat` times in a row.
    ///
    /// # Panics
    /// If `layers` is empty or `repeat` is 0.
    pub fn from_layers(layers: Vec<InteractionLayer>, repeat: usize) -> Self {
        assert!(
            !layers.is_empty() && repeat > 0,
            "a processor needs at least one step"
        );
        Self { layers, repeat }
    }

    /// Number of parameters of a processor, by formula.
    pub fn num_params(mode: WeightMode, latent: usize, hidden_layers: usize) -> usize {
        let layer = InteractionLayer::edge_mlp_config(latent, hidden_layers).num_params()
            + InteractionLayer::node_mlp_config(latent, hidden_layers).num_params();
        mode.layers() * layer
    }

    /// The layers with their own weights.
    pub fn layers(&self) -> &[InteractionLayer] {
        &self.layers
    }

    /// Consecutive applications of each layer.
    pub fn repeat(&self) -> usize {
        self.repeat
    }

    /// The layer of every step, in order.
    fn schedule(&self) -> impl Iterator<Item = &InteractionLayer> {
        self.layers
            .iter()
            .flat_map(|layer| std::iter::repeat_n(layer, self.repeat))
    }

    /// All message-passing steps.
    ///
    /// # Shapes
    /// - `nodes`: `[n_node, latent]`; `edges`: `[n_edge, latent]`;
    ///   `senders`, `receivers`: `[n_edge]` with values in `0..n_node`;
    ///   returns `([n_node, latent], [n_edge, latent])`.
    pub fn forward(
        &self,
        nodes: Tensor<2>,
        edges: Tensor<2>,
        senders: &Tensor<1, Int>,
        receivers: &Tensor<1, Int>,
    ) -> (Tensor<2>, Tensor<2>) {
        self.schedule()
            .fold((nodes, edges), |(nodes, edges), layer| {
                layer.forward(nodes, edges, senders, receivers)
            })
    }

    /// All message-passing steps, returning the node latents only: the same as
    /// [`Processor::forward`]`.0`, without the last edge residual nobody reads.
    ///
    /// # Shapes
    /// - as [`Processor::forward`]; returns `[n_node, latent]`.
    pub fn forward_nodes(
        &self,
        nodes: Tensor<2>,
        edges: Tensor<2>,
        senders: &Tensor<1, Int>,
        receivers: &Tensor<1, Int>,
    ) -> Tensor<2> {
        let steps = self.layers.len() * self.repeat;
        let (mut nodes, mut edges) = (nodes, edges);
        for (step, layer) in self.schedule().enumerate() {
            let messages = layer.messages(&nodes, edges.clone(), senders, receivers);
            if step + 1 == steps {
                return layer.update_nodes(nodes, messages, receivers);
            }
            nodes = layer.update_nodes(nodes, messages.clone(), receivers);
            edges = edges + messages;
        }
        unreachable!("a processor has at least one step")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{RandomGraph, max_abs_diff, randomize};

    #[test]
    fn weight_mode_reads_its_three_kinds() {
        let read = |s: &str| serde_json::from_str::<WeightMode>(s);
        assert_eq!(
            read(r#"{"kind": "shared", "steps": 4}"#).unwrap(),
            WeightMode::Shared { steps: 4 }
        );
        assert_eq!(
            read(r#"{"kind": "independent", "layers": 10}"#).unwrap(),
            WeightMode::Independent { layers: 10 }
        );
        let mixed = read(r#"{"kind": "mixed", "layers": 5, "repeat": 2}"#).unwrap();
        assert_eq!(
            mixed,
            WeightMode::Mixed {
                layers: 5,
                repeat: 2
            }
        );
        assert_eq!((mixed.layers(), mixed.repeat(), mixed.steps()), (5, 2, 10));
        assert!(read(r#"{"kind": "shared", "steps": 4, "layers": 2}"#).is_err());
        assert!(read(r#"{"kind": "recurrent", "steps": 4}"#).is_err());
        let zero = WeightMode::Mixed {
            layers: 3,
            repeat: 0,
        };
        assert!(matches!(
            zero.validate(),
            Err(LayersError::Config {
                key: "processor.repeat",
                ..
            })
        ));
    }

    fn run(processor: &Processor, graph: &RandomGraph) -> (Tensor<2>, Tensor<2>) {
        processor.forward(
            graph.nodes.clone(),
            graph.edges.clone(),
            &graph.senders,
            &graph.receivers,
        )
    }

    #[test]
    fn shared_weights_apply_the_same_layer_every_step() {
        let device = Device::flex();
        let graph = RandomGraph::new(20, 80, 8, 8, 1, &device);
        let shared = randomize(
            Processor::new(WeightMode::Shared { steps: 3 }, 8, 2, &device),
            7,
            None,
        );
        assert_eq!(shared.layers().len(), 1);
        let layer = &shared.layers()[0];
        let (mut nodes, mut edges) = (graph.nodes.clone(), graph.edges.clone());
        for _ in 0..3 {
            (nodes, edges) = layer.forward(nodes, edges, &graph.senders, &graph.receivers);
        }
        let (out_nodes, out_edges) = run(&shared, &graph);
        assert!(max_abs_diff(out_nodes, nodes.clone()) < 1e-6);
        assert!(max_abs_diff(out_edges, edges) < 1e-6);
        let nodes_only = shared.forward_nodes(
            graph.nodes.clone(),
            graph.edges.clone(),
            &graph.senders,
            &graph.receivers,
        );
        assert!(max_abs_diff(nodes_only, nodes) < 1e-6);
    }

    #[test]
    fn mixed_with_one_layer_equals_shared_and_independent_differs() {
        let device = Device::flex();
        let graph = RandomGraph::new(20, 80, 8, 8, 2, &device);
        let shared = randomize(
            Processor::new(WeightMode::Shared { steps: 4 }, 8, 2, &device),
            8,
            None,
        );
        let mixed = Processor::new(
            WeightMode::Mixed {
                layers: 1,
                repeat: 4,
            },
            8,
            2,
            &device,
        )
        .load_record(shared.clone().into_record());
        assert!(max_abs_diff(run(&mixed, &graph).0, run(&shared, &graph).0) < 1e-6);

        // four independent layers, the first one with the shared weights
        let others = randomize(
            Processor::new(WeightMode::Independent { layers: 4 }, 8, 2, &device),
            9,
            None,
        );
        let independent = Processor::from_layers(
            std::iter::once(shared.layers()[0].clone())
                .chain(others.layers()[1..].iter().cloned())
                .collect(),
            1,
        );
        let gap = max_abs_diff(run(&independent, &graph).0, run(&shared, &graph).0);
        assert!(gap > 1e-2, "independent layers should differ: {gap}");
    }

    #[test]
    fn mixed_applies_each_layer_repeat_times_in_a_row() {
        let device = Device::flex();
        let graph = RandomGraph::new(15, 50, 8, 8, 3, &device);
        let mixed = randomize(
            Processor::new(
                WeightMode::Mixed {
                    layers: 2,
                    repeat: 2,
                },
                8,
                1,
                &device,
            ),
            10,
            None,
        );
        let [a, b] = mixed.layers() else {
            panic!("two layers expected")
        };
        let (mut nodes, mut edges) = (graph.nodes.clone(), graph.edges.clone());
        for layer in [a, a, b, b] {
            (nodes, edges) = layer.forward(nodes, edges, &graph.senders, &graph.receivers);
        }
        assert!(max_abs_diff(run(&mixed, &graph).0, nodes) < 1e-6);
    }
}
