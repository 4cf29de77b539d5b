use std::time::Instant;

use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::optim::AdamConfig;
use burn::tensor::{Device, Tensor};
use serde::Serialize;

use mrflow_data::loader::{estimate_capacity, rollout_graph};
use mrflow_data::{AxisStats, DatasetMeta, Normalisation, Sequence, Split};
use mrflow_graphs::{BodyForce, GraphsTuple, HostGraph};
use mrflow_layers::featurize::{Features, Normaliser};
use mrflow_layers::{FusedGns, Gns, GnsConfig, fused};
use mrflow_learn::objective::{NextAcceleration, Objective};
use mrflow_learn::{Engine, LearnedSimulator, ModelSpec, parameter_values};

use super::{Timing, time_ms};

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
    /// Wall milliseconds per rollout step with Burn's operations (host graph, upload,
    /// features, forward, read-back, integration).
    pub rollout_ms: Timing,
    /// The same with the fused CPU engine, on devices that have it.
    pub fused_rollout_ms: Option<Timing>,
    /// Milliseconds of the fused encoder and processor alone (host inputs to host
    /// latents), on devices that have it.
    pub fused_latents_ms: Option<Timing>,
    /// Milliseconds of the pieces of a forward pass (results read back after each):
    /// features, encoder, processor, decoder.
    pub pieces_ms: [Timing; 4],
    /// Milliseconds of the host graph build (neighbour search, padding).
    pub graph_ms: Timing,
    /// Milliseconds per training step (forward, backward, Adam) with Burn's autodiff.
    pub train_ms: Timing,
    /// The same with the encoder and processor differentiated on the host
    /// (`mrflow_layers::backprop`), on devices that have it.
    pub fused_train_ms: Option<Timing>,
    /// Seconds per training step of the default engine (`auto`: the host backward on
    /// flex, Burn's autodiff elsewhere): median and range over the repeats.
    pub train_step_s: Timing,
    /// Seconds per rollout step of the default engine (`auto`: fused on flex).
    pub rollout_step_s: Timing,
}

/// LagrangeBench's RPF-2D connectivity radius.
pub const RPF_BENCHMARK_RADIUS: f64 = 0.036;

/// A jittered RPF lattice (dx = 0.025, 40 x 80 = 3,200 particles in the periodic 1 x 2
/// box, jitter 0.1 dx) moving with a shear: six frames of history, connectivity `radius`.
pub fn rpf_benchmark_state(radius: f64) -> (DatasetMeta, Vec<f32>, Vec<i32>) {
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
    let meta = DatasetMeta {
        dim: 2,
        bounds: vec![[0.0, 1.0], [0.0, 2.0]],
        periodic: vec![true, true],
        dt: 0.05,
        dx,
        connectivity_radius: radius,
        external_force: Some(BodyForce::ReversePoiseuille { magnitude: 1.0 }),
        bodies: vec![],
        stats: None,
    };
    (meta, frames, vec![0; nx * ny])
}

fn read_back(t: Tensor<2>) {
    // reading a value forces lazy (fused) backends to run the work
    let _ = t.slice(burn::tensor::s![0..1, 0..1]).into_data();
}

/// The model description of the benchmark state: RPF features, fixed statistics, and the
/// graph capacity of its frames.
///
/// # Errors
/// When the capacity cannot be estimated from the frames.
pub fn benchmark_spec(
    meta: &DatasetMeta,
    frames: &[f32],
    types: &[i32],
) -> Result<(ModelSpec, mrflow_graphs::Capacity)> {
    let n = types.len();
    let features = Features {
        dim: 2,
        n_velocities: 5,
        n_accelerations: 0,
        n_particle_types: 1,
        resolution: false,
        external_force: true,
        bounds: meta.bounds.clone(),
        periodic: meta.periodic.clone(),
        radius: meta.connectivity_radius,
        bodies: vec![],
        speed_reference: None,
    };
    let (vel_std, acc_std) = ([0.03, 0.001], [6e-4, 3e-4]);
    let normaliser = Normaliser::new((&[0.0, 0.0], &vel_std), (&[0.0, 0.0], &acc_std), 3e-4);
    let stats = Normalisation {
        velocity: AxisStats {
            mean: vec![0.0; 2],
            std: vel_std.to_vec(),
        },
        acceleration: AxisStats {
            mean: vec![0.0; 2],
            std: acc_std.to_vec(),
        },
    };
    let split = Split {
        sequences: vec![Sequence {
            positions: frames.to_vec(),
            particle_type: types.to_vec(),
            n_frames: 6,
            n_particles: n,
            external_force: None,
        }],
    };
    let capacity = estimate_capacity(meta, &split, 1, 1.2, 6)?;
    let spec = ModelSpec {
        format: mrflow_learn::spec::MODEL_FORMAT.into(),
        features,
        normaliser,
        stats,
        meta: meta.clone(),
        edges_per_node: capacity.edges as f64 / 1.2 / n as f64,
    };
    Ok((spec, capacity))
}

/// Milliseconds of the features, encoder, processor and decoder of one forward pass.
fn time_pieces(model: &Gns, spec: &ModelSpec, g: &GraphsTuple, repeats: usize) -> [Timing; 4] {
    let (features, normaliser) = (&spec.features, &spec.normaliser);
    let mut pieces = [Vec::new(), Vec::new(), Vec::new(), Vec::new()];
    for r in 0..repeats + 1 {
        let t = Instant::now();
        let nodes = features.nodes(g, normaliser);
        let edges = features.edges(g);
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
        read_back(model.decoder().forward(h).mean);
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
    pieces.map(Timing::of)
}

/// Milliseconds of the fused encoder and processor alone on `host`'s graph.
fn time_fused_latents(
    model: &Gns,
    spec: &ModelSpec,
    host: &HostGraph,
    device: &Device,
    repeats: usize,
) -> Result<Timing> {
    let g = host.to_device(device);
    let fused = FusedGns::new(model);
    let host_values = |t: Tensor<2>| -> Result<Vec<f32>> {
        t.into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .map_err(|e| anyhow::anyhow!("reading features back: {e:?}"))
    };
    let nodes = host_values(spec.features.nodes(&g, &spec.normaliser))?;
    let edges = host_values(spec.features.edges(&g))?;
    let (senders, receivers) = (&host.senders[..host.n_edge], &host.receivers[..host.n_edge]);
    time_ms(repeats, || {
        std::hint::black_box(fused.latents(&nodes, &edges, senders, receivers));
        Ok(())
    })
}

/// Milliseconds of a training step (forward, backward, Adam) on `host` with a target, the
/// encoder and processor differentiated on the host when `host_backward`.
fn time_training(
    gns: GnsConfig,
    spec: ModelSpec,
    host: &HostGraph,
    device: &Device,
    repeats: usize,
    host_backward: bool,
) -> Result<Timing> {
    let ad = device.clone().autodiff();
    ad.seed(0);
    let objective = NextAcceleration::new(gns, spec).with_host_backward(host_backward);
    let mut model = Some(objective.init(&ad)?);
    let mut host = host.clone();
    host.target_acceleration = Some(vec![1e-4; host.capacity.nodes * 2]);
    let g = host.to_device(&ad);
    let mut optim = AdamConfig::new().init();
    time_ms(repeats, || {
        // the optimiser takes the module by value: no second reference may keep its
        // parameters from being updated in place
        let m = model
            .take()
            .context("the model is put back after every step")?;
        let (_, grads) = objective.gradients(&m, &host, &g)?;
        let m = optim.step(1e-4, m, grads);
        let _ = parameter_values(&m).first().copied();
        model = Some(m);
        Ok(())
    })
}

/// Times rollout steps, the pieces of a forward pass and training steps of `gns` on the
/// RPF benchmark state with connectivity `radius`, `repeats` times each after one warm-up.
///
/// # Errors
/// A radius that is not positive, or a failure of the model or graph.
pub fn bench_gns(gns: GnsConfig, radius: f64, device: &Device, repeats: usize) -> Result<GnsBench> {
    if !(radius.is_finite() && radius > 0.0) {
        bail!("the connectivity radius must be positive and finite, got {radius}");
    }
    let repeats = repeats.max(1);
    let (meta, frames, types) = rpf_benchmark_state(radius);
    let (spec, capacity) = benchmark_spec(&meta, &frames, &types)?;
    let bx = meta.periodic_box()?;
    let mut host = None;
    let graph_ms = time_ms(repeats, || {
        let force = meta.external_force.as_ref();
        host = Some(rollout_graph(
            &meta, &bx, &frames, 6, &types, force, capacity,
        )?);
        Ok(())
    })?;
    let host = host.context("no graph built")?;
    device.seed(0);
    let mut sim = LearnedSimulator::new(gns, spec.clone(), device)?;
    let params = sim.model.num_params();
    sim.engine = Engine::Burn;
    let rollout =
        |sim: &LearnedSimulator| sim.rollout(&frames, &types, 1, device, |_| ()).map(drop);
    let rollout_ms = time_ms(repeats, || Ok(rollout(&sim)?))?;
    let model = sim.model.valid();
    let (mut fused_rollout_ms, mut fused_latents_ms) = (None, None);
    if fused::supports(device) {
        sim.engine = Engine::Fused;
        fused_rollout_ms = Some(time_ms(repeats, || Ok(rollout(&sim)?))?);
        fused_latents_ms = Some(time_fused_latents(&model, &spec, &host, device, repeats)?);
    }
    let pieces_ms = time_pieces(&model, &spec, &host.to_device(device), repeats);
    let train_ms = time_training(gns, spec.clone(), &host, device, repeats, false)?;
    let fused_train_ms = fused::supports(device)
        .then(|| time_training(gns, spec, &host, device, repeats, true))
        .transpose()?;
    let seconds = |t: &Timing| Timing {
        median: t.median / 1e3,
        min: t.min / 1e3,
        max: t.max / 1e3,
        repeats: t.repeats,
    };
    Ok(GnsBench {
        train_step_s: seconds(fused_train_ms.as_ref().unwrap_or(&train_ms)),
        rollout_step_s: seconds(fused_rollout_ms.as_ref().unwrap_or(&rollout_ms)),
        fused_train_ms,
        device: format!("{device:?}"),
        nodes: host.n_node,
        edges: host.n_edge,
        params,
        rollout_ms,
        fused_rollout_ms,
        fused_latents_ms,
        pieces_ms,
        graph_ms,
        train_ms,
    })
}

/// The Markdown table of GNS benchmarks on several devices, with ratios against the first
/// (medians; ranges in brackets).
pub fn markdown(rows: &[GnsBench]) -> String {
    let mut out = String::from(
        "| device | nodes | edges | params | rollout ms/step (burn) | rollout ms/step (fused) | \
         fused / burn | graph (host) ms | features / encoder / processor / decoder ms (burn) | \
         encoder + processor ms (fused) | train ms/step (burn) | train ms/step (host backward) | \
         host / burn | train steps/s | rollout (burn) vs first | train vs first |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let range = |t: &Timing| format!("{:.1} ({:.1}-{:.1})", t.median, t.min, t.max);
    let or_dash = |t: Option<&Timing>| t.map_or_else(|| "-".to_string(), range);
    let Some(first) = rows.first() else {
        return out;
    };
    for r in rows {
        let pieces: Vec<String> = r
            .pieces_ms
            .iter()
            .map(|t| format!("{:.1}", t.median))
            .collect();
        out += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.3} | {:.2} | \
             {:.2} |\n",
            r.device,
            r.nodes,
            r.edges,
            r.params,
            range(&r.rollout_ms),
            or_dash(r.fused_rollout_ms.as_ref()),
            r.fused_rollout_ms.map_or_else(
                || "-".into(),
                |f| format!("{:.3}", f.median / r.rollout_ms.median)
            ),
            range(&r.graph_ms),
            pieces.join(" / "),
            or_dash(r.fused_latents_ms.as_ref()),
            range(&r.train_ms),
            or_dash(r.fused_train_ms.as_ref()),
            r.fused_train_ms.map_or_else(
                || "-".into(),
                |f| format!("{:.3}", f.median / r.train_ms.median)
            ),
            1.0 / r.train_step_s.median,
            r.rollout_ms.median / first.rollout_ms.median,
            r.train_ms.median / first.train_ms.median
        );
    }
    out
}
