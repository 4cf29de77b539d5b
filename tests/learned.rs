//! The learned simulator end to end: a tiny RPF dataset from our solver, training, resume,
//! determinism, and a rollout that must beat constant-velocity extrapolation.

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::sync::{Mutex, MutexGuard, OnceLock};

use mrflow_app::learned::{TrainProgress, rollout_pictures};
use mrflow_app::simulate::{RunOptions, run_scene};
use mrflow_data::SplitName;
use mrflow_learn::{
    DataSource, Engine, LearnError, LearnedSimulator, MetricLine, RolloutOptions, RunConfig,
    RunDir, TrainOptions, TrainSummary, load_dataset, parameter_values, rollout_run, train_gns,
};

fn read_metrics(run: &Path) -> Result<Vec<MetricLine>, LearnError> {
    RunDir::new(run).metrics()
}

/// The logged training losses of a run, in order.
fn train_losses(run: &Path) -> Vec<f64> {
    read_metrics(run)
        .expect("metrics")
        .into_iter()
        .filter_map(|l| match l {
            MetricLine::Train { loss, .. } => Some(loss),
            _ => None,
        })
        .collect()
}

fn weights_path(run: &Path, step: u64) -> PathBuf {
    RunDir::new(run).weights(step)
}

/// Trains with the binaries' monitor (no bar), so `loss.png` is drawn as `train` draws it.
fn train(cfg: &RunConfig, opts: &TrainOptions) -> Result<TrainSummary, LearnError> {
    train_gns(cfg, opts, &mut TrainProgress::new(false))
}

/// Serialises the tests that initialise and train models. Burn draws initial weights lazily
/// from the device's one generator (`device.seed` in `train`), which all tests of this
/// binary share: a model initialised while another test draws gets other weights, and the
/// seeded results (losses, bitwise-equal runs) then depend on scheduling. Seen in CI: the
/// end-to-end loss started at 1.03, 1.41 or 1.63 depending on what ran beside it.
fn training_lock() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// A 10 x 20 RPF at dx = 0.1 from rest with viscosity 0.02 (spin-up time 1/(nu pi^2) = 5),
/// frames every 0.05 time units up to t = 3 (61 frames): the flow accelerates under the
/// body force throughout, so a constant-velocity extrapolation is poor.
fn dataset() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = common::temp_dir("learned-data");
        let scene = common::scene(
            "rpf2d",
            &[
                "dx=0.1",
                "t_end=3.0",
                "fluid.viscosity=0.02",
                "output.connectivity_radius=0.145",
            ],
        );
        let device = common::cpu();
        run_scene(&scene, &RunOptions::new(&dir, &device)).unwrap_or_else(|e| panic!("{e:#}"));
        dir
    })
}

fn config(steps: u64, extra: &str) -> RunConfig {
    let yaml = format!(
        "data:\n  source: {{format: mrflow, path: {}, split: [0.6, 0.2]}}\n  noise_std: 1.0e-4\n\
         model: {{latent: 32, hidden_layers: 1, processor: {{kind: shared, steps: 2}}}}\n\
         optimizer: {{lr: 2.0e-3, decay_steps: 2000}}\n\
         schedule: {{steps: {steps}, checkpoint_every: 10, log_every: 10, validate_every: 0}}\n\
         seed: 5\n{extra}",
        dataset().display()
    );
    RunConfig::from_yaml(&yaml, Path::new("inline.yaml"), &[]).unwrap_or_else(|e| panic!("{e:#}"))
}

fn run(cfg: &RunConfig, dir: &Path, resume: bool, max_steps: Option<u64>) -> TrainSummary {
    let device = common::cpu();
    train(
        cfg,
        &TrainOptions {
            run: dir,
            resume,
            device: &device,
            interrupt: Arc::new(AtomicBool::new(false)),
            max_steps,
            engine: mrflow_learn::Engine::Auto,
        },
    )
    .unwrap_or_else(|e| panic!("{e:#}"))
}

#[test]
fn training_reduces_the_loss_and_the_rollout_beats_constant_velocity() {
    let _serial = training_lock();
    let cfg = config(600, "");
    let dir = common::temp_dir("learned-train");
    let s = run(&cfg, &dir, false, None);
    assert_eq!(s.step, 600);
    let losses = train_losses(&dir);
    let (first, last) = (losses[0], losses[losses.len() - 1]);
    println!(
        "loss {first:.4} -> {last:.4} ({:.2} steps/s)",
        s.steps_per_second
    );
    assert!(last < 0.5 * first, "loss {first} -> {last}");
    assert!(dir.join("loss.png").exists() && dir.join("model.json").exists());
    let out = dir.join("rollout");
    let device = common::cpu();
    let rollout = rollout_run(
        &RolloutOptions {
            run: &dir,
            split: SplitName::Test,
            steps: Some(6),
            trajectories: Some(1),
            windows: Some(1),
            metrics_stride: 1,
            out: &out,
            device: &device,
            weights: None,
            engine: Engine::Auto,
            shifting: None,
            filter: None,
            data: None,
        },
        &mut |_, _, _, _| (),
    )
    .unwrap_or_else(|e| panic!("{e:#}"));
    rollout_pictures(&out, &rollout).unwrap_or_else(|e| panic!("{e:#}"));
    let report = rollout.report;
    println!(
        "MSE5 {:.3e} MSE_all {:.3e} constant velocity {:.3e}, Sinkhorn {:.3e}",
        report.mse5.mean,
        report.mse_all.mean,
        report.constant_velocity_mse20.mean,
        report.sinkhorn.mean
    );
    assert_eq!((report.n_windows, report.n_trajectories), (1, 1));
    // "a clear margin": at least 4x smaller position error than constant velocity
    assert!(
        report.mse_all.mean < 0.25 * report.constant_velocity_mse20.mean,
        "model {} vs constant velocity {}",
        report.mse_all.mean,
        report.constant_velocity_mse20.mean
    );
    for f in [
        "metrics.json",
        "predictions.npz",
        "error.png",
        "snapshots_0.png",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    // the fused CPU engine and Burn's operations roll the trained model out alike
    let mut sim = LearnedSimulator::load(&dir, &weights_path(&dir, 600), &device)
        .unwrap_or_else(|e| panic!("{e:#}"));
    let seq = &load_dataset(&cfg.data.source, 6)
        .expect("data")
        .test
        .sequences[0];
    let mut run = |engine| {
        sim.engine = engine;
        sim.rollout(
            &seq.positions[..6 * 400],
            &seq.particle_type,
            10,
            &device,
            |_| (),
        )
        .unwrap_or_else(|e| panic!("{e:#}"))
    };
    let (burn, fused) = (run(Engine::Burn), run(Engine::Fused));
    let worst = largest_difference(&burn, &fused);
    println!("fused vs burn engine, 10 steps: largest position difference {worst:e}");
    assert!(worst < 1e-5, "engines differ by {worst}");
    // a rollout that blows up stops with the step: an acceleration scale beyond f32
    sim.spec.normaliser.acceleration_std = vec![f64::MAX; 2];
    let err = sim
        .rollout(
            &seq.positions[..6 * 400],
            &seq.particle_type,
            3,
            &device,
            |_| (),
        )
        .expect_err("non-finite");
    assert!(
        err.to_string().contains("non-finite position at step 0"),
        "{err}"
    );
}

/// The largest absolute difference between two equally long arrays.
fn largest_difference(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max)
}

/// The parameter values of a run's checkpoint.
fn weights(run: &Path, step: u64) -> Vec<f32> {
    let sim = LearnedSimulator::load(run, &weights_path(run, step), &common::cpu())
        .unwrap_or_else(|e| panic!("{e:#}"));
    parameter_values(&sim.model)
}

fn same_bits(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

#[test]
fn two_runs_with_one_seed_give_bitwise_the_same_weights_and_resume_continues_them() {
    let _serial = training_lock();
    let cfg = config(20, "");
    let (a, b, c) = (
        common::temp_dir("learned-seed-a"),
        common::temp_dir("learned-seed-b"),
        common::temp_dir("learned-seed-c"),
    );
    run(&cfg, &a, false, None);
    run(&cfg, &b, false, None);
    let wa = weights(&a, 20);
    let wb = weights(&b, 20);
    assert!(
        !wa.is_empty() && same_bits(&wa, &wb),
        "two seeded runs differ"
    );
    // interrupted after 10 steps, then resumed: the same weights as the straight run
    let s = run(&cfg, &c, false, Some(10));
    assert!(s.interrupted && s.step == 10);
    let s = run(&cfg, &c, true, None);
    assert!(!s.interrupted && s.step == 20);
    let wc = weights(&c, 20);
    assert!(
        same_bits(&wa, &wc),
        "the resumed run differs from the straight one"
    );
    // the older checkpoint was removed, and the metrics have one line per 10 steps
    assert!(!weights_path(&c, 10).exists());
    let steps: Vec<u64> = read_metrics(&c)
        .expect("metrics")
        .iter()
        .map(|l| match l {
            MetricLine::Train { step, .. } | MetricLine::Valid { step, .. } => *step,
        })
        .collect();
    assert_eq!(steps, vec![10, 20]);
}

#[test]
fn bad_run_configs_name_the_key() {
    let err = RunConfig::from_yaml(
        "data:\n  source: {format: mrflow, path: x}\n  nois_std: 1\n",
        Path::new("bad.yaml"),
        &[],
    )
    .expect_err("unknown key")
    .to_string();
    assert!(
        err.contains("bad.yaml") && err.contains("nois_std"),
        "{err}"
    );
    let err = RunConfig::from_yaml(
        "data:\n  source: {format: mrflow, path: x}\nmodel: {latent: 0}\n",
        Path::new("zero.yaml"),
        &[],
    )
    .expect_err("zero latent");
    assert!(format!("{err:#}").contains("latent"), "{err:#}");
    let err = RunConfig::from_yaml(
        "data:\n  source: {format: mrflow, path: x}\n  input_frames: 1\n",
        Path::new("short.yaml"),
        &[],
    )
    .expect_err("one frame");
    assert!(format!("{err:#}").contains("input_frames"), "{err:#}");
    // a missing dataset names its path
    let cfg = RunConfig::from_yaml(
        "data:\n  source: {format: mrflow, path: /nonexistent/mrflow-data}\n",
        Path::new("missing.yaml"),
        &[],
    )
    .expect("parses");
    let dir = common::temp_dir("learned-missing");
    let device = common::cpu();
    let err = train(
        &cfg,
        &TrainOptions {
            run: &dir,
            resume: false,
            device: &device,
            interrupt: Arc::new(AtomicBool::new(false)),
            max_steps: None,
            engine: mrflow_learn::Engine::Auto,
        },
    )
    .expect_err("no dataset");
    assert!(
        format!("{err:#}").contains("/nonexistent/mrflow-data"),
        "{err:#}"
    );
}

/// Training and rollout on wgpu (a GPU, or Mesa's software Vulkan driver in CI): from the
/// same checkpoint, two more training steps give the CPU's losses to float rounding, and a
/// rollout step agrees with the CPU's.
#[cfg(feature = "wgpu")]
#[test]
fn training_and_rollout_on_wgpu_match_the_cpu() {
    let _serial = training_lock();
    let gpu = burn::tensor::Device::wgpu(burn::tensor::DeviceKind::DefaultDevice);
    eprintln!("wgpu adapter {:?}", gpu.identity());
    let mut cfg = config(3, "");
    cfg.schedule.log_every = 1;
    cfg.schedule.checkpoint_every = 1;
    let go = |dir: &Path, device: &burn::tensor::Device, resume: bool, max_steps| {
        train(
            &cfg,
            &TrainOptions {
                run: dir,
                resume,
                device,
                interrupt: Arc::new(AtomicBool::new(false)),
                max_steps,
                engine: mrflow_learn::Engine::Auto,
            },
        )
        .unwrap_or_else(|e| panic!("{e:#}"));
    };
    let losses = train_losses;
    // one step on the CPU, then the same checkpoint continued on each device
    let cpu_dir = common::temp_dir("learned-wgpu-cpu");
    go(&cpu_dir, &common::cpu(), false, Some(1));
    let gpu_dir = common::temp_dir("learned-wgpu-gpu");
    for entry in walk(&cpu_dir) {
        let to = gpu_dir.join(entry.strip_prefix(&cpu_dir).expect("inside"));
        std::fs::create_dir_all(to.parent().expect("parent")).expect("dir");
        std::fs::copy(&entry, &to).expect("copy");
    }
    go(&cpu_dir, &common::cpu(), true, None);
    go(&gpu_dir, &gpu, true, None);
    let (a, b) = (losses(&cpu_dir), losses(&gpu_dir));
    eprintln!("losses flex {a:?} wgpu {b:?}");
    assert_eq!((a.len(), b.len()), (3, 3));
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() <= 1e-3 * x.abs(), "flex {x} vs wgpu {y}");
    }
    // one rollout step of the CPU-trained weights on both devices
    let seq = &load_dataset(&cfg.data.source, 6)
        .expect("data")
        .test
        .sequences[0];
    let step = |device: &burn::tensor::Device| {
        let sim = LearnedSimulator::load(&cpu_dir, &weights_path(&cpu_dir, 3), device)
            .unwrap_or_else(|e| panic!("{e:#}"));
        sim.rollout(
            &seq.positions[..6 * 400],
            &seq.particle_type,
            1,
            device,
            |_| (),
        )
        .unwrap_or_else(|e| panic!("{e:#}"))
    };
    let (p, q) = (step(&common::cpu()), step(&gpu));
    let worst = largest_difference(&p, &q);
    assert!(worst < 1e-5, "positions differ by {worst}");
}

/// Every file under `dir`, recursively.
#[cfg(feature = "wgpu")]
fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).expect("read_dir") {
        let p = e.expect("entry").path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

#[test]
fn a_validation_split_without_a_long_enough_window_stops_before_training() {
    // the valid part holds 12 frames; 6 input + 20 steps need 26
    let cfg = config(20, "");
    let mut cfg = cfg;
    cfg.schedule.validate_every = 5;
    cfg.schedule.validation_steps = 20;
    let dir = common::temp_dir("learned-no-valid-window");
    let run_dir = dir.join("run");
    let device = common::cpu();
    let err = train(
        &cfg,
        &TrainOptions {
            run: &run_dir,
            resume: false,
            device: &device,
            interrupt: Arc::new(AtomicBool::new(false)),
            max_steps: None,
            engine: mrflow_learn::Engine::Auto,
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("valid split") && err.contains("12 frames") && err.contains("= 26 frames"),
        "{err}"
    );
    assert!(!run_dir.exists(), "nothing written before the error");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_model_json_with_more_accelerations_than_its_history_holds_is_an_error() {
    use mrflow_learn::ModelSpec;
    let cfg = config(30, "");
    let ds = load_dataset(&cfg.data.source, 6).unwrap();
    let mut spec = ModelSpec::new(&cfg, &ds, 8.0).unwrap();
    let dir = common::temp_dir("model-json-accelerations");
    spec.features.n_accelerations = 4;
    spec.write(&dir).unwrap();
    assert_eq!(ModelSpec::read(&dir).unwrap(), spec);
    spec.features.n_accelerations = 5;
    spec.write(&dir).unwrap();
    let err = ModelSpec::read(&dir).unwrap_err().to_string();
    assert!(
        err.contains("model.json") && err.contains("features.n_accelerations 5"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn pushforward_trains_on_the_models_own_prediction_against_the_true_frame() {
    use mrflow_data::loader::UnrollWindow;
    use mrflow_learn::{ModelSpec, NextAcceleration, Objective};
    let cfg = config(30, "");
    let ds = load_dataset(&cfg.data.source, 6).unwrap();
    let spec = ModelSpec::new(&cfg, &ds, 8.0).unwrap();
    let objective = NextAcceleration::new(cfg.model, spec.clone());
    let train_device = common::cpu().autodiff();
    train_device.seed(3);
    let model = objective.init(&train_device).unwrap();
    let seq = &ds.train.sequences[0];
    let (n, len) = (seq.n_particles, seq.n_particles * 2);
    let history = seq.positions[..6 * len].to_vec();
    let window = UnrollWindow {
        history: history.clone(),
        target: seq.frame(7, 2).to_vec(),
        particle_type: seq.particle_type.clone(),
        force: seq.force(&ds.meta).cloned(),
        unroll: 1,
        loss_weight: Some(2.5),
    };
    let sim = LearnedSimulator::with_model(cfg.model, spec, model.clone()).unwrap();
    let g = objective
        .pushforward(&model, &[window], sim.rollout_capacity(n), &train_device)
        .unwrap();
    let pred = sim
        .rollout(&history, &seq.particle_type, 1, &common::cpu(), |_| ())
        .unwrap();
    // the graph's history: true frames 1..6, then the model's own step
    let cap = g.capacity.nodes;
    let frame = |f: usize| &g.position_history[f * cap * 2..f * cap * 2 + len];
    for f in 0..5 {
        assert_eq!(frame(f), seq.frame(f + 1, 2), "frame {f}");
    }
    assert_eq!(frame(5), &pred[..], "the unrolled step");
    // its target: the acceleration from the predicted state to the true frame 7
    let acc = g.target_acceleration.as_ref().unwrap();
    let bx = ds.meta.periodic_box().unwrap();
    let mut worst = 0.0f32;
    for i in 0..n {
        for k in 0..2 {
            let (x1, x0, xm) = (
                seq.frame(7, 2)[2 * i + k],
                pred[2 * i + k],
                frame(4)[2 * i + k],
            );
            let l = (bx.lengths()[k]) as f32;
            let wrap = |d: f32| d - l * (d / l).round();
            let want = wrap(x1 - x0) - wrap(x0 - xm);
            worst = worst.max((acc[2 * i + k] - want).abs());
        }
    }
    assert!(worst < 1e-6, "target acceleration off by {worst}");
    // the window's loss weight on each of its nodes, none on the padding
    let w = g.loss_weight.as_ref().expect("the window's weight");
    assert!(w[..n].iter().all(|&x| x == 2.5) && w[n..].iter().all(|&x| x == 0.0));
}

/// The best weights the run in `dir` kept are bitwise those of a run of `cfg` stopped at
/// `step` (training is deterministic).
fn assert_best_weights_are_those_of(cfg: &RunConfig, dir: &Path, step: u64) {
    let again = common::temp_dir("learned-best-again");
    run(cfg, &again, false, Some(step));
    let kept = LearnedSimulator::load(dir, &RunDir::new(dir).best_weights(), &common::cpu())
        .unwrap_or_else(|e| panic!("{e:#}"));
    assert!(
        same_bits(&weights(&again, step), &parameter_values(&kept.model)),
        "the best weights are not step {step}'s"
    );
    let _ = std::fs::remove_dir_all(&again);
}

#[test]
fn the_best_validation_weights_are_kept_with_their_step() {
    // validations every 10 steps of the first 40 of 60 (4-step windows fit the valid
    // split's 12 frames): best.json names the lowest MSE20 of metrics.jsonl, and its
    // weights are those a run stopped at that step checkpoints (training is deterministic,
    // tested above). Measured: the lowest at step 30 of 10-40, not the last.
    let _serial = training_lock();
    let mut cfg = config(60, "");
    cfg.schedule.validate_every = 10;
    cfg.schedule.validation_steps = 4;
    cfg.schedule.validation_windows = 2;
    let dir = common::temp_dir("learned-best");
    run(&cfg, &dir, false, Some(40));
    let valid: Vec<(u64, f64)> = read_metrics(&dir)
        .expect("metrics")
        .into_iter()
        .filter_map(|l| match l {
            MetricLine::Valid { step, mse20, .. } => Some((step, mse20)),
            MetricLine::Train { .. } => None,
        })
        .collect();
    assert_eq!(valid.len(), 4, "{valid:?}");
    let lowest = valid
        .iter()
        .copied()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .expect("validations");
    let best = RunDir::new(&dir)
        .best()
        .expect("best.json")
        .expect("a best");
    println!("validation MSE20 by step {valid:?}, best {best:?}");
    assert_eq!((best.step, best.mse20), lowest, "{valid:?}");
    assert_best_weights_are_those_of(&cfg, &dir, best.step);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn full_length_validation_is_what_a_full_length_rollout_of_the_valid_split_measures() {
    // a validation at step 20 with every valid trajectory rolled out to its end: its
    // kinetic-energy end error and MSE over all steps are the means of `rollout`'s own at
    // full length on the same weights (the checkpoint of step 20), to 1e-4 relative
    let _serial = training_lock();
    let mut cfg = config(20, "");
    cfg.schedule.validate_every = 20;
    cfg.schedule.validation_steps = 4;
    cfg.schedule.validation_windows = 1;
    cfg.schedule.validation_full_length = true;
    let dir = common::temp_dir("learned-full-length");
    run(&cfg, &dir, false, None);
    let lines = read_metrics(&dir).expect("metrics");
    let full = lines
        .iter()
        .find_map(|l| match l {
            MetricLine::Valid { full_length, .. } => *full_length,
            MetricLine::Train { .. } => None,
        })
        .expect("a full-length validation");
    let out = common::temp_dir("learned-full-length-rollout");
    let device = common::cpu();
    let rolled = mrflow_learn::rollout_run(
        &mrflow_learn::RolloutOptions {
            run: &dir,
            split: mrflow_data::SplitName::Valid,
            steps: None,
            trajectories: None,
            windows: Some(1),
            out: &out,
            device: &device,
            weights: Some(weights_path(&dir, 20)),
            engine: mrflow_learn::Engine::Burn,
            metrics_stride: 1000,
            shifting: None,
            filter: None,
            data: None,
        },
        &mut |_, _, _, _| (),
    )
    .unwrap_or_else(|e| panic!("{e:#}"));
    let windows = &rolled.report.windows;
    println!("validation {full:?}; rollout {} windows", windows.len());
    assert_eq!(full.trajectories, windows.len());
    assert!(windows.iter().all(|w| w.start == 0));
    assert_eq!(full.steps, windows.iter().map(|w| w.steps).max().unwrap());
    let mean = |f: &dyn Fn(&mrflow_learn::WindowReport) -> f64| {
        windows.iter().map(f).sum::<f64>() / windows.len() as f64
    };
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-4 * b.abs().max(1e-12);
    let (end, abs, mse) = (
        mean(&|w| w.ekin_end_error),
        mean(&|w| w.ekin_end_error.abs()),
        mean(&|w| w.mse_all),
    );
    assert!(close(full.ekin_end_error, end), "{full:?} vs {end}");
    assert!(close(full.ekin_end_abs_error, abs), "{full:?} vs {abs}");
    assert!(close(full.mse_all, mse), "{full:?} vs {mse}");
    assert!(
        full.ekin_end_error.is_finite() && full.mse_all > 0.0,
        "{full:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn keeping_the_best_full_length_validation_keeps_the_lowest_end_energy_error() {
    // validations every 10 of 40 steps with full-length rollouts: best.json names the
    // validation with the lowest |end energy error| of metrics.jsonl, and its weights are
    // those a run stopped at that step checkpoints (training is deterministic). Measured:
    // the lowest end error at step 20, where the lowest MSE20 is at step 30
    let _serial = training_lock();
    let mut cfg = config(40, "");
    cfg.schedule.validate_every = 10;
    cfg.schedule.validation_steps = 4;
    cfg.schedule.validation_windows = 1;
    cfg.schedule.validation_full_length = true;
    cfg.schedule.keep_best = mrflow_learn::KeepBest::FullLength;
    let dir = common::temp_dir("learned-keep-full-length");
    run(&cfg, &dir, false, None);
    let valid: Vec<(u64, f64, f64)> = read_metrics(&dir)
        .expect("metrics")
        .into_iter()
        .filter_map(|l| match l {
            MetricLine::Valid {
                step,
                mse20,
                full_length: Some(f),
                ..
            } => Some((step, mse20, f.ekin_end_abs_error)),
            _ => None,
        })
        .collect();
    assert_eq!(valid.len(), 4, "{valid:?}");
    let lowest = valid
        .iter()
        .copied()
        .min_by(|a, b| a.2.total_cmp(&b.2))
        .expect("validations");
    let best = RunDir::new(&dir)
        .best()
        .expect("best.json")
        .expect("a best");
    println!("validations (step, MSE20, |end error|) {valid:?}, best {best:?}");
    assert_eq!(
        (best.step, best.mse20, best.ekin_end_abs_error),
        (lowest.0, lowest.1, Some(lowest.2)),
        "{valid:?}"
    );
    assert_best_weights_are_those_of(&cfg, &dir, best.step);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_rollout_on_another_dataset_of_the_scene_runs_and_of_another_scene_is_an_error() {
    // (and the velocity filter: recorded in the report, refused out of range)
    let _serial = training_lock();
    let cfg = config(10, "");
    let dir = common::temp_dir("learned-other-data");
    run(&cfg, &dir, false, None);
    let device = common::cpu();
    let rollout_filtered = |data: Option<DataSource>, out: &str, filter| {
        rollout_run(
            &RolloutOptions {
                run: &dir,
                split: SplitName::Test,
                steps: Some(3),
                trajectories: Some(1),
                windows: Some(1),
                metrics_stride: 1,
                out: &dir.join(out),
                device: &device,
                weights: None,
                engine: Engine::Auto,
                shifting: None,
                filter,
                data,
            },
            &mut |_, _, _, _| (),
        )
    };
    let rollout = |data, out: &str| rollout_filtered(data, out, None);
    // the run's own dataset named explicitly gives the same rollout as the default
    let own = rollout(None, "own").unwrap_or_else(|e| panic!("{e:#}"));
    let same = rollout(Some(cfg.data.source.clone()), "same").unwrap_or_else(|e| panic!("{e:#}"));
    assert_eq!(own.report.mse5.mean, same.report.mse5.mean);
    let filter = mrflow_learn::VelocityFilter {
        strength: 0.5,
        order: 2,
    };
    let filtered =
        rollout_filtered(None, "filtered", Some(filter)).unwrap_or_else(|e| panic!("{e:#}"));
    assert_eq!(filtered.report.filter, Some(filter));
    assert!(filtered.report.mse5.mean.is_finite());
    let too_strong = mrflow_learn::VelocityFilter {
        strength: 0.6,
        ..filter
    };
    let err = rollout_filtered(None, "too-strong", Some(too_strong))
        .unwrap_err()
        .to_string();
    assert!(err.contains("strength 0.6"), "{err}");
    // a dataset of the scene at another spacing is refused, naming the key and both values
    let coarse = common::temp_dir("learned-other-data-coarse");
    let scene = common::scene("rpf2d", &["dx=0.05", "t_end=0.5", "fluid.viscosity=0.02"]);
    run_scene(&scene, &RunOptions::new(&coarse, &device)).unwrap_or_else(|e| panic!("{e:#}"));
    let other = DataSource::Mrflow {
        path: coarse.clone(),
        split: [0.6, 0.2],
    };
    let err = rollout(Some(other), "other").unwrap_err().to_string();
    assert!(
        err.contains("dx is 0.05") && err.contains("trained with 0.1"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&coarse);
}

#[test]
fn training_with_pushforward_runs_and_learns() {
    // pushforward starts once the model has learned something (LagrangeBench: at 20k of
    // 500k steps): its own first predictions are poor, and the loss jumps when they
    // become the inputs, then falls as the model learns to correct itself
    let _serial = training_lock();
    let mut cfg = config(160, "");
    cfg.data.pushforward = Some(mrflow_data::loader::Pushforward {
        steps: vec![0, 60],
        unrolls: vec![0, 1],
        probs: vec![1.0, 1.0],
    });
    let dir = common::temp_dir("learned-pushforward");
    let s = run(&cfg, &dir, false, None);
    assert_eq!(s.step, 160);
    let losses = train_losses(&dir);
    assert!(losses.iter().all(|l| l.is_finite()), "{losses:?}");
    // the interval 60-70 is the first with unrolls, 150-160 the last (measured: 0.35 in
    // 50-60, 3.5 in 60-70, 1.7 in 150-160)
    assert!(losses[15] < losses[6], "{losses:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn speed_scaled_training_learns_and_its_engines_agree() {
    // the RPF spins up from rest, the case speed scaling is not meant for (its first
    // frames have no speed to scale by): the test is of the plumbing, from the scaled
    // statistics in model.json to the rescaled prediction on both engines
    let _serial = training_lock();
    let cfg = config(200, "");
    let mut cfg_scaled = cfg.clone();
    cfg_scaled.data.scale_by_speed = true;
    let dir = common::temp_dir("learned-speed-scaled");
    let s = run(&cfg_scaled, &dir, false, None);
    assert_eq!(s.step, 200);
    let losses = train_losses(&dir);
    assert!(losses.iter().all(|l| l.is_finite()), "{losses:?}");
    assert!(
        losses[losses.len() - 1] < 0.5 * losses[0],
        "loss {} -> {}",
        losses[0],
        losses[losses.len() - 1]
    );
    let device = common::cpu();
    let mut sim = LearnedSimulator::load(&dir, &weights_path(&dir, 200), &device)
        .unwrap_or_else(|e| panic!("{e:#}"));
    let ds = load_dataset(&cfg.data.source, 6).expect("data");
    let bx = ds.meta.periodic_box().expect("box");
    let c = mrflow_data::window::mean_frame_speed(&ds.train, &bx);
    let stored = sim.spec.features.speed_reference.expect("speed scaling on");
    assert!((stored / c - 1.0).abs() < 1e-12, "{stored} against {c}");
    let plain = mrflow_layers::featurize::Features {
        speed_reference: None,
        ..sim.spec.features.clone()
    };
    assert_eq!(sim.spec.features.node_width(), plain.node_width() + 1);
    // the test split's last frames (the flow moving): the rollout of the two engines
    let seq = &ds.test.sequences[0];
    let start = (seq.n_frames - 6) * 400;
    let mut roll = |engine| {
        sim.engine = engine;
        sim.rollout(
            &seq.positions[start..start + 6 * 400],
            &seq.particle_type,
            5,
            &device,
            |_| (),
        )
        .unwrap_or_else(|e| panic!("{e:#}"))
    };
    let (burn, fused) = (roll(Engine::Burn), roll(Engine::Fused));
    let worst = largest_difference(&burn, &fused);
    assert!(worst < 1e-5, "engines differ by {worst}");
    let _ = std::fs::remove_dir_all(&dir);
}
