//! Profiling harness for the whole fused training step of `bench gns` (GNS-10-128 on the
//! 3,200-particle RPF benchmark state): the gradients (features, the host encoder and
//! processor forward and backward, the decoder and loss with Burn's autodiff) and Adam's
//! update, each timed, repeated:
//! `cargo run --profile ci -p mrflow-app --all-features --example train_step -- 10`.
//! For `perf record`; `bench gns` is the measurement. mimalloc as in the binaries.

use std::time::Instant;

use burn::optim::AdamConfig;
use burn::tensor::Device;
use mrflow_app::bench::Timing;
use mrflow_app::bench::gns::{RPF_BENCHMARK_RADIUS, benchmark_spec, rpf_benchmark_state};
use mrflow_data::loader::rollout_graph;
use mrflow_layers::{DecoderKind, GnsConfig, WeightMode};
use mrflow_learn::objective::{NextAcceleration, Objective};

#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> anyhow::Result<()> {
    mrflow_app::keep_freed_memory();
    let repeats: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let (meta, frames, types) = rpf_benchmark_state(RPF_BENCHMARK_RADIUS);
    let (spec, capacity) = benchmark_spec(&meta, &frames, &types)?;
    let bx = meta.periodic_box()?;
    let force = meta.external_force.as_ref();
    let mut host = rollout_graph(&meta, &bx, &frames, 6, &types, force, capacity)?;
    host.target_acceleration = Some(vec![1e-4; host.capacity.nodes * 2]);
    let gns = GnsConfig {
        latent: 128,
        hidden_layers: 2,
        processor: WeightMode::Independent { layers: 10 },
        decoder: DecoderKind::Mean,
    };
    let ad = Device::flex().autodiff();
    ad.seed(0);
    let g = host.to_device(&ad);
    let objective = NextAcceleration::new(gns, spec).with_host_backward(true);
    let mut model = objective.init(&ad)?;
    let mut optim = AdamConfig::new().init();
    let mut times = Vec::new();
    for k in 0..=repeats {
        let t0 = Instant::now();
        let (_, grads) = objective.gradients(&model, &host, &g)?;
        let t1 = t0.elapsed().as_secs_f64();
        model = optim.step(1e-4, model, grads);
        let _ = mrflow_learn::parameter_values(&model).first().copied();
        let t2 = t0.elapsed().as_secs_f64();
        eprintln!("{k}: gradients {t1:.3} s, Adam {:.3} s", t2 - t1);
        if k > 0 {
            times.push([t1, t2 - t1, t2]);
        }
    }
    for (i, name) in ["gradients", "adam", "total"].iter().enumerate() {
        let t = Timing::of(times.iter().map(|t| t[i]).collect());
        println!(
            "{name}: median {:.3} s ({:.3}-{:.3})",
            t.median, t.min, t.max
        );
    }
    Ok(())
}
