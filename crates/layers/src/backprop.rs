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

/// Rows per parallel task of the element-wise loops.
const ROWS: usize = 256;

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
    assert!(
        dst.len() >= m * n && a.len() >= m * k && b.len() >= k * n,
        "mm: [{m}, {k}] x [{k}, {n}] does not fit slices of {}, {} and {}",
        a.len(),
        b.len(),
        dst.len()
    );
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !acc {
            dst[..m * n].fill(0.0);
        }
        return;
    }
    // strides of op(a) [m, k] and op(b) [k, n]: (column, row)
    let (a_cs, a_rs) = if at { (m as isize, 1) } else { (1, k as isize) };
    let (b_cs, b_rs) = if bt { (k as isize, 1) } else { (1, n as isize) };
    // SAFETY: the asserts keep every access inside the three slices (op(a) reads
    // a[p * m + i] or a[i * k + p] for i < m, p < k; likewise b), and `dst` is a unique
    // borrow aliasing neither input.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            acc,
            a.as_ptr(),
            a_cs,
            a_rs,
            b.as_ptr(),
            b_cs,
            b_rs,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::Rayon(rayon::current_num_threads()),
        );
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
    p.val()
        .into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("a float tensor converted to f32 reads back as f32")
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
}

/// A LayerNorm on the host.
struct Ln {
    g: Vec<f32>,
    b: Option<Vec<f32>>,
    g_id: ParamId,
    b_id: Option<ParamId>,
}

impl Ln {
    fn new(n: &LayerNorm) -> Self {
        Self {
            g: values(&n.gamma),
            b: n.beta.as_ref().map(values),
            g_id: n.gamma.id,
            b_id: n.beta.as_ref().map(|b| b.id),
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
}

/// An MLP on the host: the first layer in input blocks (only the first has a bias), the
/// hidden layers, an optional LayerNorm.
struct HostMlp {
    input: Vec<Lin>,
    hidden: Vec<Lin>,
    norm: Option<Ln>,
}

/// What an MLP's backward pass needs: the ReLU outputs and the normalised output.
struct MlpTape {
    rows: usize,
    /// `relu(z_i)` of every layer but the last, `[rows, width]` each.
    relu: Vec<Vec<f32>>,
    /// `(z_L - mean) inv` and `inv` per row, with a LayerNorm.
    xhat: Vec<f32>,
    inv: Vec<f32>,
}

/// Gradients of an MLP.
struct MlpGrad {
    input: Vec<LinGrad>,
    hidden: Vec<LinGrad>,
    norm: Option<(Vec<f32>, Option<Vec<f32>>)>,
}

impl HostMlp {
    fn new(m: &Mlp) -> Self {
        Self {
            input: (0..m.num_blocks()).map(|i| Lin::new(m.block(i))).collect(),
            hidden: m.hidden().iter().map(Lin::new).collect(),
            norm: m.norm().map(Ln::new),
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
                    n.b.as_ref().map(|b| vec![0.0; b.len()]),
                )
            }),
        }
    }

    /// `[rows, width]` filled with the first layer's bias.
    fn start(&self, rows: usize) -> Vec<f32> {
        let w = self.width();
        match &self.input[0].b {
            Some(b) => b.iter().copied().cycle().take(rows * w).collect(),
            None => vec![0.0; rows * w],
        }
    }

    /// The rest of the MLP after the first layer's pre-activation `pre`: the output and
    /// the tape.
    fn finish(&self, pre: Vec<f32>, rows: usize) -> (Vec<f32>, MlpTape) {
        let mut x = pre;
        let mut relu = Vec::with_capacity(self.hidden.len());
        for l in &self.hidden {
            x.par_iter_mut().for_each(|v| *v = v.max(0.0));
            let mut z = match &l.b {
                Some(b) => b.iter().copied().cycle().take(rows * l.d_out).collect(),
                None => vec![0.0; rows * l.d_out],
            };
            mm(&mut z, &x, false, &l.w, false, rows, l.d_in, l.d_out, true);
            relu.push(std::mem::replace(&mut x, z));
        }
        let (mut xhat, mut inv) = (Vec::new(), Vec::new());
        if let Some(n) = &self.norm {
            let d = n.g.len();
            let eps = LAYER_NORM_EPSILON as f32;
            inv = vec![0.0; rows];
            xhat = vec![0.0; rows * d];
            x.par_chunks_mut(d)
                .zip(xhat.par_chunks_mut(d))
                .zip(inv.par_iter_mut())
                .for_each(|((row, xh), iv)| {
                    let mean = row.iter().sum::<f32>() / d as f32;
                    let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / d as f32;
                    *iv = 1.0 / (var + eps).sqrt();
                    for (k, (v, h)) in row.iter_mut().zip(xh.iter_mut()).enumerate() {
                        *h = (*v - mean) * *iv;
                        *v = *h * n.g[k] + n.b.as_ref().map_or(0.0, |b| b[k]);
                    }
                });
        }
        (
            x,
            MlpTape {
                rows,
                relu,
                xhat,
                inv,
            },
        )
    }

    /// Backward through [`HostMlp::finish`]: accumulates the hidden layers' and the norm's
    /// gradients into `g` and returns the gradient of the first layer's pre-activation
    /// (the caller owns the first layer's inputs).
    fn backward(&self, tape: &MlpTape, dy: Vec<f32>, g: &mut MlpGrad) -> Vec<f32> {
        let rows = tape.rows;
        let mut dz = dy;
        if let (Some(n), Some((dg, db))) = (&self.norm, g.norm.as_mut()) {
            let d = n.g.len();
            // parameter gradients first: they need dy
            let mut sum_g = vec![0.0f32; d];
            let prod: Vec<f32> = dz.par_iter().zip(&tape.xhat).map(|(a, b)| a * b).collect();
            add_column_sums(&mut sum_g, &prod);
            for (a, v) in dg.iter_mut().zip(&sum_g) {
                *a += v;
            }
            if let Some(db) = db {
                add_column_sums(db, &dz);
            }
            dz.par_chunks_mut(d)
                .zip(tape.xhat.par_chunks(d))
                .zip(tape.inv.par_iter())
                .for_each(|((row, xh), &iv)| {
                    let (mut m1, mut m2) = (0.0f32, 0.0f32);
                    for k in 0..d {
                        let gd = row[k] * n.g[k];
                        m1 += gd;
                        m2 += gd * xh[k];
                    }
                    let (m1, m2) = (m1 / d as f32, m2 / d as f32);
                    for k in 0..d {
                        row[k] = iv * (row[k] * n.g[k] - m1 - xh[k] * m2);
                    }
                });
        }
        for (i, l) in self.hidden.iter().enumerate().rev() {
            let a = &tape.relu[i];
            let lg = &mut g.hidden[i];
            mm(&mut lg.w, a, true, &dz, false, l.d_in, rows, l.d_out, true);
            if let Some(db) = lg.b.as_mut() {
                add_column_sums(db, &dz);
            }
            let mut da = vec![0.0f32; rows * l.d_in];
            mm(
                &mut da, &dz, false, &l.w, true, rows, l.d_out, l.d_in, false,
            );
            da.par_iter_mut().zip(a).for_each(|(d, &a)| {
                if a <= 0.0 {
                    *d = 0.0;
                }
            });
            dz = da;
        }
        dz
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
        out.par_chunks_mut(stride).enumerate().for_each(|(i, row)| {
            let dst = &mut row[at..at + cols];
            for &e in &self.order[self.offsets[i]..self.offsets[i + 1]] {
                for (d, v) in dst.iter_mut().zip(&x[e * cols..(e + 1) * cols]) {
                    *d += v;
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
            let mut pre = mlp.start(rows);
            let l = &mlp.input[0];
            mm(&mut pre, x, false, &l.w, false, rows, l.d_in, l.d_out, true);
            mlp.finish(pre, rows)
        };
        let (mut h, node_encoder) = encode(&self.node_encoder, nodes, n_node);
        let (mut e, edge_encoder) = encode(&self.edge_encoder, &edges, n_edge);
        let by_receiver = Groups::by(&receivers, n_node);
        let by_sender = Groups::by(&senders, n_node);
        let total = self.layers.len() * self.repeat;
        let mut steps = Vec::with_capacity(total);
        for (i, l) in self.schedule().enumerate() {
            let layer = &self.layers[l];
            let w = layer.edge.width();
            let mut p = vec![0.0f32; n_node * 2 * w];
            mm(
                &mut p,
                &h,
                false,
                &layer.sr,
                false,
                n_node,
                lat,
                2 * w,
                false,
            );
            let mut pre = layer.edge.start(n_edge);
            pre.par_chunks_mut(w).enumerate().for_each(|(t, row)| {
                let (ps, pr) = (senders[t] * 2 * w, receivers[t] * 2 * w + w);
                for (k, o) in row.iter_mut().enumerate() {
                    *o += p[ps + k] + p[pr + k];
                }
            });
            let we = &layer.edge.input[0];
            mm(&mut pre, &e, false, &we.w, false, n_edge, lat, w, true);
            let (m, edge_tape) = layer.edge.finish(pre, n_edge);
            let mut agg = vec![0.0f32; n_node * lat];
            by_receiver.sum_into(&mut agg, lat, 0, &m, lat);
            let mut npre = layer.node.start(n_node);
            let (uh, ua) = (&layer.node.input[0], &layer.node.input[1]);
            mm(
                &mut npre, &h, false, &uh.w, false, n_node, lat, uh.d_out, true,
            );
            mm(
                &mut npre, &agg, false, &ua.w, false, n_node, lat, ua.d_out, true,
            );
            let (u, node_tape) = layer.node.finish(npre, n_node);
            let h_in = h.clone();
            h.par_iter_mut().zip(&u).for_each(|(x, d)| *x += d);
            let e_in = if i + 1 < total {
                let e_in = e.clone();
                e.par_iter_mut().zip(&m).for_each(|(x, d)| *x += d);
                e_in
            } else {
                std::mem::take(&mut e)
            };
            steps.push(StepTape {
                h: h_in,
                e: e_in,
                agg,
                edge: edge_tape,
                node: node_tape,
            });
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
        let schedule: Vec<usize> = self.schedule().collect();
        for (i, &l) in schedule.iter().enumerate().rev() {
            let (layer, st) = (&self.layers[l], &tape.steps[i]);
            let (eg, ng, dsr) = &mut grads[l];
            // node update h' = h + node_mlp([h, agg])
            let dnpre = layer.node.backward(&st.node, dh.clone(), ng);
            layer.node.first_layer_grads(0, &st.h, &dnpre, n_node, ng);
            layer.node.first_layer_grads(1, &st.agg, &dnpre, n_node, ng);
            let (uh, ua) = (&layer.node.input[0], &layer.node.input[1]);
            mm(
                &mut dh, &dnpre, false, &uh.w, true, n_node, uh.d_out, lat, true,
            );
            let mut dagg = vec![0.0f32; n_node * lat];
            mm(
                &mut dagg, &dnpre, false, &ua.w, true, n_node, ua.d_out, lat, false,
            );
            // messages: the aggregation and the edge residual e' = e + m
            let mut dm = de.clone();
            dm.par_chunks_mut(lat).enumerate().for_each(|(t, row)| {
                let r = tape.receivers[t] * lat;
                for (d, v) in row.iter_mut().zip(&dagg[r..r + lat]) {
                    *d += v;
                }
            });
            let dpre = layer.edge.backward(&st.edge, dm, eg);
            let w = layer.edge.width();
            layer.edge.first_layer_grads(0, &st.e, &dpre, n_edge, eg);
            let we = &layer.edge.input[0];
            mm(&mut de, &dpre, false, &we.w, true, n_edge, w, lat, true);
            // the projections P = h [W_s | W_r], gathered by sender and receiver
            let mut dp = vec![0.0f32; n_node * 2 * w];
            tape.by_sender.sum_into(&mut dp, 2 * w, 0, &dpre, w);
            tape.by_receiver.sum_into(&mut dp, 2 * w, w, &dpre, w);
            mm(dsr, &st.h, true, &dp, false, lat, n_node, 2 * w, true);
            mm(
                &mut dh,
                &dp,
                false,
                &layer.sr,
                true,
                n_node,
                2 * w,
                lat,
                true,
            );
        }
        let mut out = Vec::new();
        // the encoders: only their parameters' gradients are needed
        let mut g = self.node_encoder.zeros();
        let dpre = self.node_encoder.backward(&tape.node_encoder, dh, &mut g);
        self.node_encoder
            .first_layer_grads(0, &tape.nodes, &dpre, n_node, &mut g);
        self.node_encoder.collect(g, &mut out);
        let mut g = self.edge_encoder.zeros();
        let dpre = self.edge_encoder.backward(&tape.edge_encoder, de, &mut g);
        self.edge_encoder
            .first_layer_grads(0, &tape.edges, &dpre, n_edge, &mut g);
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
    fn compare(mode: WeightMode, seed: u64) -> f32 {
        let device = Device::flex().autodiff();
        let (n, e, f_node, f_edge) = (40, 200, 7, 3);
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
            let worst = compare(mode, 10 * k as u64 + 1);
            // measured 5.7e-7 to 1.1e-6
            assert!(
                worst < 1e-4,
                "{mode:?}: worst relative gradient error {worst}"
            );
        }
    }
}
