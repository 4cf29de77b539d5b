//! The GNS decoder: node latents to a per-node prediction (LagrangeBench `GNS._decoder`:
//! an MLP without LayerNorm), optionally with a Gaussian covariance head.

use burn::module::Module;
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::gaussian::cholesky_len;
use crate::mlp::{Mlp, MlpConfig};

/// What the network predicts for every node (the decoder's output).
#[derive(Debug, Clone)]
pub struct GnsOutput {
    /// The mean prediction (normalised acceleration): `[n_node, dim]`.
    pub mean: Tensor<2>,
    /// For a Gaussian decoder, the raw Cholesky entries `[n_node, dim (dim + 1) / 2]` (see
    /// [`crate::gaussian`] for the layout and [`crate::gaussian_nll`] for the loss).
    pub cholesky: Option<Tensor<2>>,
}

/// What the decoder predicts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", from = "DecoderKindRepr")]
pub enum DecoderKind {
    /// A deterministic mean `[n_node, dim]` (the GNS of LagrangeBench).
    #[default]
    Mean,
    /// The mean and, from a second MLP of the same shape, the `dim (dim + 1) / 2` raw
    /// entries of a Cholesky factor per node (see [`crate::gaussian`]).
    Gaussian,
}

/// What [`DecoderKind`] reads: serde's `deny_unknown_fields` ignores unit variants, so
/// the variants are read as empty structs, which reject unknown keys.
#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum DecoderKindRepr {
    Mean {},
    Gaussian {},
}

impl From<DecoderKindRepr> for DecoderKind {
    fn from(repr: DecoderKindRepr) -> Self {
        match repr {
            DecoderKindRepr::Mean {} => Self::Mean,
            DecoderKindRepr::Gaussian {} => Self::Gaussian,
        }
    }
}

/// The mean MLP `latent -> dim` and, for [`DecoderKind::Gaussian`], the Cholesky MLP
/// `latent -> dim (dim + 1) / 2`; neither has a LayerNorm.
#[derive(Module, Debug)]
pub struct Decoder {
    mean: Mlp,
    cholesky: Option<Mlp>,
}

impl Decoder {
    /// Shapes of the mean MLP and, for a Gaussian decoder, of the Cholesky MLP.
    pub fn mlp_configs(
        kind: DecoderKind,
        latent: usize,
        hidden_layers: usize,
        dim: usize,
    ) -> (MlpConfig, Option<MlpConfig>) {
        let mlp =
            |d_out| MlpConfig::new(latent, latent, hidden_layers, d_out).with_layer_norm(false);
        let cholesky = match kind {
            DecoderKind::Mean => None,
            DecoderKind::Gaussian => Some(mlp(cholesky_len(dim))),
        };
        (mlp(dim), cholesky)
    }

    /// A decoder with fresh weights.
    pub fn new(
        kind: DecoderKind,
        latent: usize,
        hidden_layers: usize,
        dim: usize,
        device: &Device,
    ) -> Self {
        let (mean, cholesky) = Self::mlp_configs(kind, latent, hidden_layers, dim);
        Self {
            mean: mean.init(device),
            cholesky: cholesky.map(|c| c.init(device)),
        }
    }

    /// What this decoder predicts.
    pub fn kind(&self) -> DecoderKind {
        match self.cholesky {
            None => DecoderKind::Mean,
            Some(_) => DecoderKind::Gaussian,
        }
    }

    /// The prediction for every node.
    ///
    /// # Shapes
    /// - `nodes`: `[n_node, latent]`; returns `mean [n_node, dim]` and, for a Gaussian
    ///   decoder, `cholesky [n_node, dim (dim + 1) / 2]`.
    pub fn forward(&self, nodes: Tensor<2>) -> GnsOutput {
        let cholesky = self.cholesky.as_ref().map(|mlp| mlp.forward(nodes.clone()));
        GnsOutput {
            mean: self.mean.forward(nodes),
            cholesky,
        }
    }
}
