//! mrflow's binaries and what they share: running scenes into datasets, the reports of
//! validation, the dual-resolution trade-off and benchmarks, pictures and plots, the
//! `--device` flag, and the progress and pictures of training and rollouts.
//!
//! The binaries (`src/bin/*`) are argument parsing plus one call into this library. Each
//! sets mimalloc as its global allocator (the library does not, so nothing that links it
//! inherits one): Burn's CPU backend allocates a fresh 10-15 MB buffer per tensor
//! operation of the learned simulator, glibc serves those with mmap and returns them at
//! free, so each op faults its pages in anew (about a quarter of a training step);
//! mimalloc keeps them for reuse. This crate depends on
//! every other mrflow crate and is the only one that uses `anyhow`.
#![warn(missing_docs)]

/// Benchmarks.
pub mod bench;
/// The `--device` flag.
pub mod device;
/// Dataset families: many trajectories of a scene, split by trajectory.
pub mod family;
/// Progress bars and pictures of training runs and rollouts.
pub mod learned;
/// Pictures of a dataset.
pub mod pictures;
/// PNG plots.
pub mod plot;
/// Result files under `results/`: the command, commit and machine behind every figure.
pub mod results;
/// Running a scene into a dataset.
pub mod simulate;
/// Accuracy against cost of dual resolution.
pub mod tradeoff;
/// Validation against analytic solutions.
pub mod validate;

/// mimalloc's `mi_option_purge_delay` (its index in `mi_option_t`, the same in the v2 and
/// v3 headers the crate builds: the Rust bindings name only some options).
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Tells mimalloc never to return freed memory to the kernel (its `purge_delay` of -1; the
/// default purges after 10 ms). A training step frees its tape (hundreds of MB in blocks
/// of about 100 KB) and allocates the same again at the next step; with purging, each
/// step faulted those pages in anew: 149k page faults and a quarter of the host training
/// step on `bench gns` (2,500 with this; `docs/experiments.md`). The cost is that a process
/// keeps its peak memory until it exits. Every binary calls this first thing in `main`,
/// with mimalloc as its allocator (without it, this only sets an option nobody reads).
pub fn keep_freed_memory() {
    // SAFETY: sets one integer option of the C library, valid at any time.
    unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) };
}

/// Installs the `tracing` subscriber (`RUST_LOG` filters, default `info`).
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// A flag that Ctrl-C sets, for long jobs that stop cleanly and resume.
///
/// # Errors
/// When the handler cannot be installed (one per process).
pub fn interrupt_flag() -> anyhow::Result<std::sync::Arc<std::sync::atomic::AtomicBool>> {
    use anyhow::Context;
    let interrupt = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = interrupt.clone();
    ctrlc::set_handler(move || flag.store(true, std::sync::atomic::Ordering::SeqCst))
        .context("installing the Ctrl-C handler")?;
    Ok(interrupt)
}

/// The command that resumes an interrupted job: `binary input --out out --set ...
/// --resume` (resuming needs the same input and overrides).
pub fn resume_command(
    binary: &str,
    input: &std::path::Path,
    out: &std::path::Path,
    overrides: &[String],
) -> String {
    let sets: String = overrides.iter().map(|o| format!(" --set '{o}'")).collect();
    format!(
        "{binary} {} --out {}{sets} --resume",
        input.display(),
        out.display()
    )
}
