//! `train CONFIG.yaml --out RUN` (or `train --resume RUN`): train a learned simulator
//! into a self-contained run directory.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Parser;

use mrflow_app::device::{DeviceArg, EngineArg};
use mrflow_app::learned::TrainProgress;
use mrflow_learn::{RunConfig, RunDir, TrainOptions, train_gns};

/// mimalloc, as every mrflow binary (see the `mrflow_app` crate documentation).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Train a graph network simulator on a dataset.
#[derive(Parser)]
#[command(version)]
struct Args {
    /// Run configuration (YAML), e.g. configs/train/gns_rpf2d.yaml; not needed with --resume.
    config: Option<PathBuf>,
    /// Run directory to write (with --resume: the run to continue).
    #[arg(long)]
    out: PathBuf,
    /// Continue the interrupted run in --out (reads its config.yaml).
    #[arg(long)]
    resume: bool,
    /// Device.
    #[arg(long, value_enum, default_value = "flex")]
    device: DeviceArg,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Stop after this many steps (resumable with --resume).
    #[arg(long)]
    max_steps: Option<u64>,
    /// How the network is differentiated: `fused` (the flex device only) runs the encoder
    /// and processor's forward and backward on the host, `burn` with Burn's autodiff,
    /// `auto` picks `fused` on flex. Both give the same gradients to float rounding.
    #[arg(long, value_enum, default_value = "auto")]
    engine: EngineArg,
    /// Override a key of the run configuration, e.g. --set optimizer.lr=1e-4 --set
    /// schedule.steps=200 (not with --resume: a run keeps the configuration it started
    /// with).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
    /// Also write the training budget and losses (steps, wall time, steps per second,
    /// first and last loss, the resolved configuration) with the command, commit and
    /// machine to this result file.
    #[arg(long)]
    results: Option<PathBuf>,
}

fn main() -> Result<()> {
    mrflow_app::keep_freed_memory();
    let args = Args::parse();
    // SAFETY: first thing in main, no other thread runs yet.
    unsafe { args.device.make_default() };
    mrflow_app::init_logging();
    let cfg = match (&args.config, args.resume) {
        (_, true) if !args.overrides.is_empty() => {
            bail!("--set does not apply to --resume: a run keeps the configuration it started with")
        }
        (_, true) => RunDir::new(&args.out).config()?,
        (Some(c), false) => RunConfig::load(c, &args.overrides)?,
        (None, false) => bail!("give a run configuration, or --resume to continue --out"),
    };
    let device = args.device.device()?;
    let interrupt = mrflow_app::interrupt_flag()?;
    let summary = train_gns(
        &cfg,
        &TrainOptions {
            run: &args.out,
            resume: args.resume,
            device: &device,
            interrupt,
            max_steps: args.max_steps,
            engine: args.engine.into(),
        },
        &mut TrainProgress::new(!args.quiet),
    )?;
    if let Some(path) = &args.results {
        let run = RunDir::new(&args.out);
        let record = serde_json::json!({
            "summary": summary,
            "state": run.state()?,
            "config": cfg,
        });
        mrflow_app::results::write(path, &record)?;
    }
    tracing::info!(
        step = summary.step,
        first_loss = summary.first_loss,
        last_loss = summary.last_loss,
        steps_per_s = format!("{:.3}", summary.steps_per_second),
        "done"
    );
    if summary.interrupted {
        eprintln!(
            "stopped at step {}; continue with: train --out {} --resume",
            summary.step,
            args.out.display()
        );
        std::process::exit(130);
    }
    Ok(())
}
