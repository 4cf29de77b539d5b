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
    let median = |mut t: Vec<f64>| {
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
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
