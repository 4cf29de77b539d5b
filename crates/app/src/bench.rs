//! Solver speed: particle-steps per second of the RPF scene per engine, precision and
//! device, reported against the fused f64 engine measured in the same process.

use std::time::Instant;

use anyhow::{Context, Result};
use burn::tensor::Device;
use serde::Serialize;

use mrflow_sph::{EngineKind, Precision, Scene, Simulation};

/// One measured configuration.
#[derive(Clone, Debug, Serialize)]
pub struct SphBench {
    /// Particle count.
    pub n: usize,
    /// Engine description.
    pub engine: String,
    /// Steps timed.
    pub steps: u64,
    /// Median seconds per step over the repeats.
    pub seconds_per_step: f64,
    /// `n / seconds_per_step`.
    pub particle_steps_per_second: f64,
}

/// What to time: one engine, precision and spacing.
#[derive(Clone, Copy, Debug)]
pub struct BenchCase {
    /// Particle spacing; the time step is the largest fixed one eq. (17) allows there
    /// ([`crate::validate::validation_dt`]).
    pub dx: f64,
    /// Engine.
    pub engine: EngineKind,
    /// Precision.
    pub precision: Precision,
    /// Untimed steps first (neighbour lists, caches, wgpu kernel compilation).
    pub warmup: u64,
    /// Timed steps per repeat.
    pub steps: u64,
    /// Repeats; the median is reported.
    pub repeats: usize,
}

/// Times `case.steps` steps of `scene` after `case.warmup` untimed ones, `case.repeats`
/// times on `device`, and reports the median.
pub fn bench_sph(scene: &Scene, case: BenchCase, device: &Device) -> Result<SphBench> {
    let mut s = scene.clone();
    s.dx = case.dx;
    s.dt = Some(crate::validate::validation_dt(&s, 1.3));
    s.engine = case.engine;
    s.precision = case.precision;
    s.t_end = 1e9;
    let mut sim = Simulation::new(&s, device)?;
    let n = sim.particles()?.len();
    for _ in 0..case.warmup {
        sim.advance()?;
    }
    let mut times = Vec::new();
    for _ in 0..case.repeats.max(1) {
        let start = Instant::now();
        for _ in 0..case.steps {
            sim.advance()?;
        }
        times.push(start.elapsed().as_secs_f64() / case.steps as f64);
    }
    times.sort_by(f64::total_cmp);
    let spp = times[times.len() / 2];
    Ok(SphBench {
        n,
        engine: sim.describe(),
        steps: case.steps,
        seconds_per_step: spp,
        particle_steps_per_second: n as f64 / spp,
    })
}

/// Cost of one split/merge pass against one dual-resolution solver step.
#[derive(Clone, Debug, Serialize)]
pub struct MultiresBench {
    /// Live particles.
    pub n: usize,
    /// Node capacity.
    pub capacity: usize,
    /// Real splits and merges in the timed pass.
    pub splits: usize,
    /// Merges.
    pub merges: usize,
    /// Merge candidates left without a group.
    pub ungrouped: usize,
    /// Median seconds of the host assignment ([`mrflow_multires::plan`]).
    pub plan_s: f64,
    /// Median seconds of the device apply (upload of the plan, merge, split, read-back).
    pub apply_s: f64,
    /// Median seconds of one solver step without a pass.
    pub step_s: f64,
}

/// Times the pass of the crossing scene `scene` (with `dx` replaced) on a state in which
/// the fine band has moved by `3 dx` since the particles were placed, so a column of
/// coarse particles is due to split and a column of fine ones to merge; and a solver
/// step of the same state. Medians of `repeats`.
pub fn bench_multires(
    scene: &Scene,
    dx: f64,
    repeats: usize,
    device: &Device,
) -> Result<MultiresBench> {
    use burn::tensor::DType;
    use mrflow_multires::apply::{Periodicity, PlanTensors, apply};
    use mrflow_multires::{AssignParams, Capacity, NodeView, Region, Shape, plan};

    let mut s = scene.clone();
    s.dx = dx;
    s.dt = None;
    s.t_end = 1e9;
    let mr = s
        .multi_resolution
        .as_mut()
        .context("the benchmark scene needs a multi_resolution section")?;
    mr.every = u64::MAX;
    s.validate(std::path::Path::new("benchmark scene"))?;
    let mut sim = mrflow_sph::dual::DualSimulation::new(&s, device)?;
    let dim = s.dim();
    let n = sim.len();
    let cap = sim.capacity();
    let geometry = sim.region().geometry().clone();
    // the same shapes, drifting by 3 dx along x in one time unit, seen at t = 1
    let shifted: Vec<Shape> = sim
        .region()
        .shapes()
        .iter()
        .cloned()
        .map(|sh| match sh {
            Shape::Band { axis, lo, hi, .. } => Shape::Band {
                axis,
                lo,
                hi,
                velocity: Some(
                    (0..dim)
                        .map(|k| if k == 0 { 3.0 * dx } else { 0.0 })
                        .collect(),
                ),
            },
            other => other,
        })
        .collect();
    let region = Region::new(shifted, geometry.clone(), "benchmark")?;
    let mr = s.multi_resolution.as_ref().context("checked above")?;
    let params = AssignParams {
        dx_fine: dx,
        hysteresis: mr.hysteresis * dx,
        max_group_radius: mr.max_group_radius * dx,
    };
    let capacity = Capacity {
        nodes: cap.nodes,
        merges: cap.merges.max(n / 4),
        splits: cap.splits.max(n / 4),
    };
    let snap = sim.snapshot();
    let (live, coarse) = (snap.live(), snap.coarse());
    let view = NodeView {
        positions: &snap.positions,
        masses: &snap.mass,
        live: &live,
        coarse: &coarse,
    };
    let mut plans = Vec::new();
    let mut last = None;
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        let p = plan(&region, 1.0, view, &params, &capacity)?;
        plans.push(start.elapsed().as_secs_f64());
        last = Some(p);
    }
    let p = last.context("at least one repeat")?;
    let geo = Periodicity::of(&geometry);
    let mut applies = Vec::new();
    for _ in 0..repeats.max(1) {
        let nodes = snap.to_nodes(device);
        let start = Instant::now();
        let out = apply(nodes, &PlanTensors::new(&p, device, DType::F64), &geo, dx);
        let back = out.positions.into_data().convert::<f64>();
        let _ = out.masses.into_data();
        applies.push(start.elapsed().as_secs_f64());
        drop(back);
    }
    let mut steps = Vec::new();
    sim.advance()?;
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        sim.advance()?;
        steps.push(start.elapsed().as_secs_f64());
    }
    Ok(MultiresBench {
        n,
        capacity: capacity.nodes,
        splits: p.report.splits,
        merges: p.report.merges,
        ungrouped: p.report.ungrouped,
        plan_s: median(plans),
        apply_s: median(applies),
        step_s: median(steps),
    })
}

/// Speed of one learned-simulator configuration on one device.
#[derive(Clone, Debug, Serialize)]
pub struct GnsBench {
    /// Device description.
    pub device: String,
    /// Real nodes.
    pub nodes: usize,
    /// Real edges.
    pub edges: usize,
    /// Model parameters.
    pub params: usize,
    /// Median wall milliseconds per rollout step with Burn's operations (host graph,
    /// upload, features, forward, read-back, integration).
    pub rollout_ms: f64,
    /// The same with the fused CPU engine, on devices that have it.
    pub fused_rollout_ms: Option<f64>,
    /// Median milliseconds of the fused encoder and processor alone (host inputs to host
    /// latents), on devices that have it.
    pub fused_latents_ms: Option<f64>,
    /// Median milliseconds of the pieces of a forward pass (results read back after
    /// each): features, encoder, processor, decoder.
    pub pieces_ms: [f64; 4],
    /// Median milliseconds of the host graph build (neighbour search, padding).
    pub graph_ms: f64,
    /// Median seconds per training step (forward, backward, Adam).
    pub train_s: f64,
}

/// LagrangeBench's RPF-2D connectivity radius.
pub const RPF_BENCHMARK_RADIUS: f64 = 0.036;

/// A jittered RPF lattice (dx = 0.025, 40 x 80 = 3,200 particles in the periodic 1 x 2
/// box, jitter 0.1 dx) moving with a shear: six frames of history, connectivity `radius`.
pub fn rpf_benchmark_state(radius: f64) -> (crate::data::DatasetMeta, Vec<f32>, Vec<i32>) {
    use rand::{Rng, SeedableRng};
    let (nx, ny, dx) = (40usize, 80usize, 0.025f64);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    let base: Vec<[f64; 2]> = (0..nx * ny)
        .map(|k| {
            let (i, j) = (k % nx, k / nx);
            [
                (i as f64 + 0.5 + 0.1 * (rng.random::<f64>() - 0.5)) * dx,
                (j as f64 + 0.5 + 0.1 * (rng.random::<f64>() - 0.5)) * dx,
            ]
        })
        .collect();
    let frames: Vec<f32> = (0..6)
        .flat_map(|t| {
            base.iter()
                .flat_map(|p| {
                    let u = 0.02 * (std::f64::consts::PI * p[1]).sin();
                    [((p[0] + u * t as f64).rem_euclid(1.0)) as f32, p[1] as f32]
                })
                .collect::<Vec<_>>()
        })
        .collect();
    let meta = crate::data::DatasetMeta {
        dim: 2,
        bounds: vec![[0.0, 1.0], [0.0, 2.0]],
        periodic: vec![true, true],
        dt: 0.05,
        dx,
        connectivity_radius: radius,
        external_force: Some(crate::data::ExternalForce::ReversePoiseuille { magnitude: 1.0 }),
        stats: None,
    };
    (meta, frames, vec![0; nx * ny])
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Median wall milliseconds of `f` over `repeats` runs after one warm-up.
fn median_ms(repeats: usize, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    let mut ms = Vec::with_capacity(repeats);
    for r in 0..repeats + 1 {
        let t = Instant::now();
        f()?;
        if r > 0 {
            ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    Ok(median(ms))
}

fn read_back(t: burn::tensor::Tensor<2>) {
    // reading a value forces lazy (fused) backends to run the work
    let _ = t.slice(burn::tensor::s![0..1, 0..1]).into_data();
}

/// Times rollout steps, the pieces of a forward pass and training steps of `gns` on the
/// RPF benchmark state with connectivity `radius`, `repeats` times each after one warm-up.
///
/// # Errors
/// A radius that is not positive, or a failure of the model or graph.
pub fn bench_gns(
    gns: mrflow_layers::GnsConfig,
    radius: f64,
    device: &Device,
    repeats: usize,
) -> Result<GnsBench> {
    if !(radius.is_finite() && radius > 0.0) {
        anyhow::bail!("the connectivity radius must be positive and finite, got {radius}");
    }
    let repeats = repeats.max(1);
    use burn::module::Module;
    use burn::optim::{AdamConfig, GradientsParams};
    use mrflow_layers::featurize::{Features, Normaliser};

    let (meta, frames, types) = rpf_benchmark_state(radius);
    let n = types.len();
    let features = Features {
        dim: 2,
        n_velocities: 5,
        n_particle_types: 1,
        resolution: false,
        external_force: true,
        bounds: meta.bounds.clone(),
        periodic: meta.periodic.clone(),
        radius: meta.connectivity_radius,
    };
    let normaliser = Normaliser::new(
        (&[0.0, 0.0], &[0.03, 0.001]),
        (&[0.0, 0.0], &[6e-4, 3e-4]),
        3e-4,
    );
    let stats = crate::data::Normalisation {
        velocity: crate::data::AxisStats {
            mean: vec![0.0; 2],
            std: vec![0.03, 0.001],
        },
        acceleration: crate::data::AxisStats {
            mean: vec![0.0; 2],
            std: vec![6e-4, 3e-4],
        },
    };
    let bx = crate::data::window::periodic_box(&meta)?;
    let capacity = crate::data::loader::estimate_capacity(
        &meta,
        &crate::data::Split {
            sequences: vec![crate::data::Sequence {
                positions: frames.clone(),
                particle_type: types.clone(),
                n_frames: 6,
                n_particles: n,
            }],
        },
        1,
        1.2,
        6,
    )?;
    let spec = crate::model::ModelSpec {
        format: crate::model::MODEL_FORMAT.into(),
        gns,
        features: features.clone(),
        normaliser: normaliser.clone(),
        stats,
        noise_std: 3e-4,
        input_frames: 6,
        meta: meta.clone(),
        edges_per_node: capacity.edges as f64 / 1.2 / n as f64,
    };
    device.seed(0);
    let mut sim = crate::model::LearnedSimulator::new(spec.clone(), device)?;
    sim.engine = crate::model::Engine::Burn;
    let params = sim.model.num_params();
    // host graph
    let mut graph_ms = Vec::new();
    let mut host = None;
    for _ in 0..repeats + 1 {
        let t = Instant::now();
        host = Some(crate::data::loader::rollout_graph(
            &meta, &bx, &frames, 6, &types, capacity,
        )?);
        graph_ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let host = host.context("no graph built")?;
    // rollout steps
    let rollout_ms = median_ms(repeats, || {
        sim.rollout(&frames, &types, 1, device, |_| ()).map(drop)
    })?;
    // pieces of the forward pass
    let model = sim.model.valid();
    let g = host.to_device(device);
    let (mut fused_rollout_ms, mut fused_latents_ms) = (None, None);
    if mrflow_layers::fused::supports(device) {
        sim.engine = crate::model::Engine::Fused;
        fused_rollout_ms = Some(median_ms(repeats, || {
            sim.rollout(&frames, &types, 1, device, |_| ()).map(drop)
        })?);
        let fused = mrflow_layers::FusedGns::new(&model);
        let host_values = |t: burn::tensor::Tensor<2>| -> Result<Vec<f32>> {
            t.into_data()
                .convert::<f32>()
                .try_into_vec::<f32>()
                .map_err(|e| anyhow::anyhow!("reading features back: {e:?}"))
        };
        let nodes = host_values(features.nodes(&g, &normaliser))?;
        let edges = host_values(features.edges(&g))?;
        let (senders, receivers) = (&host.senders[..host.n_edge], &host.receivers[..host.n_edge]);
        fused_latents_ms = Some(median_ms(repeats, || {
            std::hint::black_box(fused.latents(&nodes, &edges, senders, receivers));
            Ok(())
        })?);
    }
    let mut pieces = [Vec::new(), Vec::new(), Vec::new(), Vec::new()];
    for r in 0..repeats + 1 {
        let t = Instant::now();
        let nodes = features.nodes(&g, &normaliser);
        let edges = features.edges(&g);
        read_back(nodes.clone());
        read_back(edges.clone());
        let t1 = Instant::now();
        let (hn, he) = model.encoder().forward(nodes, edges);
        read_back(hn.clone());
        read_back(he.clone());
        let t2 = Instant::now();
        let h = model
            .processor()
            .forward_nodes(hn, he, &g.senders, &g.receivers);
        read_back(h.clone());
        let t3 = Instant::now();
        let out = model.decoder().forward(h);
        read_back(out.mean);
        let t4 = Instant::now();
        if r > 0 {
            for (k, (a, b)) in [(t, t1), (t1, t2), (t2, t3), (t3, t4)]
                .into_iter()
                .enumerate()
            {
                pieces[k].push((b - a).as_secs_f64() * 1e3);
            }
        }
    }
    // training steps
    let ad = device.clone().autodiff();
    ad.seed(0);
    let mut train_sim = crate::model::LearnedSimulator::new(spec, &ad)?;
    let mut host_t = host.clone();
    host_t.target_acceleration = Some(vec![1e-4; host.capacity.nodes * 2]);
    let gt = host_t.to_device(&ad);
    let mut optim = AdamConfig::new().init();
    let mut train_s = Vec::new();
    for r in 0..repeats + 1 {
        let t = Instant::now();
        let loss = train_sim.loss(&gt);
        let _: f32 = loss.clone().into_scalar();
        let grads = GradientsParams::from_grads(loss.backward(), &train_sim.model);
        train_sim.model = optim.step(1e-4, train_sim.model, grads);
        let _ = crate::model::parameter_values(&train_sim.model)
            .first()
            .copied();
        if r > 0 {
            train_s.push(t.elapsed().as_secs_f64());
        }
    }
    Ok(GnsBench {
        device: format!("{device:?}"),
        nodes: host.n_node,
        edges: host.n_edge,
        params,
        rollout_ms,
        fused_rollout_ms,
        fused_latents_ms,
        pieces_ms: pieces.map(median),
        graph_ms: median(graph_ms),
        train_s: median(train_s),
    })
}
