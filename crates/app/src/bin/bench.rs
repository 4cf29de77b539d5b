//! `bench sph [--steps N]`: particle-steps per second of the RPF scene at 3,200 and 12,800
//! particles, per engine, precision and compiled device, as ratios against the fused f64
//! engine measured in the same process.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand};

use mrflow_app::bench::{BenchCase, bench_gns, bench_multires, bench_sph};
use mrflow_app::device::{DeviceArg, available};
use mrflow_sph::{EngineKind, Precision, Scene};

/// Speed benchmarks.
#[derive(Parser)]
struct Args {
    #[command(subcommand)]
    what: What,
}

#[derive(Subcommand)]
enum What {
    /// SPH solver throughput on the RPF scene.
    Sph {
        /// Scene to time.
        #[arg(long, default_value = "configs/scenes/rpf2d.yaml")]
        scene: PathBuf,
        /// Timed steps per repeat.
        #[arg(long, default_value_t = 200)]
        steps: u64,
        /// Repeats (the median is reported).
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// Also time the tensor engine on these devices (default: every compiled one).
        #[arg(long, value_enum)]
        device: Vec<DeviceArg>,
        /// Particle spacings to time (3,200 and 12,800 particles for RPF).
        #[arg(long, default_values_t = vec![0.025, 0.0125])]
        dx: Vec<f64>,
    },
    /// Learned simulator (GNS-10-128 by default) on 3,200 RPF particles: rollout and
    /// training step times per device, and where a forward pass spends its time.
    Gns {
        /// Devices (default: every compiled one).
        #[arg(long, value_enum)]
        device: Vec<DeviceArg>,
        /// Repeats after one warm-up (the median is reported).
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// Message-passing steps (independent weights).
        #[arg(long, default_value_t = 10)]
        layers: usize,
        /// Latent width.
        #[arg(long, default_value_t = 128)]
        latent: usize,
        /// Connectivity radius (LagrangeBench RPF-2D: 0.036; 0.044 gives about 29k edges).
        #[arg(long, default_value_t = mrflow_app::bench::RPF_BENCHMARK_RADIUS)]
        radius: f64,
    },
    /// Split/merge pass (host plan, device apply) against a dual-resolution solver step.
    Multires {
        /// Dual-resolution scene (its fine region is moved by 3 dx to make work).
        #[arg(long, default_value = "configs/scenes/rpf2d_cross.yaml")]
        scene: PathBuf,
        /// Fine spacings: 1/56 and 1/316 give about 3,100 and 100,000 particles.
        #[arg(long, default_values_t = vec![1.0 / 56.0, 1.0 / 316.0])]
        dx: Vec<f64>,
        /// Repeats (the median is reported).
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        /// Device of the apply step.
        #[arg(long, value_enum, default_value = "flex")]
        device: DeviceArg,
    },
}

fn main() -> Result<()> {
    mrflow_app::init_logging();
    match Args::parse().what {
        What::Sph {
            scene,
            steps,
            repeats,
            device,
            dx,
        } => {
            let scene = Scene::load(&scene, &[])?;
            let devices = if device.is_empty() {
                available()
            } else {
                device
            };
            println!("| particles | engine | s/step | particle-steps/s | vs fused f64 |");
            println!("|---|---|---|---|---|");
            for &dx in &dx {
                let flex = DeviceArg::Flex.device()?;
                let mut runs = vec![
                    (EngineKind::Fused, Precision::F64, flex.clone()),
                    (EngineKind::Fused, Precision::F32, flex),
                ];
                for d in &devices {
                    let dev = d.device()?;
                    for p in [Precision::F64, Precision::F32] {
                        if dev.supports_dtype(match p {
                            Precision::F32 => burn::tensor::DType::F32,
                            Precision::F64 => burn::tensor::DType::F64,
                        }) {
                            runs.push((EngineKind::Tensor, p, dev.clone()));
                        }
                    }
                }
                let mut base = None;
                for (engine, precision, dev) in runs {
                    let steps = if engine == EngineKind::Tensor && is_wgpu(&dev) {
                        (steps / 10).max(5)
                    } else {
                        steps
                    };
                    let case = BenchCase {
                        dx,
                        engine,
                        precision,
                        warmup: 5,
                        steps,
                        repeats,
                    };
                    let r = bench_sph(&scene, case, &dev)?;
                    let b = *base.get_or_insert(r.particle_steps_per_second);
                    println!(
                        "| {} | {} | {:.3e} | {:.3e} | {:.2} |",
                        r.n,
                        r.engine,
                        r.seconds_per_step,
                        r.particle_steps_per_second,
                        r.particle_steps_per_second / b
                    );
                }
            }
        }
        What::Gns {
            device,
            repeats,
            layers,
            latent,
            radius,
        } => {
            let devices = if device.is_empty() {
                available()
            } else {
                device
            };
            let gns = mrflow_layers::GnsConfig {
                latent,
                processor: mrflow_layers::WeightMode::Independent { layers },
                ..Default::default()
            };
            println!(
                "GNS-{layers}-{latent}, 3,200 RPF particles, connectivity radius {radius}, f32; \
                 ratios against the first device"
            );
            println!(
                "| device | nodes | edges | params | rollout ms/step (burn) | rollout ms/step (fused) | fused vs burn | graph (host) ms | features / encoder / processor / decoder ms (burn) | encoder + processor ms (fused) | train s/step | train steps/s | rollout (burn) vs first | train vs first |"
            );
            println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
            let mut base: Option<(f64, f64)> = None;
            let or_dash = |v: Option<f64>, digits: usize| {
                v.map_or("-".to_string(), |v| format!("{v:.digits$}"))
            };
            for d in devices {
                let r = bench_gns(gns, radius, &d.device()?, repeats)?;
                let b = *base.get_or_insert((r.rollout_ms, r.train_s));
                println!(
                    "| {d:?} | {} | {} | {} | {:.1} | {} | {} | {:.1} | {:.1} / {:.1} / {:.1} / {:.1} | {} | {:.3} | {:.2} | {:.2} | {:.2} |",
                    r.nodes,
                    r.edges,
                    r.params,
                    r.rollout_ms,
                    or_dash(r.fused_rollout_ms, 1),
                    or_dash(r.fused_rollout_ms.map(|f| f / r.rollout_ms), 3),
                    r.graph_ms,
                    r.pieces_ms[0],
                    r.pieces_ms[1],
                    r.pieces_ms[2],
                    r.pieces_ms[3],
                    or_dash(r.fused_latents_ms, 1),
                    r.train_s,
                    1.0 / r.train_s,
                    r.rollout_ms / b.0,
                    r.train_s / b.1
                );
            }
        }
        What::Multires {
            scene,
            dx,
            repeats,
            device,
        } => {
            let scene = Scene::load(&scene, &[])?;
            let dev = device.device()?;
            println!(
                "| particles | capacity | splits | merges | ungrouped | plan (host) s | apply ({device:?}) s | solver step s | plan / step | apply / step |"
            );
            println!("|---|---|---|---|---|---|---|---|---|---|");
            for &dx in &dx {
                let r = bench_multires(&scene, dx, repeats, &dev)?;
                println!(
                    "| {} | {} | {} | {} | {} | {:.3e} | {:.3e} | {:.3e} | {:.2} | {:.2} |",
                    r.n,
                    r.capacity,
                    r.splits,
                    r.merges,
                    r.ungrouped,
                    r.plan_s,
                    r.apply_s,
                    r.step_s,
                    r.plan_s / r.step_s,
                    r.apply_s / r.step_s
                );
            }
        }
    }
    Ok(())
}

/// wgpu may run on a software driver, which is slow: time fewer steps there.
fn is_wgpu(dev: &burn::tensor::Device) -> bool {
    format!("{dev:?}").contains("Wgpu")
}
