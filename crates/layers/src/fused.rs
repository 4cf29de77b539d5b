//! A fused inference path for the encoder and processor on the CPU.
//!
//! Burn's CPU backend runs the network one tensor operation at a time: every Linear layer,
//! bias, ReLU, LayerNorm, gather and residual reads and writes a whole `[n_edge, latent]`
//! tensor (10 MB for GNS-10-128 on 3,200 particles), allocated afresh. Most of a rollout
//! step is then memory traffic and page faults around the three edge-sized matrix products
//! of each message-passing step. This module computes the same function tile by tile, so
//! that a tile's intermediate results stay in the core's cache:
//!
//! 1. the edges are sorted by receiver (a counting sort), and the nodes are cut into chunks
//!    whose incoming edges are contiguous and number about [`EDGE_TILE`](crate::fused::EDGE_TILE);
//! 2. per step, the node projections of the split first edge layer, `P = h [W_s | W_r]`,
//!    are computed once for all nodes (as in [`crate::processor`]);
//! 3. each chunk then, on its own thread, gathers `b + P_s[senders] + P_r[receivers]`, adds
//!    `e W_e`, runs the rest of the edge MLP and its LayerNorm, adds the edge residual, sums
//!    the messages of its receivers and runs the node MLP and the node residual. A chunk only
//!    writes its own nodes and edges and only reads `P` of others, so the chunks are
//!    independent, and the result does not depend on the number of threads.
//!
//! Matrix products go to the `gemm` crate (the kernels Burn's flex backend uses, AVX-512
//! when the CPU has it) on the calling thread; rayon spreads the chunks over the cores.
//!
//! Only edges `0..n_edge` are read, so padding edges (which point at the padding node) are
//! skipped: the latents of real nodes are those of [`Gns::forward`] up to rounding, those of
//! padding nodes are not. There is no autodiff: this is for rollouts, not training.

use burn::nn::{LayerNorm, Linear};
use burn::tensor::{Device, Tensor, TensorData};
use rayon::prelude::*;

use crate::decoder::GnsOutput;
use crate::gns::Gns;
use crate::mlp::{LAYER_NORM_EPSILON, Mlp};
use crate::simd::{Simd, gemm_into, host_values, lane_sum, simd_dispatch, split_rows};

/// Incoming edges a chunk aims at (a chunk has at least one node, so a node with more edges
/// makes a larger chunk). At 512 edges and latent 128 a chunk's buffers take 256 KB each.
pub const EDGE_TILE: usize = 512;

/// Most nodes in one chunk, so that nodes without edges do not make one huge chunk.
pub const NODE_TILE: usize = 256;

/// Whether the fused path can run a model on `device`: the flex CPU backend, with or
/// without autodiff (the fused path tracks no gradients either way).
pub fn supports(device: &Device) -> bool {
    // Device equality ignores the autodiff flag
    *device == Device::flex()
}

/// `dst[m, n] += lhs[m, k] rhs[k, n]`, row-major, on the calling thread.
///
/// # Panics
/// If a slice is shorter than its matrix.
fn matmul_add(dst: &mut [f32], lhs: &[f32], rhs: &[f32], m: usize, k: usize, n: usize) {
    gemm_into(
        dst,
        lhs,
        false,
        rhs,
        false,
        [m, k, n],
        true,
        gemm::Parallelism::None,
    );
}

/// Copies `bias` into each of the first `rows` rows of `dst`.
#[inline(always)]
fn fill_rows(dst: &mut [f32], bias: &[f32], rows: usize) {
    for row in dst[..rows * bias.len()].chunks_exact_mut(bias.len()) {
        row.copy_from_slice(bias);
    }
}

#[inline(always)]
fn relu_in_place(x: &mut [f32]) {
    for v in x {
        *v = v.max(0.0);
    }
}

simd_dispatch!(
    /// [`FusedGns::encode_chunk`] with the widest vectors the CPU has.
    encode_chunk => FusedGns, encode_chunk(layout: &Layout, inputs: &Inputs<'_>, s: &mut Scratch, chunk: Chunk<'_>)
);

simd_dispatch!(
    /// [`Step::chunk`] with the widest vectors the CPU has.
    step_chunk => Step<'_>, chunk(s: &mut Scratch, chunk: Chunk<'_>)
);

/// A Linear layer on the host: `y = x W + b` with `W` row-major `[d_in, d_out]` (Burn's
/// layout) and a zero bias where the layer has none.
struct Dense {
    weight: Vec<f32>,
    bias: Vec<f32>,
    d_in: usize,
    d_out: usize,
}

impl Dense {
    fn new(linear: &Linear) -> Self {
        let [d_in, d_out] = linear.weight.dims();
        Self {
            weight: host_values(linear.weight.val()),
            bias: linear
                .bias
                .as_ref()
                .map_or_else(|| vec![0.0; d_out], |b| host_values(b.val())),
            d_in,
            d_out,
        }
    }
}

/// A LayerNorm on the host, with Burn's formula: biased variance, epsilon inside the root.
struct Norm {
    gamma: Vec<f32>,
    beta: Vec<f32>,
}

impl Norm {
    fn new(norm: &LayerNorm) -> Self {
        let gamma = host_values(norm.gamma.val());
        let beta = norm
            .beta
            .as_ref()
            .map_or_else(|| vec![0.0; gamma.len()], |b| host_values(b.val()));
        Self { gamma, beta }
    }

    #[inline(always)]
    fn apply(&self, x: &mut [f32], rows: usize) {
        let d = self.gamma.len();
        let eps = LAYER_NORM_EPSILON as f32;
        for row in x[..rows * d].chunks_exact_mut(d) {
            let mean = lane_sum(row, |v| v) / d as f32;
            let var = lane_sum(row, |v| (v - mean) * (v - mean)) / d as f32;
            let inv = 1.0 / (var + eps).sqrt();
            for ((v, g), b) in row.iter_mut().zip(&self.gamma).zip(&self.beta) {
                *v = (*v - mean) * inv * g + b;
            }
        }
    }
}

/// An [`Mlp`] on the host: the first layer in its input blocks, the rest as dense layers.
struct FusedMlp {
    input: Vec<Dense>,
    hidden: Vec<Dense>,
    norm: Option<Norm>,
}

impl FusedMlp {
    fn new(mlp: &Mlp) -> Self {
        Self {
            input: (0..mlp.num_blocks())
                .map(|i| Dense::new(mlp.block(i)))
                .collect(),
            hidden: mlp.hidden().iter().map(Dense::new).collect(),
            norm: mlp.norm().map(Norm::new),
        }
    }

    /// Width of the first layer's output.
    fn width(&self) -> usize {
        self.input[0].d_out
    }

    fn d_out(&self) -> usize {
        self.hidden.last().map_or(self.width(), |l| l.d_out)
    }

    /// Widest output of any layer, the row size scratch buffers need.
    fn max_width(&self) -> usize {
        self.hidden
            .iter()
            .map(|l| l.d_out)
            .fold(self.width(), usize::max)
    }

    /// `pre[rows, width] = bias`, the start of the first layer.
    #[inline(always)]
    fn start(&self, pre: &mut [f32], rows: usize) {
        fill_rows(pre, &self.input[0].bias, rows);
    }

    /// `pre += x W_block`, one input block of the first layer.
    #[inline(always)]
    fn add_block(&self, block: usize, pre: &mut [f32], x: &[f32], rows: usize) {
        let l = &self.input[block];
        matmul_add(pre, x, &l.weight, rows, l.d_in, l.d_out);
    }

    /// The rest of the MLP after the first layer's pre-activation in `a`: the output
    /// `[rows, d_out]` ends in `a`; `b` is scratch.
    #[inline(always)]
    fn finish(&self, rows: usize, a: &mut Vec<f32>, b: &mut Vec<f32>) {
        for layer in &self.hidden {
            relu_in_place(&mut a[..rows * layer.d_in]);
            fill_rows(b, &layer.bias, rows);
            matmul_add(b, a, &layer.weight, rows, layer.d_in, layer.d_out);
            std::mem::swap(a, b);
        }
        if let Some(norm) = &self.norm {
            norm.apply(a, rows);
        }
    }
}

/// One message-passing step's weights on the host.
struct FusedLayer {
    edge: FusedMlp,
    node: FusedMlp,
    /// `[W_s | W_r]`, `[latent, 2 width]` row-major: both node blocks of the edge MLP's
    /// first layer in one matrix, so one product gives both projections.
    sender_receiver: Vec<f32>,
}

impl FusedLayer {
    fn new(edge_mlp: &Mlp, node_mlp: &Mlp) -> Self {
        let edge = FusedMlp::new(edge_mlp);
        let (ws, wr) = (&edge.input[1], &edge.input[2]);
        let width = edge.width();
        let mut sender_receiver = vec![0.0; ws.d_in * 2 * width];
        for (k, row) in sender_receiver.chunks_exact_mut(2 * width).enumerate() {
            row[..width].copy_from_slice(&ws.weight[k * width..(k + 1) * width]);
            row[width..].copy_from_slice(&wr.weight[k * width..(k + 1) * width]);
        }
        Self {
            edge,
            node: FusedMlp::new(node_mlp),
            sender_receiver,
        }
    }

    /// `projections = h [W_s | W_r]`, `[n_node, 2 width]`: every node's sender and receiver
    /// projections, computed once per step before the chunks gather them.
    fn project(&self, h: &[f32], latent: usize, projections: &mut Vec<f32>) {
        let width = self.edge.width();
        let n_node = h.len() / latent;
        projections.clear();
        projections.resize(n_node * 2 * width, 0.0);
        projections
            .par_chunks_mut(NODE_TILE * 2 * width)
            .zip(h.par_chunks(NODE_TILE * latent))
            .for_each(|(p, h)| {
                let rows = h.len() / latent;
                matmul_add(p, h, &self.sender_receiver, rows, latent, 2 * width);
            });
    }
}

/// Per-thread scratch rows, grown on demand and reused across chunks.
#[derive(Default)]
struct Scratch {
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
    agg: Vec<f32>,
}

impl Scratch {
    #[inline(always)]
    fn reserve(&mut self, len: usize) {
        for buf in [&mut self.a, &mut self.b, &mut self.c, &mut self.agg] {
            if buf.len() < len {
                buf.resize(len, 0.0);
            }
        }
    }
}

/// Edges sorted by receiver, and the nodes cut into chunks of contiguous incoming edges.
struct Layout {
    /// `order[j]` is the original index of the `j`-th sorted edge.
    order: Vec<usize>,
    senders: Vec<usize>,
    receivers: Vec<usize>,
    /// `offsets[i]..offsets[i + 1]`: the sorted edges node `i` receives, `[n_node + 1]`.
    offsets: Vec<usize>,
    /// `[first node, end node)` of each chunk.
    chunks: Vec<(usize, usize)>,
}

impl Layout {
    fn new(n_node: usize, senders: &[i32], receivers: &[i32]) -> Self {
        let index = |v: i32| -> usize {
            let i = usize::try_from(v).unwrap_or(usize::MAX);
            assert!(i < n_node, "edge index {v} out of 0..{n_node}");
            i
        };
        let mut offsets = vec![0usize; n_node + 1];
        for &r in receivers {
            offsets[index(r) + 1] += 1;
        }
        for i in 0..n_node {
            offsets[i + 1] += offsets[i];
        }
        let mut next = offsets.clone();
        let mut order = vec![0usize; receivers.len()];
        for (e, &r) in receivers.iter().enumerate() {
            let r = r as usize;
            order[next[r]] = e;
            next[r] += 1;
        }
        let senders: Vec<usize> = order.iter().map(|&e| index(senders[e])).collect();
        let receivers: Vec<usize> = order.iter().map(|&e| receivers[e] as usize).collect();
        let mut chunks = Vec::new();
        let mut start = 0;
        while start < n_node {
            let mut end = start + 1;
            while end < n_node
                && end - start < NODE_TILE
                && offsets[end + 1] - offsets[start] <= EDGE_TILE
            {
                end += 1;
            }
            chunks.push((start, end));
            start = end;
        }
        Self {
            order,
            senders,
            receivers,
            offsets,
            chunks,
        }
    }

    /// Largest number of edges or nodes in one chunk.
    fn max_rows(&self) -> usize {
        self.chunks
            .iter()
            .map(|&(s, e)| (self.offsets[e] - self.offsets[s]).max(e - s))
            .max()
            .unwrap_or(0)
    }

    /// Each chunk with its rows of the node latents `h` and the sorted edge latents `e`
    /// (both `latent` columns wide).
    fn split<'a>(&self, h: &'a mut [f32], e: &'a mut [f32], latent: usize) -> Vec<Chunk<'a>> {
        let nodes = split_rows(h, self.chunks.iter().copied(), latent);
        let edge_ranges = self
            .chunks
            .iter()
            .map(|&(s, t)| (self.offsets[s], self.offsets[t]));
        let edges = split_rows(e, edge_ranges, latent);
        nodes
            .into_iter()
            .zip(edges)
            .zip(&self.chunks)
            .map(|((h, e), &(n0, n1))| Chunk { n0, n1, h, e })
            .collect()
    }
}

/// The featurised inputs of [`FusedGns::latents`].
struct Inputs<'a> {
    /// `[n_node, f_node]`.
    nodes: &'a [f32],
    /// `[n_edge, f_edge]`, in the original edge order.
    edges: &'a [f32],
    f_node: usize,
    f_edge: usize,
}

/// One chunk's rows: nodes `n0..n1`, their latents and those of the edges they receive.
struct Chunk<'a> {
    n0: usize,
    n1: usize,
    /// `[n1 - n0, latent]`.
    h: &'a mut [f32],
    /// `[incoming edges, latent]`, sorted by receiver.
    e: &'a mut [f32],
}

/// What every chunk of one message-passing step reads.
struct Step<'a> {
    layer: &'a FusedLayer,
    layout: &'a Layout,
    /// `h [W_s | W_r]` of every node, `[n_node, 2 width]`.
    projections: &'a [f32],
    latent: usize,
    /// The last step, whose edge residual nobody reads.
    last: bool,
}

impl Step<'_> {
    /// The step on one chunk: edge MLP, edge residual, aggregation, node MLP, node residual.
    #[inline(always)]
    fn chunk(&self, s: &mut Scratch, chunk: Chunk) {
        let Chunk { n0, n1, h, e } = chunk;
        let (layout, latent) = (self.layout, self.latent);
        let edge = &self.layer.edge;
        let width = edge.width();
        let (e0, e1) = (layout.offsets[n0], layout.offsets[n1]);
        let (ne, nn) = (e1 - e0, n1 - n0);
        // edge MLP: b + P_s[senders] + P_r[receivers] + e W_e
        let bias = &edge.input[0].bias;
        for (t, row) in s.a[..ne * width].chunks_exact_mut(width).enumerate() {
            let ps = layout.senders[e0 + t] * 2 * width;
            let pr = layout.receivers[e0 + t] * 2 * width + width;
            let (ps, pr) = (
                &self.projections[ps..ps + width],
                &self.projections[pr..pr + width],
            );
            for (((o, b), s), r) in row.iter_mut().zip(bias).zip(ps).zip(pr) {
                *o = b + s + r;
            }
        }
        edge.add_block(0, &mut s.a, e, ne);
        edge.finish(ne, &mut s.a, &mut s.b);
        let messages = &s.a[..ne * latent];
        // sum onto the receivers, which are this chunk's nodes in order
        let agg = &mut s.agg[..nn * latent];
        agg.fill(0.0);
        for (t, m) in messages.chunks_exact(latent).enumerate() {
            let r = layout.receivers[e0 + t] - n0;
            for (a, v) in agg[r * latent..(r + 1) * latent].iter_mut().zip(m) {
                *a += v;
            }
        }
        if !self.last {
            for (x, m) in e.iter_mut().zip(messages) {
                *x += m;
            }
        }
        // node MLP on [h, agg] and the node residual
        let node = &self.layer.node;
        node.start(&mut s.c, nn);
        node.add_block(0, &mut s.c, h, nn);
        node.add_block(1, &mut s.c, &s.agg, nn);
        node.finish(nn, &mut s.c, &mut s.b);
        for (x, u) in h.iter_mut().zip(&s.c) {
            *x += u;
        }
    }
}

/// The encoder and processor of a [`Gns`] with their weights on the host, for the fused CPU
/// path (module docs). Built once per rollout from the model it mirrors.
pub struct FusedGns {
    node_encoder: FusedMlp,
    edge_encoder: FusedMlp,
    layers: Vec<FusedLayer>,
    repeat: usize,
    latent: usize,
    /// Vector extension of the element-wise loops (the widest the CPU has).
    simd: Simd,
}

impl FusedGns {
    /// Copies the encoder and processor weights of `model` to the host.
    pub fn new(model: &Gns) -> Self {
        let encoder = model.encoder();
        let processor = model.processor();
        let node_encoder = FusedMlp::new(encoder.node_mlp());
        let latent = node_encoder.d_out();
        Self {
            node_encoder,
            edge_encoder: FusedMlp::new(encoder.edge_mlp()),
            layers: processor
                .layers()
                .iter()
                .map(|l| FusedLayer::new(l.edge_mlp(), l.node_mlp()))
                .collect(),
            repeat: processor.repeat(),
            latent,
            simd: Simd::detect(),
        }
    }

    /// Widest row any MLP writes.
    fn max_width(&self) -> usize {
        self.layers
            .iter()
            .flat_map(|l| [l.edge.max_width(), l.node.max_width()])
            .chain([
                self.node_encoder.max_width(),
                self.edge_encoder.max_width(),
                self.edge_encoder.input[0].d_in,
            ])
            .fold(self.latent, usize::max)
    }

    /// Node latents after the encoder and every message-passing step; only the edges given
    /// are read (pass the real ones).
    ///
    /// # Shapes
    /// - `nodes`: `[n_node, f_node]` row-major; `edges`: at least `[n_edge, f_edge]`;
    ///   `senders`, `receivers`: `[n_edge]` with values in `0..n_node`;
    ///   returns `[n_node, latent]`.
    ///
    /// # Panics
    /// If an index is out of range or a slice does not fit its shape.
    pub fn latents(
        &self,
        nodes: &[f32],
        edges: &[f32],
        senders: &[i32],
        receivers: &[i32],
    ) -> Vec<f32> {
        let f_node = self.node_encoder.input[0].d_in;
        let f_edge = self.edge_encoder.input[0].d_in;
        assert_eq!(
            nodes.len() % f_node,
            0,
            "nodes are rows of {f_node} features"
        );
        assert_eq!(senders.len(), receivers.len(), "one sender per receiver");
        let n_node = nodes.len() / f_node;
        let n_edge = senders.len();
        assert!(
            edges.len() >= n_edge * f_edge,
            "{n_edge} edges of {f_edge} features need {} values, got {}",
            n_edge * f_edge,
            edges.len()
        );
        let latent = self.latent;
        let layout = Layout::new(n_node, senders, receivers);
        // every buffer of a chunk holds its widest rows
        let scratch = layout.max_rows() * self.max_width();

        // encoder, in the sorted edge order
        let mut h = vec![0.0f32; n_node * latent];
        let mut e = vec![0.0f32; n_edge * latent];
        let inputs = Inputs {
            nodes,
            edges,
            f_node,
            f_edge,
        };
        layout
            .split(&mut h, &mut e, latent)
            .into_par_iter()
            .for_each_init(Scratch::default, |s, chunk| {
                s.reserve(scratch);
                encode_chunk(self.simd, self, &layout, &inputs, s, chunk);
            });

        // message passing; a chunk only writes its own rows and reads the projections of
        // others, computed before it starts
        let steps = self.layers.len() * self.repeat;
        let schedule = self
            .layers
            .iter()
            .flat_map(|l| std::iter::repeat_n(l, self.repeat));
        let mut projections = Vec::new();
        for (i, layer) in schedule.enumerate() {
            layer.project(&h, latent, &mut projections);
            let step = Step {
                layer,
                layout: &layout,
                projections: &projections,
                latent,
                last: i + 1 == steps,
            };
            layout
                .split(&mut h, &mut e, latent)
                .into_par_iter()
                .for_each_init(Scratch::default, |s, chunk| {
                    s.reserve(scratch);
                    step_chunk(self.simd, &step, s, chunk);
                });
        }
        h
    }

    /// The encoder on one chunk: its nodes' latents and, gathered in sorted order, the
    /// latents of the edges they receive.
    #[inline(always)]
    fn encode_chunk(&self, layout: &Layout, inputs: &Inputs, s: &mut Scratch, chunk: Chunk) {
        let Chunk { n0, n1, h, e } = chunk;
        let (f_node, f_edge) = (inputs.f_node, inputs.f_edge);
        let (e0, e1) = (layout.offsets[n0], layout.offsets[n1]);
        let mlp = &self.node_encoder;
        mlp.start(&mut s.a, n1 - n0);
        mlp.add_block(
            0,
            &mut s.a,
            &inputs.nodes[n0 * f_node..n1 * f_node],
            n1 - n0,
        );
        mlp.finish(n1 - n0, &mut s.a, &mut s.b);
        h.copy_from_slice(&s.a[..h.len()]);
        for (row, &orig) in s.c.chunks_exact_mut(f_edge).zip(&layout.order[e0..e1]) {
            row.copy_from_slice(&inputs.edges[orig * f_edge..(orig + 1) * f_edge]);
        }
        let mlp = &self.edge_encoder;
        mlp.start(&mut s.a, e1 - e0);
        mlp.add_block(0, &mut s.a, &s.c, e1 - e0);
        mlp.finish(e1 - e0, &mut s.a, &mut s.b);
        e.copy_from_slice(&s.a[..e.len()]);
    }

    /// The model's output for already featurised inputs, with the encoder and processor
    /// fused on the host and `model`'s decoder on `nodes`' device. `model` must be the
    /// network this was built from. Only the first `senders.len()` edges are read.
    ///
    /// # Shapes
    /// - `nodes`: `[n_node, f_node]`; `edges`: `[n_edge_capacity, f_edge]`;
    ///   `senders`, `receivers`: `[n_edge]` real edges; outputs as [`Gns::forward`].
    pub fn forward(
        &self,
        model: &Gns,
        nodes: Tensor<2>,
        edges: Tensor<2>,
        senders: &[i32],
        receivers: &[i32],
    ) -> GnsOutput {
        let device = nodes.device();
        let [n_node, _] = nodes.dims();
        let h = self.latents(&host_values(nodes), &host_values(edges), senders, receivers);
        let h = Tensor::<2>::from_data(TensorData::new(h, [n_node, self.latent]), &device);
        model.decoder().forward(h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::decoder::DecoderKind;
    use crate::gns::GnsConfig;
    use crate::processor::WeightMode;
    use crate::testing::{RandomGraph, host, index_tensor, random_matrix, randomize};

    fn model(config: GnsConfig, f_node: usize, f_edge: usize, seed: u64) -> Gns {
        let device = Device::flex();
        randomize(config.init(f_node, f_edge, 2, &device), seed, None)
    }

    fn indices(v: &[i64]) -> Vec<i32> {
        v.iter().map(|&i| i as i32).collect()
    }

    /// Largest `|a - b| / max(1, |b|)` over the first `rows` rows of `[_, cols]` matrices.
    fn worst_rel(a: &[f32], b: &[f32], rows: usize, cols: usize) -> f32 {
        a[..rows * cols]
            .iter()
            .zip(&b[..rows * cols])
            .map(|(x, y)| (x - y).abs() / y.abs().max(1.0))
            .fold(0.0, f32::max)
    }

    /// The fused output against [`Gns::forward`] on the same inputs, on all nodes.
    fn compare(model: &Gns, g: &RandomGraph) -> (f32, f32) {
        let burn = model.forward(
            g.nodes.clone(),
            g.edges.clone(),
            g.senders.clone(),
            g.receivers.clone(),
        );
        let fused = FusedGns::new(model).forward(
            model,
            g.nodes.clone(),
            g.edges.clone(),
            &indices(&g.senders_host),
            &indices(&g.receivers_host),
        );
        let [n, dim] = burn.mean.dims();
        let mean = worst_rel(&host(fused.mean), &host(burn.mean), n, dim);
        let chol = match (fused.cholesky, burn.cholesky) {
            (Some(f), Some(b)) => {
                let [n, c] = b.dims();
                worst_rel(&host(f), &host(b), n, c)
            }
            (None, None) => 0.0,
            _ => panic!("one path has a Cholesky head and the other has not"),
        };
        (mean, chol)
    }

    #[test]
    fn fused_equals_burn_in_every_weight_mode_and_decoder() {
        let device = Device::flex();
        // duplicate edges, self loops and nodes without edges all occur at this density
        let g = RandomGraph::new(60, 400, 7, 3, 3, &device);
        let modes = [
            WeightMode::Shared { steps: 3 },
            WeightMode::Independent { layers: 2 },
            WeightMode::Mixed {
                layers: 2,
                repeat: 2,
            },
        ];
        for (i, processor) in modes.into_iter().enumerate() {
            for decoder in [DecoderKind::Mean, DecoderKind::Gaussian] {
                for hidden_layers in [0, 1, 2] {
                    let config = GnsConfig {
                        latent: 16,
                        hidden_layers,
                        processor,
                        decoder,
                    };
                    let m = model(config, 7, 3, 10 + i as u64);
                    let (mean, chol) = compare(&m, &g);
                    assert!(
                        mean < 2e-5 && chol < 2e-5,
                        "{processor:?} {decoder:?} hidden {hidden_layers}: {mean:e} {chol:e}"
                    );
                }
            }
        }
    }

    #[test]
    fn chunks_hold_hub_nodes_and_runs_of_isolated_nodes() {
        // node 3 receives more edges than a chunk aims at, nodes 100..700 receive none
        // (more than a chunk holds), the others a few each
        let device = Device::flex();
        let n_node = 800;
        let mut senders = Vec::new();
        let mut receivers = Vec::new();
        for e in 0..3 * EDGE_TILE {
            senders.push(((e * 37) % n_node) as i64);
            receivers.push(if e % 2 == 0 { 3 } else { (e % 100) as i64 });
        }
        for r in 700..n_node {
            senders.push((r * 13 % n_node) as i64);
            receivers.push(r as i64);
        }
        let n_edge = senders.len();
        let layout = Layout::new(n_node, &indices(&senders), &indices(&receivers));
        assert!(layout.max_rows() > EDGE_TILE, "a hub makes a large chunk");
        assert!(layout.chunks.iter().all(|&(s, e)| e - s <= NODE_TILE));
        let g = RandomGraph {
            nodes: random_matrix(n_node, 5, 1, &device),
            edges: random_matrix(n_edge, 3, 2, &device),
            senders: index_tensor(&senders, &device),
            receivers: index_tensor(&receivers, &device),
            senders_host: senders,
            receivers_host: receivers,
        };
        let config = GnsConfig {
            latent: 8,
            processor: WeightMode::Independent { layers: 2 },
            ..GnsConfig::default()
        };
        let (mean, _) = compare(&model(config, 5, 3, 4), &g);
        assert!(mean < 2e-5, "{mean:e}");
    }

    #[test]
    fn padding_edges_are_skipped_and_real_nodes_unchanged() {
        // 40 real nodes and one padding node (40); 150 real edges, then 50 padding edges
        // from and to the padding node, as graphs::HostGraph pads
        let device = Device::flex();
        let real = RandomGraph::new(40, 150, 6, 3, 5, &device);
        let mut senders = real.senders_host.clone();
        let mut receivers = real.receivers_host.clone();
        senders.extend([40i64; 50]);
        receivers.extend([40i64; 50]);
        let nodes = random_matrix(41, 6, 6, &device);
        let edges = random_matrix(200, 3, 7, &device);
        let config = GnsConfig {
            latent: 16,
            processor: WeightMode::Independent { layers: 3 },
            ..GnsConfig::default()
        };
        let m = model(config, 6, 3, 8);
        let burn = m.forward(
            nodes.clone(),
            edges.clone(),
            index_tensor(&senders, &device),
            index_tensor(&receivers, &device),
        );
        let fused = FusedGns::new(&m).forward(
            &m,
            nodes,
            edges,
            &indices(&senders[..150]),
            &indices(&receivers[..150]),
        );
        let worst = worst_rel(&host(fused.mean), &host(burn.mean), 40, 2);
        assert!(worst < 2e-5, "{worst:e}");
    }

    #[test]
    fn latents_are_bitwise_the_same_on_one_and_two_threads() {
        let device = Device::flex();
        let g = RandomGraph::new(700, 5000, 7, 3, 9, &device);
        let config = GnsConfig {
            latent: 16,
            processor: WeightMode::Independent { layers: 2 },
            ..GnsConfig::default()
        };
        let m = model(config, 7, 3, 11);
        let fused = FusedGns::new(&m);
        let (nodes, edges) = (host(g.nodes.clone()), host(g.edges.clone()));
        let (s, r) = (indices(&g.senders_host), indices(&g.receivers_host));
        let on = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| fused.latents(&nodes, &edges, &s, &r))
        };
        let (one, two) = (on(1), on(2));
        assert!(
            one.iter()
                .zip(&two)
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
        assert!(one.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn latents_are_bitwise_the_same_with_every_vector_extension() {
        // the loops fix their summation order (lane_sum), so the vector width cannot change
        // a bit
        let device = Device::flex();
        let g = RandomGraph::new(300, 2000, 7, 3, 12, &device);
        let m = model(
            GnsConfig {
                latent: 16,
                processor: WeightMode::Independent { layers: 2 },
                ..GnsConfig::default()
            },
            7,
            3,
            13,
        );
        let (nodes, edges) = (host(g.nodes.clone()), host(g.edges.clone()));
        let (s, r) = (indices(&g.senders_host), indices(&g.receivers_host));
        let mut fused = FusedGns::new(&m);
        let best = fused.simd;
        let reference = fused.latents(&nodes, &edges, &s, &r);
        let levels = [Simd::Avx512, Simd::Avx2, Simd::Baseline];
        let available = levels.iter().skip_while(|&&l| l != best);
        for &level in available {
            fused.simd = level;
            let out = fused.latents(&nodes, &edges, &s, &r);
            assert!(
                out.iter()
                    .zip(&reference)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{level:?} differs from {best:?}"
            );
        }
    }

    #[test]
    #[should_panic(expected = "out of 0..3")]
    fn an_edge_index_out_of_range_panics_with_the_index() {
        let config = GnsConfig {
            latent: 4,
            processor: WeightMode::Shared { steps: 1 },
            ..GnsConfig::default()
        };
        let m = model(config, 2, 3, 1);
        FusedGns::new(&m).latents(&[0.0; 6], &[0.0; 3], &[0], &[3]);
    }

    #[test]
    fn supports_flex_with_and_without_autodiff() {
        assert!(supports(&Device::flex()));
        assert!(supports(&Device::flex().autodiff()));
    }
}
