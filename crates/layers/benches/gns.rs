//! Forward and training-step time of GNS-10-128 on flex, and where the forward time goes.
//!
//! `cargo bench --profile ci -p mrflow-layers --bench gns` (median of 5 runs after 2
//! warm-ups; every result is read back to the host). Env `GNS_BENCH_NODES` and
//! `GNS_BENCH_EDGES` change the graph size (default 3,200 nodes, 29,000 edges).
//!
//! Every op allocates its output, and glibc hands the freed [n_edge, 128] buffers (15 MB)
//! back to the kernel, so the next allocation page-faults them in again; with
//! `GLIBC_TUNABLES=glibc.malloc.mmap_threshold=4294967295:glibc.malloc.trim_threshold=17179869184`
//! the forward was about 25% faster here (1.9M against 0.43M minor page faults per run).

use std::time::Instant;

use burn::module::Module;
use burn::nn::LayerNormConfig;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Distribution, Int, Tensor, TensorData};
use mrflow_layers::{GnsConfig, aggregate, masked_mse};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const WARM_UPS: usize = 2;
const RUNS: usize = 5;

/// Median wall time of `f` in milliseconds.
fn median_ms<T>(mut f: impl FnMut() -> T) -> f64 {
    for _ in 0..WARM_UPS {
        std::hint::black_box(f());
    }
    let mut times: Vec<f64> = (0..RUNS)
        .map(|_| {
            let start = Instant::now();
            std::hint::black_box(f());
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[RUNS / 2]
}

/// Reads one element back, which forces the computation of `t` (on every backend) without
/// timing a copy of the whole result.
fn force(t: Tensor<2>) -> f32 {
    t.slice([0..1, 0..1]).into_scalar()
}

fn size(var: &str, default: usize) -> usize {
    std::env::var(var)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

struct Graph {
    nodes: Tensor<2>,
    edges: Tensor<2>,
    senders: Tensor<1, Int>,
    receivers: Tensor<1, Int>,
    target: Tensor<2>,
    mask: Tensor<1>,
}

fn graph(n: usize, e: usize, f_node: usize, f_edge: usize, dim: usize, device: &Device) -> Graph {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut index = || -> Vec<i64> { (0..e).map(|_| rng.random_range(0..n as i64)).collect() };
    let (senders, receivers) = (index(), index());
    let normal = Distribution::Normal(0.0, 1.0);
    let int = |v: Vec<i64>| Tensor::<1, Int>::from_data(TensorData::new(v, [e]), device);
    Graph {
        nodes: Tensor::random([n, f_node], normal, device),
        edges: Tensor::random([e, f_edge], normal, device),
        senders: int(senders),
        receivers: int(receivers),
        target: Tensor::random([n, dim], normal, device),
        mask: Tensor::ones([n], device),
    }
}

fn main() {
    let (n, e) = (
        size("GNS_BENCH_NODES", 3_200),
        size("GNS_BENCH_EDGES", 29_000),
    );
    let (f_node, f_edge, dim) = (30, 3, 2);
    let config = GnsConfig::default();
    let latent = config.latent;
    println!(
        "GNS-10-128 on flex: {n} nodes, {e} edges, f_node {f_node}, f_edge {f_edge}, dim {dim}, \
         {} parameters; {} threads available; median of {RUNS} after {WARM_UPS} warm-ups",
        config.num_params(f_node, f_edge, dim),
        std::thread::available_parallelism().map_or(0, |p| p.get()),
    );
    let device = Device::flex();
    device.seed(0);
    let g = graph(n, e, f_node, f_edge, dim, &device);
    let model = config.init(f_node, f_edge, dim, &device);
    let forward = || {
        model
            .forward(
                g.nodes.clone(),
                g.edges.clone(),
                g.senders.clone(),
                g.receivers.clone(),
            )
            .mean
            .into_data()
    };
    let report = |what: &str, ms: f64| println!("{what:<58} {ms:>9.2} ms");
    report("forward, whole model", median_ms(forward));

    // the pieces, on latents of the real size
    let (h, x) = model.encoder().forward(g.nodes.clone(), g.edges.clone());
    let layer = &model.processor().layers()[0];
    report(
        "  encoder (node and edge MLPs)",
        median_ms(|| {
            let (a, b) = model.encoder().forward(g.nodes.clone(), g.edges.clone());
            (force(a), force(b))
        }),
    );
    report(
        "  one processor layer (of 10)",
        median_ms(|| {
            let (a, b) = layer.forward(h.clone(), x.clone(), &g.senders, &g.receivers);
            (force(a), force(b))
        }),
    );
    let messages = layer.messages(&h, x.clone(), &g.senders, &g.receivers);
    report(
        "    edge update (messages)",
        median_ms(|| force(layer.messages(&h, x.clone(), &g.senders, &g.receivers))),
    );
    let mlp = layer.edge_mlp();
    report(
        "      W_s h, gathered by senders (and the same for receivers)",
        median_ms(|| force(mlp.block(1).forward(h.clone()).select(0, g.senders.clone()))),
    );
    let from_senders = mlp.block(1).forward(h.clone()).select(0, g.senders.clone());
    let from_receivers = mlp
        .block(2)
        .forward(h.clone())
        .select(0, g.receivers.clone());
    report(
        "      W_e e + b + both gathered projections",
        median_ms(|| {
            force(mlp.block(0).forward(x.clone()) + from_senders.clone() + from_receivers.clone())
        }),
    );
    let pre = mlp.block(0).forward(x.clone()) + from_senders + from_receivers;
    report(
        "      rest of the edge MLP (2 x (relu, linear), LayerNorm)",
        median_ms(|| force(mlp.finish(pre.clone()))),
    );
    report(
        "    node update (aggregate + node MLP + residual)",
        median_ms(|| force(layer.update_nodes(h.clone(), messages.clone(), &g.receivers))),
    );
    report(
        "      aggregate [n_edge, 128] -> [n_node, 128]",
        median_ms(|| force(aggregate(messages.clone(), g.receivers.clone(), n))),
    );
    let w = Tensor::<2>::random([latent, latent], Distribution::Normal(0.0, 0.1), &device);
    report(
        "      matmul [n_edge, 128] x [128, 128] (3 per edge MLP)",
        median_ms(|| force(x.clone().matmul(w.clone()))),
    );
    let bias = Tensor::<1>::zeros([latent], &device);
    report(
        "      linear [n_edge, 128] x [128, 128] + bias",
        median_ms(|| {
            force(burn::tensor::module::linear(
                x.clone(),
                w.clone(),
                Some(bias.clone()),
            ))
        }),
    );
    report(
        "      gather select [n_node, 128] -> [n_edge, 128]",
        median_ms(|| force(h.clone().select(0, g.senders.clone()))),
    );
    report(
        "      add [n_edge, 128]",
        median_ms(|| force(x.clone() + messages.clone())),
    );
    report(
        "      relu [n_edge, 128]",
        median_ms(|| force(burn::tensor::activation::relu(x.clone()))),
    );
    let norm = LayerNormConfig::new(latent).init(&device);
    report(
        "      LayerNorm [n_edge, 128]",
        median_ms(|| force(norm.forward(x.clone()))),
    );
    report(
        "  decoder",
        median_ms(|| force(model.decoder().forward(h.clone()).mean)),
    );

    // training step: forward, backward and Adam on the autodiff device
    let ad = Device::flex().autodiff();
    let g = graph(n, e, f_node, f_edge, dim, &ad);
    let mut model = Some(config.init(f_node, f_edge, dim, &ad));
    let mut optim = AdamConfig::new().init();
    let mut losses = Vec::new();
    let train = median_ms(|| {
        let m = model.take().expect("model");
        let out = m.forward(
            g.nodes.clone(),
            g.edges.clone(),
            g.senders.clone(),
            g.receivers.clone(),
        );
        let loss = masked_mse(out.mean, g.target.clone(), g.mask.clone());
        losses.push(loss.clone().into_scalar::<f32>());
        let grads = GradientsParams::from_grads(loss.backward(), &m);
        model = Some(optim.step(5e-4, m, grads));
    });
    report("training step (forward + backward + Adam)", train);
    println!(
        "  loss over the {} steps: {:.4} -> {:.4}",
        losses.len(),
        losses[0],
        losses[losses.len() - 1]
    );
    // make sure the last step's update ran
    let last = model.expect("model").num_params();
    std::hint::black_box(last);
}
