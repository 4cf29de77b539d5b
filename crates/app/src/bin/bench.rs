//! `bench sph [--steps N]`: particle-steps per second of the RPF scene at 3,200 and 12,800
//! particles, per engine, precision and compiled device, as ratios against the fused f64
//! engine measured in the same process.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand};

use mrflow_app::bench::{BenchCase, bench_multires, bench_sph};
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
