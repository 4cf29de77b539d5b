//! The GNS encoder: independent MLPs that lift node and edge features to the latent size
//! (LagrangeBench `GNS._encoder`).

use burn::module::Module;
use burn::tensor::{Device, Tensor};

use crate::mlp::{Mlp, MlpConfig};

/// Node MLP `f_node -> latent` and edge MLP `f_edge -> latent`, both ending in a LayerNorm.
#[derive(Module, Debug)]
pub struct Encoder {
    node: Mlp,
    edge: Mlp,
}

impl Encoder {
    /// Shapes of the node and edge MLPs.
    pub fn mlp_configs(
        f_node: usize,
        f_edge: usize,
        latent: usize,
        hidden_layers: usize,
    ) -> [MlpConfig; 2] {
        [
            MlpConfig::new(f_node, latent, hidden_layers, latent),
            MlpConfig::new(f_edge, latent, hidden_layers, latent),
        ]
    }

    /// The node MLP `f_node -> latent`.
    pub fn node_mlp(&self) -> &Mlp {
        &self.node
    }

    /// The edge MLP `f_edge -> latent`.
    pub fn edge_mlp(&self) -> &Mlp {
        &self.edge
    }

    /// An encoder with fresh weights.
    pub fn new(
        f_node: usize,
        f_edge: usize,
        latent: usize,
        hidden_layers: usize,
        device: &Device,
    ) -> Self {
        let [node, edge] = Self::mlp_configs(f_node, f_edge, latent, hidden_layers);
        Self {
            node: node.init(device),
            edge: edge.init(device),
        }
    }

    /// Node and edge latents.
    ///
    /// # Shapes
    /// - `nodes`: `[n_node, f_node]`; `edges`: `[n_edge, f_edge]`;
    ///   returns `([n_node, latent], [n_edge, latent])`.
    pub fn forward(&self, nodes: Tensor<2>, edges: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        (self.node.forward(nodes), self.edge.forward(edges))
    }
}
