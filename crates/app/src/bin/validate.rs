//! `validate [--quick] [--out DIR]`: RPF profile errors at t = 1, 2, 5 for dx = 0.05,
//! 0.025, 0.0125 and the Taylor-Green energy decay at three resolutions, with plots.

use std::path::PathBuf;

use anyhow::Result;
use clap::Parser;

use mrflow_app::device::DeviceArg;
use mrflow_app::validate::{plot_rpf, plot_tgv, validate_rpf, validate_tgv};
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
}

/// A Markdown table with one row per resolution and one column per time.
fn markdown_table(
    times: &[f64],
    rows: impl Iterator<Item = (f64, usize, f64, f64, Vec<String>)>,
) -> String {
    let mut out = String::from("| dx | particles | dt | wall s |");
    for t in times {
        out += &format!(" t = {t} |");
    }
    out += &format!("\n|---|---|---|---|{}\n", "---|".repeat(times.len()));
    for (dx, n, dt, wall, cells) in rows {
        out += &format!("| {dx} | {n} | {dt:.3e} | {wall:.1} |");
        for c in cells {
            out += &format!(" {c} |");
        }
        out += "\n";
    }
    out
}

fn main() -> Result<()> {
    mrflow_app::init_logging();
    let args = Args::parse();
    let device = args.device.device()?;
    std::fs::create_dir_all(&args.out)?;
    let rpf = Scene::load(&args.rpf, &args.overrides)?;
    let tgv = Scene::load(&args.tgv, &args.overrides)?;
    let (rpf_dx, rpf_t, tgv_dx, tgv_t): (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) = if args.quick {
        (
            vec![0.05, 0.025],
            vec![1.0, 2.0],
            vec![0.04, 0.02],
            vec![0.05, 0.5],
        )
    } else {
        (
            vec![0.05, 0.025, 0.0125],
            vec![1.0, 2.0, 5.0],
            vec![0.04, 0.02, 0.01],
            vec![0.05, 0.1, 0.5, 1.0],
        )
    };
    let log = |m: &str| tracing::info!("{m}");
    let rpf_res = validate_rpf(&rpf, &rpf_dx, &rpf_t, &device, log)?;
    let mut report = String::from(
        "Reverse Poiseuille flow: relative L2 error of u_x(y) in 40 bins (peak SPH vs analytic)\n\n",
    );
    report += &markdown_table(
        &rpf_t,
        rpf_res.iter().map(|r| {
            let cells = r.profiles.iter().map(|p| {
                format!(
                    "{:.2}% ({:.3} vs {:.3})",
                    100.0 * p.rel_l2,
                    p.peak.0,
                    p.peak.1
                )
            });
            (r.dx, r.n, r.dt, r.wall_s, cells.collect())
        }),
    );
    for r in &rpf_res {
        plot_rpf(&args.out.join(format!("rpf_profile_dx{}.png", r.dx)), r)?;
    }
    let tgv_res = validate_tgv(&tgv, &tgv_dx, &tgv_t, &device, log)?;
    report += "\nTaylor-Green vortex (Re = 100): relative error of the mean kinetic energy\n\n";
    report += &markdown_table(
        &tgv_t,
        tgv_res.iter().map(|r| {
            let cells = r
                .rel_error
                .iter()
                .map(|(_, e)| format!("{:.3}%", 100.0 * e));
            (r.dx, r.n, r.dt, r.wall_s, cells.collect())
        }),
    );
    print!("{report}");
    std::fs::write(args.out.join("report.md"), &report)?;
    plot_tgv(&args.out.join("tgv_energy.png"), &tgv_res)?;
    let report = serde_json::json!({ "rpf": rpf_res, "tgv": tgv_res });
    std::fs::write(
        args.out.join("validation.json"),
        serde_json::to_vec_pretty(&report)?,
    )?;
    println!("\nplots and validation.json in {}", args.out.display());
    Ok(())
}
