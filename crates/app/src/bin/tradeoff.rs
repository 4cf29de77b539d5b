//! `tradeoff [--case rpf|wake] [--times 1,2] [--out DIR]`: accuracy against cost of dual
//! resolution. `rpf` (the default): the reverse Poiseuille flow (fine only, coarse only,
//! two dual-resolution set-ups) against the analytic series. `wake`: the cylinder wake
//! (coarse only and dual resolution against fine only: drag, Strouhal number, the wake's
//! velocity profile). A Markdown table, JSON and plots.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, ValueEnum};

use mrflow_app::device::DeviceArg;
use mrflow_app::tradeoff::{
    TradeScenes, WakeScenes, markdown, plot, run_tradeoff, run_wake_tradeoff, wake_markdown,
    wake_plot, wake_reference_markdown,
};
use mrflow_sph::Scene;

/// mimalloc, as every mrflow binary (see the `mrflow_app` crate documentation).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Which comparison.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Case {
    /// Reverse Poiseuille flow against its analytic series.
    Rpf,
    /// The cylinder wake against its fine-only run.
    Wake,
}

/// Compare fine-only, coarse-only and dual-resolution runs.
#[derive(Parser)]
struct Args {
    /// Which comparison.
    #[arg(long, value_enum, default_value = "rpf")]
    case: Case,
    /// Output directory (default out/tradeoff, out/tradeoff_wake).
    #[arg(long)]
    out: Option<PathBuf>,
    /// RPF: times at which the profiles are compared (ascending, comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    times: Vec<f64>,
    /// RPF: single-resolution scene.
    #[arg(long, default_value = "configs/scenes/rpf2d.yaml")]
    single: PathBuf,
    /// RPF: dual-resolution scene with bands along the flow.
    #[arg(long, default_value = "configs/scenes/rpf2d_mr.yaml")]
    bands: PathBuf,
    /// RPF: dual-resolution scene with the interface across the flow.
    #[arg(long, default_value = "configs/scenes/rpf2d_cross.yaml")]
    crossing: PathBuf,
    /// Wake: single-resolution scene.
    #[arg(long, default_value = "configs/scenes/cylinder2d.yaml")]
    wake_single: PathBuf,
    /// Wake: dual-resolution scenes (comma-separated).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "configs/scenes/cylinder2d_dual.yaml,configs/scenes/cylinder2d_dual_band.yaml"
    )]
    wake_dual: Vec<PathBuf>,
    /// Wake: the dual solver with everything fine, the second reference ("" for none).
    #[arg(long, default_value = "configs/scenes/cylinder2d_dual_allfine.yaml")]
    wake_dual_all_fine: PathBuf,
    /// Wake: end of the runs.
    #[arg(long, default_value_t = 12.0)]
    t_end: f64,
    /// Wake: start of the averages.
    #[arg(long, default_value_t = 6.0)]
    average_from: f64,
    /// Override a key of the dual scenes (e.g. --set dx=0.025 for a quick look).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
    /// Device for the split/merge apply step.
    #[arg(long, value_enum, default_value = "flex")]
    device: DeviceArg,
    /// The result file (the figures with the command, commit and machine; default
    /// results/tradeoff.json, results/tradeoff_wake.json).
    #[arg(long)]
    results: Option<PathBuf>,
}

fn main() -> Result<()> {
    mrflow_app::keep_freed_memory();
    mrflow_app::init_logging();
    let args = Args::parse();
    let device = args.device.device()?;
    let (out, results) = match args.case {
        Case::Rpf => ("out/tradeoff", "results/tradeoff.json"),
        Case::Wake => ("out/tradeoff_wake", "results/tradeoff_wake.json"),
    };
    let out = args.out.clone().unwrap_or_else(|| out.into());
    let results = args.results.clone().unwrap_or_else(|| results.into());
    std::fs::create_dir_all(&out)?;
    let report = match args.case {
        Case::Rpf => {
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
                "Reverse Poiseuille flow: relative L2 error of u_x(y) in 40 bins, over all \
                 particles and over those inside / outside the fine region (the bands scene's \
                 for the single-resolution runs), and run time per simulated time unit\n\n",
            );
            report += &markdown(&runs);
            for r in runs.iter().filter(|r| r.splits + r.merges > 0) {
                report += &format!(
                    "\n{}: worst pass changed the mass by {:.1e} and the momentum by {:.1e} \
                     (relative)\n",
                    r.label, r.conservation.0, r.conservation.1
                );
            }
            mrflow_app::results::write(&results, &runs)?;
            plot(&out, &runs)?;
            report
        }
        Case::Wake => {
            let single = Scene::load(&args.wake_single, &[])?;
            let dual = (args.wake_dual.iter())
                .map(|p| Scene::load(p, &args.overrides))
                .collect::<Result<Vec<_>, _>>()?;
            let all_fine = (!args.wake_dual_all_fine.as_os_str().is_empty())
                .then(|| Scene::load(&args.wake_dual_all_fine, &args.overrides))
                .transpose()?;
            let scenes = WakeScenes {
                single: &single,
                dual: &dual,
                dual_all_fine: all_fine.as_ref(),
            };
            let runs = run_wake_tradeoff(&scenes, args.t_end, args.average_from, &device, |m| {
                tracing::info!("{m}")
            })?;
            let mut report = format!(
                "Cylinder wake, Re = 100: mean drag and Strouhal number from t = {} to {}, and \
                 the wake's profiles 2 D behind the disc, against the fine-only run; run time \
                 per simulated time unit\n\n",
                args.average_from, args.t_end
            );
            report += &wake_markdown(&runs);
            report += &format!(
                "\nAgainst Schaefer & Turek's (1996) benchmark 2D-2 (blockage 0.24, an inflow \
                 and an outflow; the nearest published case of a periodic channel):\n\n{}",
                wake_reference_markdown(&runs)
            );
            mrflow_app::results::write(&results, &runs)?;
            wake_plot(&out, &runs)?;
            report
        }
    };
    print!("{report}");
    mrflow_io::write_atomic_bytes(&out.join("report.md"), report.as_bytes())?;
    println!(
        "\nplots in {}, figures in {}",
        out.display(),
        results.display()
    );
    Ok(())
}
