//! Profiling harness for the host training pass: [`HostGns`] forward and backward of
//! GNS-10-128 on a random graph of 3,200 nodes and 19,652 edges (the size of `bench gns`'s
//! RPF state), repeated, each timed, beside the fused inference forward
//! ([`mrflow_layers::FusedGns::latents`], no tape) of the same graph as the in-process baseline:
//! `cargo run --profile ci --workspace --all-features --example host_step -- 10`.
//! For `perf record`; `bench gns` is the measurement. mimalloc as in the binaries.

use std::time::Instant;

use burn::tensor::Device;
use mrflow_app::bench::Timing;
use mrflow_layers::backprop::HostGns;
use mrflow_layers::{DecoderKind, FusedGns, GnsConfig, WeightMode};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    mrflow_app::keep_freed_memory();
    let repeats: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let (n, e, f_node, f_edge) = (3200usize, 19652usize, 16usize, 3usize);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut uniform =
        |k: usize| -> Vec<f32> { (0..k).map(|_| rng.random_range(-1.0..1.0)).collect() };
    let (nodes, edges, dh) = (uniform(n * f_node), uniform(e * f_edge), uniform(n * 128));
    let mut index = || -> Vec<i32> { (0..e).map(|_| rng.random_range(0..n as i32)).collect() };
    let (senders, mut receivers) = (index(), index());
    receivers.sort_unstable();
    let config = GnsConfig {
        latent: 128,
        hidden_layers: 2,
        processor: WeightMode::Independent { layers: 10 },
        decoder: DecoderKind::Mean,
    };
    let model = config.init(f_node, f_edge, 2, &Device::flex());
    let net = HostGns::new(&model);
    let fused = FusedGns::new(&model);
    let mut times = Vec::new();
    for k in 0..=repeats {
        let t0 = Instant::now();
        let (h, tape) = net.forward(&nodes, &edges, &senders, &receivers);
        let t1 = t0.elapsed().as_secs_f64();
        let grads = net.backward(&tape, &dh);
        let t2 = t0.elapsed().as_secs_f64();
        std::hint::black_box((h, grads));
        let t3 = Instant::now();
        std::hint::black_box(fused.latents(&nodes, &edges, &senders, &receivers));
        let inference = t3.elapsed().as_secs_f64();
        eprintln!(
            "{k}: forward {t1:.3} s, backward {:.3} s, inference {inference:.3} s",
            t2 - t1
        );
        if k > 0 {
            times.push([t1, t2 - t1, t2, inference, t2 / inference]);
        }
    }
    let names = [
        ("forward", " s"),
        ("backward", " s"),
        ("total", " s"),
        ("inference", " s"),
        ("total/inference", ""),
    ];
    for (i, (name, unit)) in names.iter().enumerate() {
        let t = Timing::of(times.iter().map(|t| t[i]).collect());
        println!(
            "{name}: median {:.3}{unit} ({:.3}-{:.3})",
            t.median, t.min, t.max
        );
    }
}
