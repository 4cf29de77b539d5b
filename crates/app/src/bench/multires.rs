use std::path::Path;

use anyhow::{Context, Result};
use burn::tensor::{DType, Device};
use serde::Serialize;

use mrflow_multires::apply::{PlanTensors, apply};
use mrflow_multires::{AssignParams, Capacity, NodeView, Plan, Region, Shape, plan};
use mrflow_sph::dual::{DualSimulation, nodes};
use mrflow_sph::{Scene, Solver};

use super::{Timing, time_ms};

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
    /// Milliseconds of the host assignment ([`mrflow_multires::plan`]).
    pub plan_ms: Timing,
    /// Milliseconds of the device apply (upload of the plan, merge, split, read-back).
    pub apply_ms: Timing,
    /// Milliseconds of one solver step without a pass.
    pub step_ms: Timing,
}

/// The crossing scene `scene` with `dx` replaced, no passes of its own, and the same
/// fine region drifting by `3 dx` along x per time unit (seen at t = 1 by the timed pass).
fn shifted_setup(
    scene: &Scene,
    dx: f64,
    device: &Device,
) -> Result<(DualSimulation, Region, AssignParams)> {
    let mut s = scene.clone();
    s.dx = dx;
    s.dt = None;
    s.t_end = 1e9;
    let mr = s
        .multi_resolution
        .as_mut()
        .context("the benchmark scene needs a multi_resolution section")?;
    mr.every = u64::MAX;
    s.revalidate(Path::new("benchmark scene"))?;
    let sim = DualSimulation::new(&s, device)?;
    let dim = s.dim();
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
    let region = Region::new(shifted, sim.region().geometry().clone(), "benchmark")?;
    let mr = s.multi_resolution.as_ref().context("checked above")?;
    let params = AssignParams {
        dx_fine: dx,
        hysteresis: mr.hysteresis * dx,
        max_group_radius: mr.max_group_radius * dx,
    };
    Ok((sim, region, params))
}

/// Times the pass of the crossing scene `scene` (with `dx` replaced) on a state in which
/// the fine band has moved by `3 dx` since the particles were placed, so a column of
/// coarse particles is due to split and a column of fine ones to merge; and a solver
/// step of the same state. `repeats` timed runs of each after one warm-up.
///
/// # Errors
/// A scene without `multi_resolution`, or a failure of the plan, apply or step.
pub fn bench_multires(
    scene: &Scene,
    dx: f64,
    repeats: usize,
    device: &Device,
) -> Result<MultiresBench> {
    let (mut sim, region, params) = shifted_setup(scene, dx, device)?;
    let n = sim.len();
    let cap = sim.capacity();
    let capacity = Capacity {
        nodes: cap.nodes,
        merges: cap.merges.max(n / 4),
        splits: cap.splits.max(n / 4),
    };
    let snap = sim.snapshot()?;
    let f = &snap.frame;
    let live = f.live();
    let coarse: Vec<bool> = f
        .kind
        .iter()
        .map(|&k| k == mrflow_sph::solver::COARSE)
        .collect();
    let view = NodeView {
        positions: &f.positions,
        masses: &f.mass,
        live: &live,
        coarse: &coarse,
    };
    let mut last: Option<Plan> = None;
    let plan_ms = time_ms(repeats, || {
        last = Some(plan(&region, 1.0, view, &params, &capacity)?);
        Ok(())
    })?;
    let p = last.context("at least one repeat")?;
    let geometry = region.geometry().clone();
    let state = nodes(&snap, device);
    let apply_ms = time_ms(repeats, || {
        let out = apply(
            state.clone(),
            &PlanTensors::new(&p, device, DType::F64),
            &geometry,
            dx,
        );
        // reading the results back forces lazy backends to run the work
        let _ = out.positions.into_data();
        let _ = out.masses.into_data();
        Ok(())
    })?;
    let step_ms = time_ms(repeats, || Ok(sim.advance().map(drop)?))?;
    Ok(MultiresBench {
        n,
        capacity: capacity.nodes,
        splits: p.report.splits,
        merges: p.report.merges,
        ungrouped: p.report.ungrouped,
        plan_ms,
        apply_ms,
        step_ms,
    })
}

/// The Markdown table of `rows` (apply on `device`).
pub fn markdown(rows: &[MultiresBench], device: &str) -> String {
    let mut out = format!(
        "| particles | capacity | splits | merges | ungrouped | plan (host) ms | apply ({device}) ms | \
         solver step ms | plan / step | apply / step |\n|---|---|---|---|---|---|---|---|---|---|\n"
    );
    let range = |t: &Timing| format!("{:.3} ({:.3}-{:.3})", t.median, t.min, t.max);
    for r in rows {
        out += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {:.2} | {:.2} |\n",
            r.n,
            r.capacity,
            r.splits,
            r.merges,
            r.ungrouped,
            range(&r.plan_ms),
            range(&r.apply_ms),
            range(&r.step_ms),
            r.plan_ms.median / r.step_ms.median,
            r.apply_ms.median / r.step_ms.median
        );
    }
    out
}
