//! `family FAMILY.yaml --out DIR [--jobs n] [--resume]`: simulate a family of trajectories
//! of one scene (own seed and drawn parameters each), split by trajectory, into mrflow's
//! and LagrangeBench's layouts.

use std::path::PathBuf;

use anyhow::Result;
use clap::Parser;

use mrflow_app::device::DeviceArg;
use mrflow_app::family::{FamilyConfig, FamilyOptions, run_family};
use mrflow_app::simulate::Outcome;

/// mimalloc, as every mrflow binary (see the `mrflow_app` crate documentation).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Simulate a dataset family: many trajectories of one scene, split by trajectory.
#[derive(Parser)]
#[command(version)]
struct Args {
    /// Family file (YAML), e.g. configs/families/tgv2d.yaml.
    family: PathBuf,
    /// Family directory to write.
    #[arg(long)]
    out: PathBuf,
    /// Override a family key, e.g. --set trajectories.train=10 --set 'set=["t_end=1"]'.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
    /// Trajectories simulated at once.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Device for the tensor engine.
    #[arg(long, value_enum, default_value = "flex")]
    device: DeviceArg,
    /// Continue an interrupted family in --out.
    #[arg(long)]
    resume: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Only report what --out holds so far (complete members per split, wall time per
    /// member, the kinetic energy of a Taylor-Green family); simulates nothing.
    #[arg(long)]
    report: bool,
    /// Also write the run's summary (members, wall time per member), or the report, with
    /// the command, commit and machine to this result file.
    #[arg(long)]
    results: Option<PathBuf>,
}

fn main() -> Result<()> {
    mrflow_app::keep_freed_memory();
    mrflow_app::init_logging();
    let args = Args::parse();
    let config = FamilyConfig::load(&args.family, &args.overrides)?;
    if args.report {
        let r = mrflow_app::family::report(&args.family, &config, &args.out)?;
        println!("{}", serde_json::to_string_pretty(&r)?);
        if let Some(path) = &args.results {
            mrflow_app::results::write(path, &r)?;
        }
        return Ok(());
    }
    let device = args.device.device()?;
    let interrupt = mrflow_app::interrupt_flag()?;
    let opts = FamilyOptions {
        out: &args.out,
        resume: args.resume,
        device: &device,
        interrupt,
        progress: !args.quiet,
        jobs: args.jobs.max(1),
    };
    let summary = run_family(&args.family, &config, &opts)?;
    if let Some(path) = &args.results {
        mrflow_app::results::write(path, &summary)?;
    }
    tracing::info!(
        members = summary.members,
        ran = summary.ran,
        wall_s = summary.wall_s,
        member_wall_s = ?summary.member_wall_s,
        lagrangebench = summary.lagrangebench,
        "done"
    );
    if summary.outcome == Outcome::Interrupted {
        eprintln!(
            "interrupted; continue with: {}",
            mrflow_app::resume_command("family", &args.family, &args.out, &args.overrides)
        );
        std::process::exit(130);
    }
    Ok(())
}
