//! `validate [--quick] [--out DIR]`: RPF profile errors at t = 1, 2, 5 for dx = 0.05,
//! 0.025, 0.0125 and the Taylor-Green energy decay at three resolutions, with plots.

use std::path::PathBuf;

use anyhow::Result;
use clap::Parser;

use mrflow_app::device::DeviceArg;
use mrflow_app::validate::{Plan, validate};
use mrflow_sph::Scene;

/// mimalloc, as every mrflow binary (see the `mrflow_app` crate documentation).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Validate the SPH solver against the analytic RPF and Taylor-Green solutions.
#[derive(Parser)]
struct Args {
    /// Output directory for the report and plots.
    #[arg(long, default_value = "out/validation")]
    out: PathBuf,
    /// RPF scene.
    #[arg(long, default_value = "configs/scenes/rpf2d.yaml")]
    rpf: PathBuf,
    /// Taylor-Green scene.
    #[arg(long, default_value = "configs/scenes/tgv2d.yaml")]
    tgv: PathBuf,
    /// Override a key of both scenes (e.g. --set engine=tensor).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
    /// Coarser, shorter runs (minutes instead of tens of minutes).
    #[arg(long)]
    quick: bool,
    /// Device for the tensor engine.
    #[arg(long, value_enum, default_value = "flex")]
    device: DeviceArg,
    /// The result file (default: results/validation.json, or validation_quick.json with
    /// --quick).
    #[arg(long)]
    results: Option<PathBuf>,
}

fn main() -> Result<()> {
    mrflow_app::keep_freed_memory();
    mrflow_app::init_logging();
    let args = Args::parse();
    let device = args.device.device()?;
    let rpf = Scene::load(&args.rpf, &args.overrides)?;
    let tgv = Scene::load(&args.tgv, &args.overrides)?;
    let results = args.results.unwrap_or_else(|| {
        let name = if args.quick {
            "validation_quick"
        } else {
            "validation"
        };
        PathBuf::from(format!("results/{name}.json"))
    });
    let v = validate(&rpf, &tgv, Plan::new(args.quick), &args.out, &device)?;
    let report = v.markdown();
    print!("{report}");
    mrflow_io::write_atomic_bytes(&args.out.join("report.md"), report.as_bytes())?;
    mrflow_app::results::write(&results, &v)?;
    println!(
        "\nplots in {}, figures in {}",
        args.out.display(),
        results.display()
    );
    Ok(())
}
