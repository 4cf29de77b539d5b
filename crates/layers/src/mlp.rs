//! Multi-layer perceptrons with ReLU between layers and an optional output LayerNorm, the
//! building block of every GNS function (LagrangeBench `build_mlp`: `hidden_layers` Linear
//! layers of width `width`, then one to `d_out`, no activation at the end).
//!
//! The first Linear layer can be split into input blocks, one per part of a concatenated
//! input: `W [a; b] = W_a a + W_b b`. Callers then apply each block to its part (possibly on
//! fewer rows, as the processor does with node latents before gathering them onto edges),
//! sum the results and hand the sum to [`Mlp::finish`]. This gives the same function and
//! parameter count as one Linear layer on the concatenation, without `Tensor::cat`.

use burn::module::Module;
use burn::nn::{Initializer, LayerNorm, LayerNormConfig, Linear};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

/// Epsilon of every output LayerNorm (Burn's and Haiku's default), named so that the fused
/// CPU path (`fused.rs`) normalises exactly as [`burn::nn::LayerNorm`] does.
pub const LAYER_NORM_EPSILON: f64 = 1e-5;

/// The shape of an [`Mlp`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MlpConfig {
    /// Widths of the input blocks whose concatenation is the input. One block for a plain MLP.
    pub inputs: Vec<usize>,
    /// Width of the hidden layers.
    pub width: usize,
    /// Number of hidden layers (ReLU after each). 0 makes the MLP one Linear layer.
    pub hidden_layers: usize,
    /// Output width.
    pub d_out: usize,
    /// Whether a LayerNorm (with scale and offset) follows the last Linear layer.
    pub layer_norm: bool,
}

impl MlpConfig {
    /// An MLP with one input block of width `d_in` and an output LayerNorm.
    pub fn new(d_in: usize, width: usize, hidden_layers: usize, d_out: usize) -> Self {
        Self {
            inputs: vec![d_in],
            width,
            hidden_layers,
            d_out,
            layer_norm: true,
        }
    }

    /// The same MLP with its first layer split into blocks of these widths.
    pub fn with_blocks(mut self, inputs: &[usize]) -> Self {
        self.inputs = inputs.to_vec();
        self
    }

    /// The same MLP with or without the output LayerNorm.
    pub fn with_layer_norm(mut self, layer_norm: bool) -> Self {
        self.layer_norm = layer_norm;
        self
    }

    /// Total input width (the sum of the blocks).
    pub fn d_in(&self) -> usize {
        self.inputs.iter().sum()
    }

    /// Widths of the Linear layers as `(d_in, d_out)`, first to last.
    fn shapes(&self) -> Vec<(usize, usize)> {
        if self.hidden_layers == 0 {
            return vec![(self.d_in(), self.d_out)];
        }
        let mut shapes = vec![(self.d_in(), self.width)];
        shapes.extend((1..self.hidden_layers).map(|_| (self.width, self.width)));
        shapes.push((self.width, self.d_out));
        shapes
    }

    /// Number of parameters, by formula: each Linear layer `d_in * d_out + d_out` (one bias
    /// for the split first layer), plus `2 * d_out` for the LayerNorm.
    pub fn num_params(&self) -> usize {
        let linear: usize = self.shapes().iter().map(|&(i, o)| i * o + o).sum();
        linear + if self.layer_norm { 2 * self.d_out } else { 0 }
    }

    /// Builds the MLP. Weights are normal with standard deviation `1 / sqrt(fan_in)`, where
    /// `fan_in` is the full input width of the layer (also for the blocks of a split layer),
    /// and biases are zero, as in Haiku's `Linear` that LagrangeBench uses (Haiku truncates the
    /// normal at two standard deviations; Burn has no truncated normal).
    ///
    /// # Panics
    /// If there is no input block.
    pub fn init(&self, device: &Device) -> Mlp {
        assert!(
            !self.inputs.is_empty(),
            "an MLP needs at least one input block"
        );
        let shapes = self.shapes();
        let (fan_in, first_out) = shapes[0];
        let input = self
            .inputs
            .iter()
            .enumerate()
            .map(|(block, &d)| linear(d, first_out, fan_in, block == 0, device))
            .collect();
        let layers = shapes[1..]
            .iter()
            .map(|&(i, o)| linear(i, o, i, true, device))
            .collect();
        let norm = self.layer_norm.then(|| {
            LayerNormConfig::new(self.d_out)
                .with_epsilon(LAYER_NORM_EPSILON)
                .init(device)
        });
        Mlp {
            input,
            layers,
            norm,
        }
    }
}

/// A Linear layer `d_in -> d_out` initialised for a layer whose full input width is `fan_in`.
fn linear(d_in: usize, d_out: usize, fan_in: usize, bias: bool, device: &Device) -> Linear {
    let std = 1.0 / (fan_in as f64).sqrt();
    let weight = Initializer::Normal { mean: 0.0, std }.init([d_in, d_out], device);
    let bias = bias.then(|| Initializer::Zeros.init([d_out], device));
    Linear { weight, bias }
}

/// Linear layers with ReLU between them and an optional LayerNorm on the output; built by
/// [`MlpConfig::init`].
#[derive(Module, Debug)]
pub struct Mlp {
    /// The first layer, one Linear per input block; only block 0 carries the bias.
    input: Vec<Linear>,
    /// The other layers, each after a ReLU.
    layers: Vec<Linear>,
    norm: Option<LayerNorm>,
}

impl Mlp {
    /// The MLP on a single-block input.
    ///
    /// # Shapes
    /// - `x`: `[rows, d_in]`; returns `[rows, d_out]`.
    ///
    /// # Panics
    /// If the first layer is split into several blocks (use [`Mlp::block`] and
    /// [`Mlp::finish`]).
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        assert_eq!(
            self.input.len(),
            1,
            "Mlp::forward needs a single input block; this MLP has {}",
            self.input.len()
        );
        self.finish(self.input[0].forward(x))
    }

    /// The first-layer Linear of input block `i`; block 0 has the bias, the others have none.
    ///
    /// # Panics
    /// If there is no block `i`.
    pub fn block(&self, i: usize) -> &Linear {
        &self.input[i]
    }

    /// Number of input blocks.
    pub fn num_blocks(&self) -> usize {
        self.input.len()
    }

    /// The Linear layers after the first, each applied after a ReLU.
    pub fn hidden(&self) -> &[Linear] {
        &self.layers
    }

    /// The output LayerNorm (epsilon [`LAYER_NORM_EPSILON`]), if any.
    pub fn norm(&self) -> Option<&LayerNorm> {
        self.norm.as_ref()
    }

    /// The rest of the MLP after its first layer: `pre` is the first layer's output before
    /// any activation, the sum of [`Mlp::block`]`(i).forward(part_i)` over the blocks.
    ///
    /// # Shapes
    /// - `pre`: `[rows, width]` (`[rows, d_out]` without hidden layers); returns `[rows, d_out]`.
    pub fn finish(&self, pre: Tensor<2>) -> Tensor<2> {
        let x = self
            .layers
            .iter()
            .fold(pre, |x, layer| layer.forward(relu(x)));
        match &self.norm {
            Some(norm) => norm.forward(x),
            None => x,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{max_abs_diff, random_matrix};

    #[test]
    fn split_first_layer_equals_the_concatenated_input() {
        let device = Device::flex();
        device.seed(1);
        let mlp = MlpConfig::new(0, 16, 2, 5)
            .with_blocks(&[3, 4])
            .init(&device);
        let a = random_matrix(7, 3, 11, &device);
        let b = random_matrix(7, 4, 12, &device);
        let split = mlp.finish(mlp.block(0).forward(a.clone()) + mlp.block(1).forward(b.clone()));
        // the same weights stacked into one [7, 16] first layer
        let w = Tensor::cat(
            vec![mlp.block(0).weight.val(), mlp.block(1).weight.val()],
            0,
        );
        let bias = mlp.block(0).bias.as_ref().map(|b| b.val());
        let pre = burn::tensor::module::linear(Tensor::cat(vec![a, b], 1), w, bias);
        assert!(max_abs_diff(split, mlp.finish(pre)) < 1e-6);
    }

    #[test]
    fn zero_hidden_layers_is_one_linear_layer() {
        let device = Device::flex();
        device.seed(2);
        let config = MlpConfig::new(4, 99, 0, 3).with_layer_norm(false);
        let mlp = config.init(&device);
        assert_eq!(mlp.num_params(), 4 * 3 + 3);
        assert_eq!(config.num_params(), mlp.num_params());
        let x = random_matrix(5, 4, 3, &device);
        let direct = mlp.block(0).forward(x.clone());
        assert!(max_abs_diff(mlp.forward(x), direct) < 1e-7);
    }

    #[test]
    fn layer_norm_normalises_the_output_rows() {
        let device = Device::flex();
        device.seed(3);
        let mlp = MlpConfig::new(6, 32, 2, 8).init(&device);
        let y = mlp.forward(random_matrix(10, 6, 4, &device).mul_scalar(5.0));
        // fresh LayerNorm: scale 1, offset 0, so every row has mean 0 and variance 1
        let mean = y.clone().mean_dim(1).abs().max().into_scalar::<f32>();
        let var = y
            .var_bias(1)
            .sub_scalar(1.0)
            .abs()
            .max()
            .into_scalar::<f32>();
        assert!(mean < 1e-5 && var < 1e-3, "mean {mean}, variance - 1 {var}");
    }

    #[test]
    fn initial_weights_have_the_full_fan_in_scale() {
        let device = Device::flex();
        device.seed(4);
        // a split layer of 3 x 128 inputs: std 1/sqrt(384) in every block, not 1/sqrt(128)
        let mlp = MlpConfig::new(0, 128, 2, 128)
            .with_blocks(&[128, 128, 128])
            .init(&device);
        for i in 0..3 {
            let w = mlp.block(i).weight.val();
            let std = w.var(1).mean().sqrt().into_scalar::<f32>();
            assert!(
                (std * 384f32.sqrt() - 1.0).abs() < 0.05,
                "block {i}: std {std}"
            );
        }
        let bias = mlp.block(0).bias.as_ref().unwrap().val();
        assert_eq!(bias.abs().max().into_scalar::<f32>(), 0.0);
        assert!(mlp.block(1).bias.is_none() && mlp.block(2).bias.is_none());
    }
}
