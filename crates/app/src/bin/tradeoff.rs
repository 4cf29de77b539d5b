//! `tradeoff [--times 1,2] [--out DIR]`: accuracy against cost of dual resolution on the
//! reverse Poiseuille flow (fine only, coarse only, two dual-resolution set-ups), as a
//! Markdown table, JSON and two plots.

use std::path::PathBuf;

use anyhow::Result;
use clap::Parser;

use mrflow_app::device::DeviceArg;
use mrflow_app::tradeoff::{TradeScenes, markdown, plot, run_tradeoff};
use mrflow_sph::Scene;

/// mimalloc, as every mrflow binary (see the `mrflow_app` crate documentation).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Compare fine-only, coarse-only and dual-resolution RPF runs.
#[derive(Parser)]
struct Args {
    /// Output directory.
    #[arg(long, default_value = "out/tradeoff")]
    out: PathBuf,
    /// Times at which the profiles are compared (ascending, comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    times: Vec<f64>,
    /// Single-resolution scene.
    #[arg(long, default_value = "configs/scenes/rpf2d.yaml")]
    single: PathBuf,
    /// Dual-resolution scene with bands along the flow.
    #[arg(long, default_value = "configs/scenes/rpf2d_mr.yaml")]
    bands: PathBuf,
    /// Dual-resolution scene with the interface across the flow.
    #[arg(long, default_value = "configs/scenes/rpf2d_cross.yaml")]
    crossing: PathBuf,
    /// Override a key of the dual scenes (e.g. --set dx=0.025 for a quick look).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
    /// Device for the split/merge apply step.
    #[arg(long, value_enum, default_value = "flex")]
    device: DeviceArg,
    /// The result file (the figures with the command, commit and machine).
    #[arg(long, default_value = "results/tradeoff.json")]
    results: PathBuf,
}

fn main() -> Result<()> {
    mrflow_app::keep_freed_memory();
    mrflow_app::init_logging();
    let args = Args::parse();
    let device = args.device.device()?;
    std::fs::create_dir_all(&args.out)?;
    let single = Scene::load(&args.single, &[])?;
    let bands = Scene::load(&args.bands, &args.overrides)?;
    let crossing = Scene::load(&args.crossing, &args.overrides)?;
    let scenes = TradeScenes {
        single: &single,
        bands: &bands,
        crossing: &crossing,
    };
    let runs = run_tradeoff(&scenes, &args.times, &device, |m| tracing::info!("{m}"))?;
    let mut report = String::from(
        "Reverse Poiseuille flow: relative L2 error of u_x(y) in 40 bins, over all particles \
         and over those inside / outside the fine region (the bands scene's for the \
         single-resolution runs), and run time per simulated time unit\n\n",
    );
    report += &markdown(&runs);
    for r in runs.iter().filter(|r| r.splits + r.merges > 0) {
        report += &format!(
            "\n{}: worst pass changed the mass by {:.1e} and the momentum by {:.1e} (relative)\n",
            r.label, r.conservation.0, r.conservation.1
        );
    }
    print!("{report}");
    mrflow_io::write_atomic_bytes(&args.out.join("report.md"), report.as_bytes())?;
    mrflow_app::results::write(&args.results, &runs)?;
    plot(&args.out, &runs)?;
    println!(
        "\nplots in {}, figures in {}",
        args.out.display(),
        args.results.display()
    );
    Ok(())
}
