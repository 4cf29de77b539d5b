//! Training the encoder and processor on the CPU without Burn's autodiff: a host forward
//! pass that keeps what the backward pass needs (a tape), and the backward pass written out
//! by hand, layer by layer.
//!
//! Burn's autodiff records every tensor operation of [`Gns::forward`] and replays their
//! derivatives one by one, each reading and writing whole `[n_edge, latent]` tensors; here
//! the derivatives of a message-passing step are a handful of matrix products (`gemm`,
//! rayon over the cores) and element-wise loops over the same arrays:
//!
//! - an MLP `x -> relu(x W_1 + b_1) -> ... -> z_L -> LayerNorm`: the tape keeps the ReLU
//!   outputs (their sign is the mask) and the normalised `z_L` with its inverse standard
//!   deviation; `dW = a^T dz`, `db = sum_rows dz`, `da = dz W^T`, and for LayerNorm
//!   `dz = inv (g dy - mean(g dy) - xhat mean(g dy xhat))`;
//! - the edge MLP's first layer on `[e, h_s, h_r]` is `e W_e + P_s[s] + P_r[r] + b` with
//!   `P = h [W_s | W_r]` (as the forward pass computes it): its backward scatters `dz` onto
//!   senders and receivers (`dP`), and `d[W_s | W_r] = h^T dP`, `dh += dP [W_s | W_r]^T`;
//! - the aggregation `agg_i = sum_{r_e = i} m_e` gathers back: `dm_e = dagg_{r_e}`; the
//!   residuals pass their gradient through.
//!
//! Only the first `senders.len()` edges are read (the real ones; padding edges only reach
//! the padding node, whose loss is masked), and the decoder stays in Burn: the caller runs
//! it and the loss with autodiff on the latents this returns, and hands their gradient to
//! [`HostGns::backward`](crate::backprop::HostGns::backward). Gradients agree with Burn's autodiff to float rounding (tested
//! to 1e-4 relative, every parameter, all weight modes).

use burn::module::{Param, ParamId};
use burn::nn::{LayerNorm, Linear};
use burn::tensor::Tensor;
use rayon::prelude::*;

use crate::gns::Gns;
use crate::mlp::{LAYER_NORM_EPSILON, Mlp};
use crate::simd::{Simd, gemm_into, host_values, lane_sum, simd_dispatch, split_rows};

/// Rows per parallel task of the element-wise loops.
const ROWS: usize = 256;

/// Nodes per parallel task of the gathers onto nodes.
const NODE_ROWS: usize = 64;

/// `dst[m, n] (+)= op(a)[m, k] op(b)[k, n]`, row-major; `op(a) = a^T` when `at` (then `a`
/// is stored `[k, m]`), likewise `bt`; `dst` is overwritten unless `acc`.
#[allow(clippy::too_many_arguments)]
fn mm(
    dst: &mut [f32],
    a: &[f32],
    at: bool,
    b: &[f32],
    bt: bool,
    m: usize,
    k: usize,
    n: usize,
    acc: bool,
) {
    let threads = gemm::Parallelism::Rayon(rayon::current_num_threads());
    gemm_into(dst, a, at, b, bt, [m, k, n], acc, threads);
}

/// [`mm`] on the calling thread (inside a parallel block).
#[allow(clippy::too_many_arguments)]
fn mm_local(
    dst: &mut [f32],
    a: &[f32],
    at: bool,
    b: &[f32],
    bt: bool,
    m: usize,
    k: usize,
    n: usize,
    acc: bool,
) {
    gemm_into(dst, a, at, b, bt, [m, k, n], acc, gemm::Parallelism::None);
}

/// `sum of f(a_k, b_k)` in 16 interleaved partial sums (see [`lane_sum`]).
#[inline(always)]
fn lane_sum_pairs(a: &[f32], b: &[f32], f: impl Fn(f32, f32) -> f32) -> f32 {
    let mut acc = [0.0f32; 16];
    let (ca, cb) = (a.chunks_exact(16), b.chunks_exact(16));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(&x, &y)| f(x, y))
        .sum();
    for (x, y) in ca.zip(cb) {
        for ((s, &x), &y) in acc.iter_mut().zip(x).zip(y) {
            *s += f(x, y);
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// `sum of a_k b_k c_k` in 16 interleaved partial sums.
#[inline(always)]
fn lane_sum_triples(a: &[f32], b: &[f32], c: &[f32]) -> f32 {
    let mut acc = [0.0f32; 16];
    let n = a.len() / 16 * 16;
    for k in (0..n).step_by(16) {
        for j in 0..16 {
            acc[j] += a[k + j] * b[k + j] * c[k + j];
        }
    }
    let tail: f32 = (n..a.len()).map(|k| a[k] * b[k] * c[k]).sum();
    acc.iter().sum::<f32>() + tail
}

/// `a += b`.
#[inline(always)]
fn add(a: &mut [f32], b: &[f32]) {
    for (x, y) in a.iter_mut().zip(b) {
        *x += y;
    }
}

/// `out[n] += sum over rows of x[rows, n]`: partial sums of blocks of [`ROWS`] rows in
/// parallel, added in block order, so the result does not depend on the threads.
fn add_column_sums(out: &mut [f32], x: &[f32]) {
    let n = out.len();
    let partial: Vec<Vec<f32>> = x
        .par_chunks(ROWS * n)
        .map(|block| {
            let mut s = vec![0.0f32; n];
            for row in block.chunks_exact(n) {
                for (a, v) in s.iter_mut().zip(row) {
                    *a += v;
                }
            }
            s
        })
        .collect();
    for s in &partial {
        for (o, v) in out.iter_mut().zip(s) {
            *o += v;
        }
    }
}

fn values<const D: usize>(p: &Param<Tensor<D>>) -> Vec<f32> {
    host_values(p.val())
}

/// A Linear layer on the host, `W` `[d_in, d_out]` row-major.
struct Lin {
    w: Vec<f32>,
    b: Option<Vec<f32>>,
    d_in: usize,
    d_out: usize,
    w_id: ParamId,
    b_id: Option<ParamId>,
}

impl Lin {
    fn new(l: &Linear) -> Self {
        let [d_in, d_out] = l.weight.dims();
        Self {
            w: values(&l.weight),
            b: l.bias.as_ref().map(values),
            d_in,
            d_out,
            w_id: l.weight.id,
            b_id: l.bias.as_ref().map(|b| b.id),
        }
    }

    /// `n` rows of the bias (zeros without one): where `x W + b` starts.
    fn bias_rows(&self, n: usize) -> Vec<f32> {
        match &self.b {
            Some(b) => b.repeat(n),
            None => vec![0.0; n * self.d_out],
        }
    }

    /// Writes the bias (zeros without one) into every row of `dst`.
    fn fill_bias(&self, dst: &mut [f32]) {
        match &self.b {
            Some(b) => dst
                .chunks_exact_mut(self.d_out)
                .for_each(|row| row.copy_from_slice(b)),
            None => dst.fill(0.0),
        }
    }
}

/// A LayerNorm on the host.
struct Ln {
    g: Vec<f32>,
    /// The offset, or zeros without one (then `b_id` is `None`).
    beta: Vec<f32>,
    g_id: ParamId,
    b_id: Option<ParamId>,
}

impl Ln {
    fn new(n: &LayerNorm) -> Self {
        let g = values(&n.gamma);
        Self {
            beta: n.beta.as_ref().map_or_else(|| vec![0.0; g.len()], values),
            g,
            g_id: n.gamma.id,
            b_id: n.beta.as_ref().map(|b| b.id),
        }
    }

    /// Normalises every row of `x` in place (`(x - mean) inv g + beta`) and returns
    /// `xhat = (x - mean) inv` and `inv` of every row, for the backward pass.
    #[inline(always)]
    fn forward_in_place(&self, x: &mut [f32]) -> (Vec<f32>, Vec<f32>) {
        let d = self.g.len();
        let eps = LAYER_NORM_EPSILON as f32;
        let mut xhat = Vec::with_capacity(x.len());
        let mut inv = Vec::with_capacity(x.len() / d);
        for row in x.chunks_exact_mut(d) {
            let mean = lane_sum(row, |v| v) / d as f32;
            let var = lane_sum(row, |v| (v - mean) * (v - mean)) / d as f32;
            let s = 1.0 / (var + eps).sqrt();
            inv.push(s);
            let at = xhat.len();
            xhat.extend(row.iter().map(|v| (v - mean) * s));
            for ((v, h), (g, b)) in row
                .iter_mut()
                .zip(&xhat[at..])
                .zip(self.g.iter().zip(&self.beta))
            {
                *v = h * g + b;
            }
        }
        (xhat, inv)
    }

    /// Backward through [`Ln::forward_in_place`]: `dy` (the output's gradient, row by
    /// row) becomes the input's, `inv (g dy - mean(g dy) - xhat mean(g dy xhat))`, and the
    /// gain's and offset's gradients are added to `dg` and `db`.
    #[inline(always)]
    fn backward_in_place(
        &self,
        dy: &mut [f32],
        xhat: &[f32],
        inv: &[f32],
        dg: &mut [f32],
        mut db: Option<&mut Vec<f32>>,
    ) {
        let d = self.g.len();
        for ((row, xh), &iv) in dy.chunks_exact_mut(d).zip(xhat.chunks_exact(d)).zip(inv) {
            for ((a, r), x) in dg.iter_mut().zip(row.iter()).zip(xh) {
                *a += r * x;
            }
            if let Some(db) = db.as_mut() {
                add(db, row);
            }
            let m1 = lane_sum_pairs(row, &self.g, |r, g| r * g) / d as f32;
            let m2 = lane_sum_triples(row, &self.g, xh) / d as f32;
            for ((r, g), x) in row.iter_mut().zip(&self.g).zip(xh) {
                *r = iv * (*r * g - m1 - x * m2);
            }
        }
    }
}

/// The gradient of one parameter: its id, shape and values.
#[derive(Clone, Debug)]
pub struct ParamGrad {
    /// The parameter.
    pub id: ParamId,
    /// Its shape (`[d_in, d_out]` or `[d]`).
    pub shape: Vec<usize>,
    /// The gradient, row-major.
    pub values: Vec<f32>,
}

/// Gradients of one Linear layer.
struct LinGrad {
    w: Vec<f32>,
    b: Option<Vec<f32>>,
}

impl LinGrad {
    fn zeros(l: &Lin) -> Self {
        Self {
            w: vec![0.0; l.w.len()],
            b: l.b.as_ref().map(|b| vec![0.0; b.len()]),
        }
    }

    /// Adds `p` (a block's partial gradients).
    fn add(&mut self, p: &LinGrad) {
        add(&mut self.w, &p.w);
        if let (Some(a), Some(b)) = (self.b.as_mut(), p.b.as_ref()) {
            add(a, b);
        }
    }
}

/// An MLP on the host: the first layer in input blocks (only the first has a bias), the
/// hidden layers, an optional LayerNorm.
struct HostMlp {
    input: Vec<Lin>,
    hidden: Vec<Lin>,
    norm: Option<Ln>,
    /// Vector extension of the element-wise loops.
    simd: Simd,
}

/// What an MLP's backward pass needs of one block of [`ROWS`] rows: the ReLU outputs and
/// the normalised output.
#[derive(Default)]
struct BlockTape {
    /// `relu(z_i)` of every layer but the last, `[rows, width]` each.
    relu: Vec<Vec<f32>>,
    /// `(z_L - mean) inv` and `inv` per row, with a LayerNorm.
    xhat: Vec<f32>,
    inv: Vec<f32>,
}

/// The tape of an MLP: one [`BlockTape`] per block of [`ROWS`] rows.
struct MlpTape {
    blocks: Vec<BlockTape>,
}

/// Gradients of an MLP.
struct MlpGrad {
    input: Vec<LinGrad>,
    hidden: Vec<LinGrad>,
    norm: Option<(Vec<f32>, Option<Vec<f32>>)>,
}

impl MlpGrad {
    /// Adds the hidden layers' and the norm's gradients of `p` (a block's partial ones).
    fn add_hidden(&mut self, p: MlpGrad) {
        for (acc, p) in self.hidden.iter_mut().zip(&p.hidden) {
            acc.add(p);
        }
        if let (Some((dg, db)), Some((pdg, pdb))) = (self.norm.as_mut(), p.norm) {
            add(dg, &pdg);
            if let (Some(a), Some(b)) = (db.as_mut(), pdb) {
                add(a, &b);
            }
        }
    }
}

impl HostMlp {
    fn new(m: &Mlp) -> Self {
        Self {
            input: (0..m.num_blocks()).map(|i| Lin::new(m.block(i))).collect(),
            hidden: m.hidden().iter().map(Lin::new).collect(),
            norm: m.norm().map(Ln::new),
            simd: Simd::detect(),
        }
    }

    fn width(&self) -> usize {
        self.input[0].d_out
    }

    fn zeros(&self) -> MlpGrad {
        MlpGrad {
            input: self.input.iter().map(LinGrad::zeros).collect(),
            hidden: self.hidden.iter().map(LinGrad::zeros).collect(),
            norm: self.norm.as_ref().map(|n| {
                (
                    vec![0.0; n.g.len()],
                    n.b_id.map(|_| vec![0.0; n.beta.len()]),
                )
            }),
        }
    }

    fn d_out(&self) -> usize {
        self.hidden.last().map_or(self.width(), |l| l.d_out)
    }

    /// The whole MLP on `rows` rows, block by block: `first(row0, rows, pre)` adds a
    /// block's first-layer product to `pre`, which holds the first layer's bias rows, in
    /// cache; the rest follows (hidden layers, LayerNorm), and the tape keeps what the
    /// backward pass needs.
    fn forward_blocks(
        &self,
        rows: usize,
        first: impl Fn(usize, usize, &mut [f32]) + Sync,
    ) -> (Vec<f32>, MlpTape) {
        let d_out = self.d_out();
        let mut out = vec![0.0f32; rows * d_out];
        let blocks = out
            .par_chunks_mut(ROWS * d_out)
            .enumerate()
            .map(|(k, out)| {
                let n = out.len() / d_out;
                let mut pre = self.input[0].bias_rows(n);
                first(k * ROWS, n, &mut pre);
                let mut tape = BlockTape::default();
                finish_block(self.simd, self, pre, out, &mut tape);
                tape
            })
            .collect();
        (out, MlpTape { blocks })
    }

    /// `pre[n, width] += x W` for the first layer's block `k`, on the calling thread.
    #[inline(always)]
    fn first_block(&self, k: usize, x: &[f32], n: usize, pre: &mut [f32]) {
        let l = &self.input[k];
        mm_local(pre, x, false, &l.w, false, n, l.d_in, l.d_out, true);
    }

    /// [`HostMlp::forward_blocks`] after the first layer, on one block of rows: each
    /// activation is rectified in place and kept as the tape's ReLU output, the last
    /// layer's product lands in `out` and is normalised there.
    #[inline(always)]
    fn finish_block(&self, pre: Vec<f32>, out: &mut [f32], tape: &mut BlockTape) {
        let n = pre.len() / self.width();
        let mut x = pre;
        let mut relu = Vec::with_capacity(self.hidden.len());
        for (i, l) in self.hidden.iter().enumerate() {
            for v in &mut x {
                *v = v.max(0.0);
            }
            if i + 1 == self.hidden.len() {
                l.fill_bias(out);
                mm_local(out, &x, false, &l.w, false, n, l.d_in, l.d_out, true);
                relu.push(std::mem::take(&mut x));
            } else {
                let mut z = l.bias_rows(n);
                mm_local(&mut z, &x, false, &l.w, false, n, l.d_in, l.d_out, true);
                relu.push(std::mem::replace(&mut x, z));
            }
        }
        if self.hidden.is_empty() {
            out.copy_from_slice(&x);
        }
        // a match, not a closure: the norm is inlined into this vectorised copy
        let (xhat, inv) = match &self.norm {
            Some(nm) => nm.forward_in_place(out),
            None => Default::default(),
        };
        *tape = BlockTape { relu, xhat, inv };
    }

    /// Backward through [`HostMlp::forward_blocks`]: from the output's gradient `dy`
    /// (scratch afterwards) writes the gradient of the first layer's pre-activation into
    /// `dpre` (`[rows, width]`; the caller owns the first layer's inputs) and adds the
    /// hidden layers' and the norm's gradients to `g`.
    fn backward(&self, tape: &MlpTape, dy: &mut [f32], dpre: &mut [f32], g: &mut MlpGrad) {
        let (w, d_out) = (self.width(), self.d_out());
        let groups = groups(tape.blocks.len());
        let dys = split_groups(dy, &groups, d_out);
        let dpres = split_groups(dpre, &groups, w);
        let partial: Vec<MlpGrad> = dys
            .into_par_iter()
            .zip(dpres)
            .zip(&groups)
            .map(|((dy, dpre), &(b0, _))| {
                let mut pg = self.zeros_hidden();
                let mut scratch = Default::default();
                let blocks = dy.chunks_mut(ROWS * d_out).zip(dpre.chunks_mut(ROWS * w));
                for (k, (dz, dst)) in blocks.enumerate() {
                    let t = &tape.blocks[b0 + k];
                    backward_block(self.simd, self, t, dz, dst, &mut scratch, &mut pg);
                }
                pg
            })
            .collect();
        for pg in partial {
            g.add_hidden(pg);
        }
    }

    /// Zero gradients of the hidden layers and the norm (the first layer's stay empty).
    fn zeros_hidden(&self) -> MlpGrad {
        let mut g = self.zeros();
        g.input.clear();
        g
    }

    /// [`HostMlp::backward`] on one block of rows: `dz` holds the output's gradient
    /// (scratch afterwards), `dst` receives the first layer's pre-activation's; the
    /// gradients between hidden layers pass through `scratch`.
    #[inline(always)]
    fn backward_block(
        &self,
        t: &BlockTape,
        dz: &mut [f32],
        dst: &mut [f32],
        scratch: &mut [Vec<f32>; 2],
        g: &mut MlpGrad,
    ) {
        let n = dz.len() / self.d_out();
        if let (Some(nm), Some((dg, db))) = (&self.norm, g.norm.as_mut()) {
            nm.backward_in_place(dz, &t.xhat, &t.inv, dg, db.as_mut());
        }
        let layers = self.hidden.len();
        if layers == 0 {
            dst.copy_from_slice(dz);
            return;
        }
        // layer i reads the gradient of its output from dz (the last layer) or from the
        // scratch buffer layer i + 1 wrote, and writes its input's into dst (layer 0) or
        // into the other buffer
        for i in (0..layers).rev() {
            let (l, a, lg) = (&self.hidden[i], &t.relu[i], &mut g.hidden[i]);
            let k = (layers - 1 - i) % 2;
            let [b0, b1] = scratch;
            let (own, other) = if k == 0 { (b0, &*b1) } else { (b1, &*b0) };
            let src: &[f32] = if i + 1 == layers {
                dz
            } else {
                &other[..n * l.d_out]
            };
            if i == 0 {
                hidden_backward(l, a, src, dst, lg, n);
            } else {
                own.resize(n * l.d_in, 0.0);
                hidden_backward(l, a, src, &mut own[..], lg, n);
            }
        }
    }

    /// Gradients of the first layer's block `k` from its input `x` and `dpre`.
    fn first_layer_grads(&self, k: usize, x: &[f32], dpre: &[f32], rows: usize, g: &mut MlpGrad) {
        let l = &self.input[k];
        let lg = &mut g.input[k];
        mm(&mut lg.w, x, true, dpre, false, l.d_in, rows, l.d_out, true);
        if let Some(db) = lg.b.as_mut() {
            add_column_sums(db, dpre);
        }
    }

    fn collect(&self, g: MlpGrad, out: &mut Vec<ParamGrad>) {
        for (l, lg) in self
            .input
            .iter()
            .chain(&self.hidden)
            .zip(g.input.into_iter().chain(g.hidden))
        {
            out.push(ParamGrad {
                id: l.w_id,
                shape: vec![l.d_in, l.d_out],
                values: lg.w,
            });
            if let (Some(id), Some(b)) = (l.b_id, lg.b) {
                out.push(ParamGrad {
                    id,
                    shape: vec![l.d_out],
                    values: b,
                });
            }
        }
        if let (Some(n), Some((dg, db))) = (&self.norm, g.norm) {
            out.push(ParamGrad {
                id: n.g_id,
                shape: vec![dg.len()],
                values: dg,
            });
            if let (Some(id), Some(db)) = (n.b_id, db) {
                out.push(ParamGrad {
                    id,
                    shape: vec![db.len()],
                    values: db,
                });
            }
        }
    }
}

simd_dispatch!(
    /// [`HostMlp::finish_block`] with the widest vectors the CPU has.
    finish_block => HostMlp, finish_block(pre: Vec<f32>, out: &mut [f32], tape: &mut BlockTape)
);

simd_dispatch!(
    /// [`HostMlp::backward_block`] with the widest vectors the CPU has.
    backward_block => HostMlp, backward_block(
        t: &BlockTape,
        dz: &mut [f32],
        dst: &mut [f32],
        scratch: &mut [Vec<f32>; 2],
        g: &mut MlpGrad
    )
);

/// Backward through one hidden layer `a -> a W + b` of a block of `n` rows followed by
/// the ReLU that made `a`: from the output's gradient `dz` adds `a^T dz` and the column
/// sums of `dz` to `lg`, and writes `(dz W^T) * [a > 0]` into `da`.
#[inline(always)]
fn hidden_backward(l: &Lin, a: &[f32], dz: &[f32], da: &mut [f32], lg: &mut LinGrad, n: usize) {
    mm_local(&mut lg.w, a, true, dz, false, l.d_in, n, l.d_out, true);
    if let Some(db) = lg.b.as_mut() {
        for row in dz.chunks_exact(l.d_out) {
            add(db, row);
        }
    }
    mm_local(da, dz, false, &l.w, true, n, l.d_out, l.d_in, false);
    for (d, &a) in da.iter_mut().zip(a) {
        if a <= 0.0 {
            *d = 0.0;
        }
    }
}

/// Parallel tasks of the backward pass: groups of consecutive blocks of [`ROWS`] rows,
/// each task summing its blocks' parameter gradients into one partial gradient.
const GROUPS: usize = 32;

/// `[first block, end block)` of each of at most [`GROUPS`] groups of `blocks` blocks.
/// The groups depend only on the number of rows, and their partial gradients are added in
/// group order, so the gradients do not depend on the threads.
fn groups(blocks: usize) -> Vec<(usize, usize)> {
    let g = blocks.min(GROUPS);
    (0..g)
        .map(|i| (i * blocks / g, (i + 1) * blocks / g))
        .collect()
}

/// The rows of row-major `data` (`width` columns) that each group of [`groups`] covers.
fn split_groups<'a>(
    data: &'a mut [f32],
    groups: &[(usize, usize)],
    width: usize,
) -> Vec<&'a mut [f32]> {
    let rows = data.len() / width;
    let ranges = groups
        .iter()
        .map(|&(b0, b1)| (b0 * ROWS, (b1 * ROWS).min(rows)));
    split_rows(data, ranges, width)
}

/// Edges grouped by an endpoint: `order[offsets[i]..offsets[i + 1]]` are node `i`'s.
struct Groups {
    order: Vec<usize>,
    offsets: Vec<usize>,
}

impl Groups {
    fn by(endpoint: &[usize], n_node: usize) -> Self {
        let mut offsets = vec![0usize; n_node + 1];
        for &v in endpoint {
            offsets[v + 1] += 1;
        }
        for i in 0..n_node {
            offsets[i + 1] += offsets[i];
        }
        let mut next = offsets.clone();
        let mut order = vec![0usize; endpoint.len()];
        for (e, &v) in endpoint.iter().enumerate() {
            order[next[v]] = e;
            next[v] += 1;
        }
        Self { order, offsets }
    }

    /// `out[i, :] (+)= sum over node i's edges of x[e, :]`, columns `cols` wide, written
    /// at column `at` of rows `stride` wide.
    fn sum_into(&self, out: &mut [f32], stride: usize, at: usize, x: &[f32], cols: usize) {
        out.par_chunks_mut(NODE_ROWS * stride)
            .enumerate()
            .for_each(|(k, rows)| {
                for (j, row) in rows.chunks_exact_mut(stride).enumerate() {
                    let i = k * NODE_ROWS + j;
                    let dst = &mut row[at..at + cols];
                    for &e in &self.order[self.offsets[i]..self.offsets[i + 1]] {
                        add(dst, &x[e * cols..(e + 1) * cols]);
                    }
                }
            });
    }
}

/// One message-passing layer on the host.
struct HostLayer {
    edge: HostMlp,
    node: HostMlp,
    /// `[W_s | W_r]`, `[latent, 2 width]`.
    sr: Vec<f32>,
}

impl HostLayer {
    fn new(edge: &Mlp, node: &Mlp) -> Self {
        let edge = HostMlp::new(edge);
        let (ws, wr, w) = (&edge.input[1], &edge.input[2], edge.width());
        let mut sr = vec![0.0; ws.d_in * 2 * w];
        for (k, row) in sr.chunks_exact_mut(2 * w).enumerate() {
            row[..w].copy_from_slice(&ws.w[k * w..(k + 1) * w]);
            row[w..].copy_from_slice(&wr.w[k * w..(k + 1) * w]);
        }
        Self {
            edge,
            node: HostMlp::new(node),
            sr,
        }
    }
}

impl HostLayer {
    /// One message-passing step on `h` and `e` (updated in place; `e` is left empty after
    /// the `last` step, whose edges nobody reads), returning its tape. `graph` holds the
    /// senders, the receivers and the edges grouped by receiver.
    fn forward(
        &self,
        h: &mut Vec<f32>,
        e: &mut Vec<f32>,
        (senders, receivers, by_receiver): (&[usize], &[usize], &Groups),
        lat: usize,
        last: bool,
    ) -> StepTape {
        let (n_node, n_edge) = (h.len() / lat, senders.len());
        let w = self.edge.width();
        let mut p = vec![0.0f32; n_node * 2 * w];
        mm(&mut p, h, false, &self.sr, false, n_node, lat, 2 * w, false);
        let edge = &self.edge;
        let (m, edge_tape) = edge.forward_blocks(n_edge, |r0, n, pre| {
            edge.first_block(0, &e[r0 * lat..(r0 + n) * lat], n, pre);
            for (t, row) in pre.chunks_exact_mut(w).enumerate() {
                let (ps, pr) = (senders[r0 + t] * 2 * w, receivers[r0 + t] * 2 * w + w);
                for ((o, a), b) in row.iter_mut().zip(&p[ps..ps + w]).zip(&p[pr..pr + w]) {
                    *o += a + b;
                }
            }
        });
        let mut agg = vec![0.0f32; n_node * lat];
        by_receiver.sum_into(&mut agg, lat, 0, &m, lat);
        let node = &self.node;
        let (u, node_tape) = node.forward_blocks(n_node, |r0, n, pre| {
            node.first_block(0, &h[r0 * lat..(r0 + n) * lat], n, pre);
            node.first_block(1, &agg[r0 * lat..(r0 + n) * lat], n, pre);
        });
        // the residuals into new arrays; the tape takes the inputs (no copies)
        let h_in = std::mem::replace(h, residual(h, &u));
        let e_in = if !last {
            std::mem::replace(e, residual(e, &m))
        } else {
            std::mem::take(e)
        };
        StepTape {
            h: h_in,
            e: e_in,
            agg,
            edge: edge_tape,
            node: node_tape,
        }
    }
}

impl HostLayer {
    /// Backward through [`HostLayer::forward`]: `dh` and `de` hold the gradients of the
    /// step's outputs and end as those of its inputs; the parameter gradients are added to
    /// `g`. The whole-array intermediates live in `buf`, reused by every step.
    fn backward(
        &self,
        st: &StepTape,
        tape: &Tape,
        (dh, de): (&mut Vec<f32>, &mut Vec<f32>),
        g: LayerGrads<'_>,
        buf: &mut Buffers,
        lat: usize,
    ) {
        let (n_node, n_edge) = (dh.len() / lat, tape.senders.len());
        // node update h' = h + node_mlp([h, agg])
        let node = &self.node;
        buf.dy.clear();
        buf.dy.extend_from_slice(dh);
        let dnpre = sized(&mut buf.dnpre, n_node * node.width());
        node.backward(&st.node, &mut buf.dy, dnpre, g.node);
        node.first_layer_grads(0, &st.h, dnpre, n_node, g.node);
        node.first_layer_grads(1, &st.agg, dnpre, n_node, g.node);
        let (uh, ua) = (&node.input[0], &node.input[1]);
        mm(dh, dnpre, false, &uh.w, true, n_node, uh.d_out, lat, true);
        let dagg = sized(&mut buf.dagg, n_node * lat);
        mm(
            dagg, dnpre, false, &ua.w, true, n_node, ua.d_out, lat, false,
        );
        // messages (the aggregation and the edge residual e' = e + m) and the edge MLP,
        // block by block
        let w = self.edge.width();
        let dpre = sized(&mut buf.dpre, n_edge * w);
        self.edge_backward(st, tape, dagg, de, dpre, g.edge, lat);
        // the projections P = h [W_s | W_r], gathered by sender and receiver
        buf.dp.clear();
        buf.dp.resize(n_node * 2 * w, 0.0);
        tape.by_sender.sum_into(&mut buf.dp, 2 * w, 0, dpre, w);
        tape.by_receiver.sum_into(&mut buf.dp, 2 * w, w, dpre, w);
        mm(g.sr, &st.h, true, &buf.dp, false, lat, n_node, 2 * w, true);
        mm(dh, &buf.dp, false, &self.sr, true, n_node, 2 * w, lat, true);
    }

    /// Backward through the messages of [`HostLayer::forward`], in groups of blocks of
    /// [`ROWS`] edges, each block in cache from its gradient to its weights' partial
    /// gradients: `dm = de + dagg[receiver]` (the edge residual and the aggregation), the
    /// edge MLP's hidden layers and norm, then its first layer's `e` block (`dW_e += e^T
    /// dpre`, `db += sum dpre`, and `de += dpre W_e^T` in place). Writes `dpre` `[n_edge,
    /// width]` for the sender and receiver projections. Partial gradients are summed in
    /// group order, so the result does not depend on the threads.
    #[allow(clippy::too_many_arguments)]
    fn edge_backward(
        &self,
        st: &StepTape,
        tape: &Tape,
        dagg: &[f32],
        de: &mut [f32],
        dpre: &mut [f32],
        g: &mut MlpGrad,
        lat: usize,
    ) {
        let edge = &self.edge;
        let (w, we) = (edge.width(), &edge.input[0]);
        let groups = groups(st.edge.blocks.len());
        let des = split_groups(de, &groups, lat);
        let dpres = split_groups(dpre, &groups, w);
        let partial: Vec<(MlpGrad, LinGrad)> = des
            .into_par_iter()
            .zip(dpres)
            .zip(&groups)
            .map(|((de, dpre), &(b0, _))| {
                let mut pg = edge.zeros_hidden();
                let mut lg = LinGrad::zeros(we);
                let (mut dz, mut scratch) = (Vec::new(), Default::default());
                let blocks = de.chunks_mut(ROWS * lat).zip(dpre.chunks_mut(ROWS * w));
                for (k, (de, dpre)) in blocks.enumerate() {
                    let (r0, n) = ((b0 + k) * ROWS, de.len() / lat);
                    dz.clear();
                    for (row, &r) in de.chunks_exact(lat).zip(&tape.receivers[r0..r0 + n]) {
                        let agg = &dagg[r * lat..(r + 1) * lat];
                        dz.extend(row.iter().zip(agg).map(|(a, b)| a + b));
                    }
                    let t = &st.edge.blocks[b0 + k];
                    backward_block(edge.simd, edge, t, &mut dz, dpre, &mut scratch, &mut pg);
                    let e = &st.e[r0 * lat..(r0 + n) * lat];
                    mm_local(&mut lg.w, e, true, dpre, false, lat, n, w, true);
                    if let Some(db) = lg.b.as_mut() {
                        for row in dpre.chunks_exact(w) {
                            add(db, row);
                        }
                    }
                    mm_local(de, dpre, false, &we.w, true, n, w, lat, true);
                }
                (pg, lg)
            })
            .collect();
        for (pg, lg) in partial {
            g.add_hidden(pg);
            g.input[0].add(&lg);
        }
    }
}

/// The whole-array intermediates of [`HostLayer::backward`], allocated once per backward
/// pass: every step overwrites them.
#[derive(Default)]
struct Buffers {
    /// The node MLP's output gradient (scratch).
    dy: Vec<f32>,
    /// The node MLP's first-layer pre-activation gradient, `[n_node, width]`.
    dnpre: Vec<f32>,
    /// The aggregate's gradient, `[n_node, latent]`.
    dagg: Vec<f32>,
    /// The edge MLP's first-layer pre-activation gradient, `[n_edge, width]`.
    dpre: Vec<f32>,
    /// The projections' gradient, `[n_node, 2 width]`.
    dp: Vec<f32>,
}

/// `v` at length `len`, its old values left in place (the caller overwrites them).
fn sized(v: &mut Vec<f32>, len: usize) -> &mut [f32] {
    v.resize(len, 0.0);
    &mut v[..]
}

/// `x + d` as a new array, in parallel.
fn residual(x: &[f32], d: &[f32]) -> Vec<f32> {
    x.par_iter().zip(d).map(|(a, b)| a + b).collect()
}

/// Where one layer's gradients accumulate: its edge and node MLPs and `d[W_s | W_r]`.
struct LayerGrads<'a> {
    edge: &'a mut MlpGrad,
    node: &'a mut MlpGrad,
    sr: &'a mut Vec<f32>,
}

/// The tape of one message-passing step.
struct StepTape {
    h: Vec<f32>,
    e: Vec<f32>,
    agg: Vec<f32>,
    edge: MlpTape,
    node: MlpTape,
}

/// What [`HostGns::backward`] needs of a forward pass.
pub struct Tape {
    nodes: Vec<f32>,
    edges: Vec<f32>,
    senders: Vec<usize>,
    receivers: Vec<usize>,
    by_sender: Groups,
    by_receiver: Groups,
    node_encoder: MlpTape,
    edge_encoder: MlpTape,
    steps: Vec<StepTape>,
}

/// The encoder and processor of a [`Gns`] on the host, for training (module docs).
pub struct HostGns {
    node_encoder: HostMlp,
    edge_encoder: HostMlp,
    layers: Vec<HostLayer>,
    repeat: usize,
    latent: usize,
}

impl HostGns {
    /// Copies the encoder and processor weights (and their parameter ids) of `model`.
    pub fn new(model: &Gns) -> Self {
        let (enc, proc) = (model.encoder(), model.processor());
        let node_encoder = HostMlp::new(enc.node_mlp());
        let latent = node_encoder
            .hidden
            .last()
            .map_or(node_encoder.width(), |l| l.d_out);
        Self {
            node_encoder,
            edge_encoder: HostMlp::new(enc.edge_mlp()),
            layers: proc
                .layers()
                .iter()
                .map(|l| HostLayer::new(l.edge_mlp(), l.node_mlp()))
                .collect(),
            repeat: proc.repeat(),
            latent,
        }
    }

    /// Width of the node latents.
    pub fn latent(&self) -> usize {
        self.latent
    }

    fn schedule(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.layers.len()).flat_map(move |l| std::iter::repeat_n(l, self.repeat))
    }

    /// Node latents after the encoder and processor (as [`crate::FusedGns::latents`]),
    /// and the tape of the pass.
    ///
    /// # Shapes
    /// `nodes` `[n_node, f_node]`, `edges` at least `[n_edge, f_edge]`, `senders` and
    /// `receivers` `[n_edge]` in `0..n_node`; returns `[n_node, latent]`.
    ///
    /// # Panics
    /// If an index is out of range or a slice does not fit its shape.
    pub fn forward(
        &self,
        nodes: &[f32],
        edges: &[f32],
        senders: &[i32],
        receivers: &[i32],
    ) -> (Vec<f32>, Tape) {
        let f_node = self.node_encoder.input[0].d_in;
        let f_edge = self.edge_encoder.input[0].d_in;
        let n_node = nodes.len() / f_node;
        let n_edge = senders.len();
        let index = |v: &i32| -> usize {
            let i = usize::try_from(*v).unwrap_or(usize::MAX);
            assert!(i < n_node, "edge index {v} out of 0..{n_node}");
            i
        };
        let senders: Vec<usize> = senders.iter().map(index).collect();
        let receivers: Vec<usize> = receivers.iter().map(index).collect();
        let edges = edges[..n_edge * f_edge].to_vec();
        let lat = self.latent;
        let encode = |mlp: &HostMlp, x: &[f32], rows: usize| {
            let f = mlp.input[0].d_in;
            mlp.forward_blocks(rows, |r0, n, pre| {
                mlp.first_block(0, &x[r0 * f..(r0 + n) * f], n, pre);
            })
        };
        let (mut h, node_encoder) = encode(&self.node_encoder, nodes, n_node);
        let (mut e, edge_encoder) = encode(&self.edge_encoder, &edges, n_edge);
        let by_receiver = Groups::by(&receivers, n_node);
        let by_sender = Groups::by(&senders, n_node);
        let total = self.layers.len() * self.repeat;
        let mut steps = Vec::with_capacity(total);
        let graph = (&senders[..], &receivers[..], &by_receiver);
        for (i, l) in self.schedule().enumerate() {
            let last = i + 1 == total;
            steps.push(self.layers[l].forward(&mut h, &mut e, graph, lat, last));
        }
        let tape = Tape {
            nodes: nodes.to_vec(),
            edges,
            senders,
            receivers,
            by_sender,
            by_receiver,
            node_encoder,
            edge_encoder,
            steps,
        };
        (h, tape)
    }

    /// The gradients of every encoder and processor parameter from `dh`, the loss's
    /// gradient with respect to the latents [`HostGns::forward`] returned (`[n_node,
    /// latent]`). Shared layers accumulate over their steps.
    pub fn backward(&self, tape: &Tape, dh: &[f32]) -> Vec<ParamGrad> {
        let lat = self.latent;
        let n_node = dh.len() / lat;
        let n_edge = tape.senders.len();
        let mut grads: Vec<(MlpGrad, MlpGrad, Vec<f32>)> = self
            .layers
            .iter()
            .map(|l| (l.edge.zeros(), l.node.zeros(), vec![0.0; l.sr.len()]))
            .collect();
        let mut dh = dh.to_vec();
        let mut de = vec![0.0f32; n_edge * lat];
        let mut buf = Buffers::default();
        let schedule: Vec<usize> = self.schedule().collect();
        for (i, &l) in schedule.iter().enumerate().rev() {
            let (eg, ng, dsr) = &mut grads[l];
            let g = LayerGrads {
                edge: eg,
                node: ng,
                sr: dsr,
            };
            let step = &tape.steps[i];
            self.layers[l].backward(step, tape, (&mut dh, &mut de), g, &mut buf, lat);
        }
        let mut out = Vec::new();
        // the encoders: only their parameters' gradients are needed
        let mut g = self.node_encoder.zeros();
        let dpre = sized(&mut buf.dnpre, n_node * self.node_encoder.width());
        self.node_encoder
            .backward(&tape.node_encoder, &mut dh, dpre, &mut g);
        self.node_encoder
            .first_layer_grads(0, &tape.nodes, dpre, n_node, &mut g);
        self.node_encoder.collect(g, &mut out);
        let mut g = self.edge_encoder.zeros();
        let dpre = sized(&mut buf.dpre, n_edge * self.edge_encoder.width());
        self.edge_encoder
            .backward(&tape.edge_encoder, &mut de, dpre, &mut g);
        self.edge_encoder
            .first_layer_grads(0, &tape.edges, dpre, n_edge, &mut g);
        self.edge_encoder.collect(g, &mut out);
        for (layer, (mut eg, ng, dsr)) in self.layers.iter().zip(grads) {
            // split d[W_s | W_r] back into the two blocks
            let w = layer.edge.width();
            for (k, row) in dsr.chunks_exact(2 * w).enumerate() {
                eg.input[1].w[k * w..(k + 1) * w].copy_from_slice(&row[..w]);
                eg.input[2].w[k * w..(k + 1) * w].copy_from_slice(&row[w..]);
            }
            layer.edge.collect(eg, &mut out);
            layer.node.collect(ng, &mut out);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::decoder::DecoderKind;
    use crate::gns::GnsConfig;
    use crate::processor::WeightMode;
    use crate::testing::{RandomGraph, host, random_matrix, randomize};
    use burn::module::Module;
    use burn::optim::GradientsParams;
    use burn::tensor::{Device, TensorData};

    /// Burn's gradient of every parameter against the host backward pass, for
    /// `loss = sum(mean * r)` (a random linear functional of the decoder's output, so
    /// every latent gets a gradient of its own).
    fn compare(mode: WeightMode, seed: u64, (n, e): (usize, usize)) -> f32 {
        let device = Device::flex().autodiff();
        let (f_node, f_edge) = (7, 3);
        let graph = RandomGraph::new(n, e, f_node, f_edge, seed, &device);
        let config = GnsConfig {
            latent: 16,
            hidden_layers: 2,
            processor: mode,
            decoder: DecoderKind::Mean,
        };
        let model = randomize(config.init(f_node, f_edge, 2, &device), seed + 7, None);
        let r = random_matrix(n, 2, seed + 9, &device);
        // Burn's autodiff over the whole network
        let out = model.forward(
            graph.nodes.clone(),
            graph.edges.clone(),
            graph.senders.clone(),
            graph.receivers.clone(),
        );
        let burn = GradientsParams::from_grads((out.mean * r.clone()).sum().backward(), &model);
        // the host forward and backward, the decoder (and the loss) in Burn on the latents
        let host_gns = HostGns::new(&model);
        let idx = |v: &[i64]| v.iter().map(|&i| i as i32).collect::<Vec<_>>();
        let (h, tape) = host_gns.forward(
            &host(graph.nodes.clone()),
            &host(graph.edges.clone()),
            &idx(&graph.senders_host),
            &idx(&graph.receivers_host),
        );
        let lat = host_gns.latent();
        let h = Tensor::<2>::from_data(TensorData::new(h, [n, lat]), &device).require_grad();
        let mean = model.decoder().forward(h.clone()).mean;
        let grads = (mean * r).sum().backward();
        let dh = host(h.grad(&grads).expect("the latents are tracked"));
        let mut worst = 0.0f32;
        let ours = host_gns.backward(&tape, &dh);
        assert!(!ours.is_empty());
        for g in &ours {
            let b = match g.shape.len() {
                1 => burn.get::<1>(g.id).map(host),
                _ => burn.get::<2>(g.id).map(host),
            }
            .unwrap_or_else(|| panic!("Burn has no gradient for {:?}", g.id));
            let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-12);
            let diff = g
                .values
                .iter()
                .zip(&b)
                .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
            worst = worst.max(diff / scale);
        }
        // every encoder and processor parameter got one
        let counted = ours.len();
        let decoder = model.decoder().num_params();
        let total: usize = ours.iter().map(|g| g.values.len()).sum();
        assert_eq!(total + decoder, model.num_params(), "{counted} gradients");
        worst
    }

    #[test]
    fn host_gradients_match_burns_autodiff_in_every_weight_mode() {
        for (k, mode) in [
            WeightMode::Independent { layers: 3 },
            WeightMode::Shared { steps: 3 },
            WeightMode::Mixed {
                layers: 2,
                repeat: 2,
            },
        ]
        .into_iter()
        .enumerate()
        {
            // more rows than one block of ROWS (256) on both nodes and edges, with a
            // partial last block, so the per-block partial gradients and their sums are
            // exercised
            let worst = compare(mode, 10 * k as u64 + 1, (300, 700));
            // measured 5.7e-7 to 1.1e-6
            assert!(
                worst < 1e-4,
                "{mode:?}: worst relative gradient error {worst}"
            );
        }
    }

    #[test]
    fn host_gradients_match_burns_autodiff_when_groups_hold_several_blocks() {
        // 8,700 edges: 34 blocks of ROWS in GROUPS = 32 groups, two of them of two blocks,
        // the last block partial
        let mode = WeightMode::Independent { layers: 2 };
        let worst = compare(mode, 5, (1000, 8700));
        // measured 3.2e-6
        assert!(worst < 1e-4, "worst relative gradient error {worst}");
    }

    #[test]
    fn host_gradients_are_bitwise_the_same_on_one_and_two_threads() {
        let device = Device::flex();
        let (n, e, f_node, f_edge) = (600, 9000, 5, 3);
        let graph = RandomGraph::new(n, e, f_node, f_edge, 3, &device);
        let config = GnsConfig {
            latent: 16,
            hidden_layers: 2,
            processor: WeightMode::Independent { layers: 2 },
            decoder: DecoderKind::Mean,
        };
        let model = randomize(config.init(f_node, f_edge, 2, &device), 4, None);
        let net = HostGns::new(&model);
        let idx = |v: &[i64]| v.iter().map(|&i| i as i32).collect::<Vec<_>>();
        let (nodes, edges) = (host(graph.nodes.clone()), host(graph.edges.clone()));
        let (senders, receivers) = (idx(&graph.senders_host), idx(&graph.receivers_host));
        let dh = host(random_matrix(n, net.latent(), 5, &device));
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("a thread pool");
            pool.install(|| {
                let (h, tape) = net.forward(&nodes, &edges, &senders, &receivers);
                let grads: Vec<Vec<f32>> = net
                    .backward(&tape, &dh)
                    .into_iter()
                    .map(|g| g.values)
                    .collect();
                (h, grads)
            })
        };
        let (one, two) = (run(1), run(2));
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&one.0), bits(&two.0), "latents");
        for (k, (a, b)) in one.1.iter().zip(&two.1).enumerate() {
            assert_eq!(bits(a), bits(b), "gradient {k}");
        }
    }
}
