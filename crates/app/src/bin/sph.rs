//! `sph SCENE.yaml --out DIR [--set key=value ...]`: simulate a scene and write its dataset
//! and pictures.

use std::path::PathBuf;

use anyhow::Result;
use clap::Parser;

use mrflow_app::device::DeviceArg;
use mrflow_app::simulate::{Outcome, RunOptions, run_scene};
use mrflow_sph::Scene;

/// mimalloc, as every mrflow binary (see the `mrflow_app` crate documentation).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Simulate an SPH scene and write its trajectory dataset and pictures.
#[derive(Parser)]
#[command(version)]
struct Args {
    /// Scene file (YAML), e.g. configs/scenes/rpf2d.yaml.
    scene: PathBuf,
    /// Dataset directory to write.
    #[arg(long)]
    out: PathBuf,
    /// Override a scene key, e.g. --set t_end=2 --set fluid.viscosity=0.05.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
    /// Device for the tensor engine (`--set engine=tensor`).
    #[arg(long, value_enum, default_value = "flex")]
    device: DeviceArg,
    /// Continue an interrupted run in --out.
    #[arg(long)]
    resume: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Skip the pictures.
    #[arg(long)]
    no_pictures: bool,
    /// Stop after this many steps (resumable with --resume).
    #[arg(long)]
    max_steps: Option<u64>,
    /// Seconds of wall time between dataset flushes (each rewrites trajectory.npz, so
    /// long runs want a larger value).
    #[arg(long, default_value_t = 30)]
    flush_every: u64,
    /// Also write the run's summary (steps, frames, wall time, throughput) with the
    /// command, commit and machine to this result file.
    #[arg(long)]
    results: Option<PathBuf>,
}

fn main() -> Result<()> {
    mrflow_app::keep_freed_memory();
    mrflow_app::init_logging();
    let args = Args::parse();
    let scene = Scene::load(&args.scene, &args.overrides)?;
    let device = args.device.device()?;
    let interrupt = mrflow_app::interrupt_flag()?;
    let opts = RunOptions {
        resume: args.resume,
        interrupt,
        progress: !args.quiet,
        max_steps: args.max_steps,
        flush_interval: std::time::Duration::from_secs(args.flush_every.max(1)),
        ..RunOptions::new(&args.out, &device)
    };
    let summary = run_scene(&scene, &opts)?;
    if let Some(path) = &args.results {
        mrflow_app::results::write(path, &summary)?;
    }
    tracing::info!(
        steps = summary.steps,
        frames = summary.frames,
        wall_s = summary.wall.as_secs_f64(),
        particle_steps_per_s = format!("{:.3e}", summary.particle_steps_per_second),
        engine = %summary.engine,
        "done"
    );
    if summary.outcome == Outcome::Interrupted {
        eprintln!(
            "interrupted after {} steps; continue with: {}",
            summary.steps,
            mrflow_app::resume_command("sph", &args.scene, &args.out, &args.overrides)
        );
        std::process::exit(130);
    }
    if !args.no_pictures {
        let written = mrflow_app::pictures::dataset_pictures(&args.out)?;
        for p in written {
            tracing::info!(picture = %p.display(), "wrote");
        }
    }
    Ok(())
}
