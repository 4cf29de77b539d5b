//! `bench sph [--steps N]`: particle-steps per second of the RPF scene at 3,200 and 12,800
//! particles, per engine, precision and compiled device, as ratios against the fused f64
//! engine measured in the same process.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand};

use mrflow_app::bench;
use mrflow_app::device::{DeviceArg, available};
use mrflow_sph::Scene;

/// mimalloc, as every mrflow binary (see the `mrflow_app` crate documentation).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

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
        /// Repeats (the median and range are reported).
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// Also time the tensor engine on these devices (default: every compiled one).
        #[arg(long, value_enum)]
        device: Vec<DeviceArg>,
        /// Particle spacings to time (3,200 and 12,800 particles for RPF).
        #[arg(long, default_values_t = vec![0.025, 0.0125])]
        dx: Vec<f64>,
        /// The result file.
        #[arg(long, default_value = "results/bench_sph.json")]
        results: PathBuf,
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
        /// The result file.
        #[arg(long, default_value = "results/bench/gns.json")]
        results: PathBuf,
    },
    /// Neighbour search: cell list and k-d tree on uniform random 2D points (periodic unit
    /// square, cutoff 3/sqrt(N), about 28 neighbours each).
    Neighbors {
        /// Point counts.
        #[arg(long, value_delimiter = ',', default_values_t = vec![3_200, 100_000, 1_000_000])]
        n: Vec<usize>,
        /// Timed searches per size and method (the median and range are reported).
        #[arg(long, default_value_t = 7)]
        repeats: usize,
        /// The result file.
        #[arg(long, default_value = "results/bench_neighbors.json")]
        results: PathBuf,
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
        /// The result file.
        #[arg(long, default_value = "results/bench_multires.json")]
        results: PathBuf,
    },
}

fn main() -> Result<()> {
    mrflow_app::keep_freed_memory();
    mrflow_app::init_logging();
    let all = |d: Vec<DeviceArg>| if d.is_empty() { available() } else { d };
    match Args::parse().what {
        What::Sph {
            scene,
            steps,
            repeats,
            device,
            dx,
            results,
        } => {
            let scene = Scene::load(&scene, &[])?;
            let rows = bench::sph::run(&scene, &dx, &all(device), steps, repeats)?;
            print!("{}", bench::sph::markdown(&rows));
            mrflow_app::results::write(&results, &rows)?;
        }
        What::Gns {
            device,
            repeats,
            layers,
            latent,
            radius,
            results,
        } => {
            let gns = mrflow_layers::GnsConfig {
                latent,
                processor: mrflow_layers::WeightMode::Independent { layers },
                ..Default::default()
            };
            println!(
                "GNS-{layers}-{latent}, 3,200 RPF particles, connectivity radius {radius}, f32; \
                 medians of {repeats} after a warm-up (range in brackets)"
            );
            let mut rows = Vec::new();
            for d in all(device) {
                rows.push(bench::bench_gns(gns, radius, &d.device()?, repeats)?);
            }
            print!("{}", bench::gns::markdown(&rows));
            mrflow_app::results::write(&results, &rows)?;
        }
        What::Neighbors {
            n,
            repeats,
            results,
        } => {
            println!("rayon threads: {}", rayon::current_num_threads());
            let mut rows = Vec::new();
            for n in n {
                rows.extend(bench::bench_neighbors(n, repeats)?);
            }
            print!("{}", bench::neighbors::markdown(&rows));
            mrflow_app::results::write(&results, &rows)?;
        }
        What::Multires {
            scene,
            dx,
            repeats,
            device,
            results,
        } => {
            let scene = Scene::load(&scene, &[])?;
            let dev = device.device()?;
            let rows = dx
                .iter()
                .map(|&dx| bench::bench_multires(&scene, dx, repeats, &dev))
                .collect::<Result<Vec<_>>>()?;
            print!("{}", bench::multires::markdown(&rows, device.burn_name()));
            mrflow_app::results::write(&results, &rows)?;
        }
    }
    Ok(())
}
