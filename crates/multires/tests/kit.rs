//! The multi-resolution kit against arithmetic: merges and splits conserve mass and
//! momentum to round-off, splits conserve kinetic energy and merges lose exactly
//! 1/2 sum m |v - v_c|^2; padding changes nothing; every particle is accounted for; the
//! apply step's gradients match finite differences.

use burn::tensor::{DType, Device, Tensor, TensorData};
use mrflow_graphs::PeriodicBox;
use mrflow_multires::apply::{apply, merge, split};
use mrflow_multires::{
    AssignParams, Capacity, MultiresError, NodeView, Nodes, Plan, PlanTensors, Region, Shape, plan,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Host copy of the node state.
#[derive(Clone, Debug, PartialEq)]
struct Host {
    dim: usize,
    x: Vec<f64>,
    v: Vec<f64>,
    m: Vec<f64>,
    live: Vec<bool>,
    coarse: Vec<bool>,
}

impl Host {
    fn view(&self) -> NodeView<'_> {
        NodeView {
            positions: &self.x,
            masses: &self.m,
            live: &self.live,
            coarse: &self.coarse,
        }
    }

    fn to_device(&self, device: &Device) -> Nodes {
        let n = self.m.len();
        let d = self.dim;
        let t = |v: Vec<f64>, c: usize| {
            Tensor::<2>::from_data(TensorData::new(v, [n, c]), (device, DType::F64))
        };
        let flag = |v: &[bool]| v.iter().map(|&b| if b { 1.0 } else { 0.0 }).collect();
        Nodes {
            positions: t(self.x.clone(), d),
            velocities: t(self.v.clone(), d),
            masses: t(self.m.clone(), 1),
            live: t(flag(&self.live), 1),
            coarse: t(flag(&self.coarse), 1),
            fields: None,
        }
    }

    fn from_device(nodes: &Nodes, dim: usize) -> Self {
        let r = |t: &Tensor<2>| {
            t.clone()
                .into_data()
                .convert::<f64>()
                .try_to_vec::<f64>()
                .unwrap()
        };
        let live = r(&nodes.live);
        let coarse = r(&nodes.coarse);
        for &f in live.iter().chain(&coarse) {
            assert!(f == 0.0 || f == 1.0, "flags must stay 0 or 1, got {f}");
        }
        Self {
            dim,
            x: r(&nodes.positions),
            v: r(&nodes.velocities),
            m: r(&nodes.masses),
            live: live.iter().map(|&f| f == 1.0).collect(),
            coarse: coarse.iter().map(|&f| f == 1.0).collect(),
        }
    }

    fn mass(&self) -> f64 {
        (0..self.m.len())
            .filter(|&i| self.live[i])
            .map(|i| self.m[i])
            .sum()
    }

    fn momentum(&self) -> Vec<f64> {
        (0..self.dim)
            .map(|k| {
                (0..self.m.len())
                    .filter(|&i| self.live[i])
                    .map(|i| self.m[i] * self.v[i * self.dim + k])
                    .sum()
            })
            .collect()
    }

    fn kinetic(&self) -> f64 {
        (0..self.m.len())
            .filter(|&i| self.live[i])
            .map(|i| {
                let v2: f64 = (0..self.dim)
                    .map(|k| self.v[i * self.dim + k].powi(2))
                    .sum();
                0.5 * self.m[i] * v2
            })
            .sum()
    }
}

fn cpu() -> Device {
    Device::flex()
}

/// A unit periodic box with a fine band `0.25 <= x <= 0.75` (2D) and particles on two
/// lattices: fine (dx_f) and coarse (2 dx_f), each where it belongs, plus `extra` padding
/// rows; then every particle moved by `shift` along x so some cross the interface.
fn band_scene(
    dim: usize,
    dx_f: f64,
    shift: f64,
    extra: usize,
    seed: u64,
) -> (Region, Host, AssignParams) {
    let lo = vec![0.0; dim];
    let hi = vec![1.0; dim];
    let geometry = PeriodicBox::new(lo, hi, vec![true; dim]).unwrap();
    let region = Region::new(
        vec![Shape::Band {
            axis: 0,
            lo: 0.25,
            hi: 0.75,
            velocity: None,
        }],
        geometry,
        "fine_region",
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut h = Host {
        dim,
        x: vec![],
        v: vec![],
        m: vec![],
        live: vec![],
        coarse: vec![],
    };
    for (dx, coarse) in [(dx_f, false), (2.0 * dx_f, true)] {
        let n = (1.0 / dx).round() as usize;
        let total = n.pow(dim as u32);
        for c in 0..total {
            let mut x = vec![0.0; dim];
            let mut rem = c;
            for xk in x.iter_mut() {
                *xk = (rem % n) as f64 * dx + 0.5 * dx;
                rem /= n;
            }
            let inside = region.depth(&x, 0.0) > 0.0;
            if inside == coarse {
                continue;
            }
            x[0] = (x[0] + shift).rem_euclid(1.0);
            h.x.extend_from_slice(&x);
            for _ in 0..dim {
                h.v.push(rng.random_range(-1.0..1.0));
            }
            h.m.push(dx.powi(dim as i32) * rng.random_range(0.8..1.2));
            h.live.push(true);
            h.coarse.push(coarse);
        }
    }
    for _ in 0..extra {
        h.x.extend(std::iter::repeat_n(0.0, dim));
        h.v.extend(std::iter::repeat_n(0.0, dim));
        h.m.push(0.0);
        h.live.push(false);
        h.coarse.push(false);
    }
    let params = AssignParams {
        dx_fine: dx_f,
        hysteresis: dx_f,
        max_group_radius: dx_f,
    };
    (region, h, params)
}

fn capacity(h: &Host, merges: usize, splits: usize) -> Capacity {
    Capacity {
        nodes: h.m.len(),
        merges,
        splits,
    }
}

/// Every real op's slots are distinct, merge members were live fine particles, split
/// parents live coarse ones, daughters went to the parent's slot or free ones.
fn check_identity(before: &Host, after: &Host, p: &Plan) {
    let n = p.nodes;
    let g = p.group;
    let mut touched = vec![0u32; n];
    let mut freed = vec![false; n];
    for (op, &valid) in p.merge_valid.iter().enumerate() {
        let members = &p.merge_members[op * g..(op + 1) * g];
        if !valid {
            assert!(
                members.iter().all(|&i| i as usize == n),
                "padding merge must point at the sink"
            );
            continue;
        }
        for (k, &i) in members.iter().enumerate() {
            let i = i as usize;
            assert!(
                before.live[i] && !before.coarse[i],
                "member {i} must be a live fine particle"
            );
            touched[i] += 1;
            if k > 0 {
                freed[i] = true;
            }
        }
    }
    for (op, &valid) in p.split_valid.iter().enumerate() {
        let parent = p.split_parent[op] as usize;
        let targets = &p.split_targets[op * g..(op + 1) * g];
        if !valid {
            assert!(parent == n && targets.iter().all(|&i| i as usize == n));
            continue;
        }
        assert!(before.live[parent] && before.coarse[parent]);
        assert_eq!(targets[0] as usize, parent);
        touched[parent] += 1;
        for &t in &targets[1..] {
            let t = t as usize;
            assert!(
                !before.live[t] || freed[t],
                "daughter slot {t} was not free"
            );
            touched[t] += 1;
        }
    }
    assert!(
        touched
            .iter()
            .enumerate()
            .all(|(i, &c)| c <= 1 || (c == 2 && freed[i])),
        "a slot was used twice"
    );
    // untouched rows are bitwise unchanged; the live count is the report's
    for (i, &t) in touched.iter().enumerate() {
        if t == 0 {
            assert_eq!(before.live[i], after.live[i], "row {i}");
            if before.live[i] {
                assert_eq!(before.m[i], after.m[i], "row {i}");
                assert_eq!(
                    &before.x[i * p.dim..(i + 1) * p.dim],
                    &after.x[i * p.dim..(i + 1) * p.dim]
                );
                assert_eq!(
                    &before.v[i * p.dim..(i + 1) * p.dim],
                    &after.v[i * p.dim..(i + 1) * p.dim]
                );
            }
        }
    }
    assert_eq!(
        after.live.iter().filter(|&&l| l).count(),
        p.report.live_after
    );
    // padding rows hold zeros, nothing else
    for i in 0..n {
        if !after.live[i] {
            assert_eq!(after.m[i], 0.0, "padding row {i} must have zero mass");
            assert!(
                after.x[i * p.dim..(i + 1) * p.dim]
                    .iter()
                    .all(|x| x.is_finite())
            );
        }
    }
}

#[test]
fn merges_and_splits_conserve_mass_and_momentum_and_account_for_every_particle() {
    for dim in [2, 3] {
        let (dx_f, shift) = if dim == 2 {
            (0.025, 0.1)
        } else {
            (0.0625, 0.2)
        };
        let (region, before, params) = band_scene(dim, dx_f, shift, 4000, 1);
        let caps = capacity(&before, 400, 400);
        let p = plan(&region, 0.0, before.view(), &params, &caps).unwrap();
        let r = p.report;
        eprintln!("{dim}D: {r:?}");
        assert!(r.merges >= 10 && r.splits >= 10, "{r:?}");
        p.check_capacity().unwrap();
        let dev = cpu();
        let pt = PlanTensors::new(&p, &dev, DType::F64);
        let geo = region.geometry().clone();
        let after = Host::from_device(&apply(before.to_device(&dev), &pt, &geo, dx_f), dim);
        check_identity(&before, &after, &p);
        let (m0, m1) = (before.mass(), after.mass());
        assert!((m1 - m0).abs() <= 1e-14 * m0, "mass {m0} -> {m1}");
        let (p0, p1) = (before.momentum(), after.momentum());
        for k in 0..dim {
            assert!(
                (p1[k] - p0[k]).abs() <= 1e-14 * m0,
                "momentum {p0:?} -> {p1:?}"
            );
        }
        // merged particles are coarse, daughters fine, the counts add up
        let coarse0 = before
            .coarse
            .iter()
            .zip(&before.live)
            .filter(|(c, l)| **c && **l)
            .count();
        let coarse1 = after
            .coarse
            .iter()
            .zip(&after.live)
            .filter(|(c, l)| **c && **l)
            .count();
        assert_eq!(coarse1, coarse0 + r.merges - r.splits);
        eprintln!(
            "{dim}D: {} merges, {} splits; mass error {:.1e}, momentum error {:.1e}",
            r.merges,
            r.splits,
            (m1 - m0).abs() / m0,
            (0..dim).map(|k| (p1[k] - p0[k]).abs()).fold(0.0, f64::max) / m0
        );
    }
}

#[test]
fn split_keeps_kinetic_energy_and_merge_loses_the_internal_part() {
    let dim = 2;
    let dx_f = 0.025;
    let (region, before, params) = band_scene(dim, dx_f, 0.1, 4000, 2);
    let caps = capacity(&before, 400, 0);
    let p = plan(&region, 0.0, before.view(), &params, &caps).unwrap();
    assert!(p.report.merges > 0);
    // expected loss: 1/2 sum m_k |v_k - v_c|^2 over each group
    let g = p.group;
    let mut loss = 0.0;
    for op in 0..p.report.merges {
        let members: Vec<usize> = p.merge_members[op * g..(op + 1) * g]
            .iter()
            .map(|&i| i as usize)
            .collect();
        let m: f64 = members.iter().map(|&i| before.m[i]).sum();
        for k in 0..dim {
            let vc: f64 = members
                .iter()
                .map(|&i| before.m[i] * before.v[i * dim + k])
                .sum::<f64>()
                / m;
            loss += members
                .iter()
                .map(|&i| 0.5 * before.m[i] * (before.v[i * dim + k] - vc).powi(2))
                .sum::<f64>();
        }
    }
    let dev = cpu();
    let geo = region.geometry().clone();
    let pt = PlanTensors::new(&p, &dev, DType::F64);
    let merged = Host::from_device(&merge(before.to_device(&dev), &pt, &geo), dim);
    let (e0, e1) = (before.kinetic(), merged.kinetic());
    eprintln!(
        "merge: kinetic energy {e0:.6e} -> {e1:.6e}, loss {:.3e} = {:.2}% (predicted {loss:.3e})",
        e0 - e1,
        100.0 * (e0 - e1) / e0
    );
    assert!(
        ((e0 - e1) - loss).abs() <= 1e-12 * e0,
        "{} vs {loss}",
        e0 - e1
    );
    // splits keep it exactly
    let caps = capacity(&before, 0, 400);
    let p = plan(&region, 0.0, before.view(), &params, &caps).unwrap();
    assert!(p.report.splits > 0);
    let pt = PlanTensors::new(&p, &dev, DType::F64);
    let split_state = Host::from_device(&split(before.to_device(&dev), &pt, &geo, dx_f), dim);
    let e2 = split_state.kinetic();
    assert!((e2 - e0).abs() <= 1e-14 * e0, "{e0} -> {e2}");
}

#[test]
fn daughters_sit_on_the_fine_lattice_around_the_parent() {
    for dim in [2, 3] {
        let geometry = PeriodicBox::new(vec![0.0; dim], vec![1.0; dim], vec![true; dim]).unwrap();
        let region = Region::new(
            vec![Shape::Sphere {
                centre: vec![0.5; dim],
                radius: 0.3,
                velocity: None,
            }],
            geometry,
            "fine_region",
        )
        .unwrap();
        // one coarse particle at the centre, one at the periodic corner (stays), padding
        let g = 1usize << dim;
        let mut x = vec![0.5; dim];
        x.extend(vec![0.01; dim]);
        x.extend(vec![0.0; g * dim]);
        let n = 2 + g;
        let mut v = vec![0.0; n * dim];
        v[..dim]
            .iter_mut()
            .enumerate()
            .for_each(|(k, vk)| *vk = 1.0 + k as f64);
        let mut m = vec![0.0; n];
        m[0] = 4.0;
        m[1] = 4.0;
        let mut live = vec![false; n];
        live[0] = true;
        live[1] = true;
        let coarse = live.clone();
        let h = Host {
            dim,
            x,
            v,
            m,
            live,
            coarse,
        };
        let params = AssignParams {
            dx_fine: 0.1,
            hysteresis: 0.1,
            max_group_radius: 0.2,
        };
        let p = plan(
            &region,
            0.0,
            h.view(),
            &params,
            &Capacity {
                nodes: n,
                merges: 1,
                splits: 2,
            },
        )
        .unwrap();
        assert_eq!((p.report.splits, p.report.split_padding), (1, 1));
        let dev = cpu();
        let pt = PlanTensors::new(&p, &dev, DType::F64);
        let out = Host::from_device(&apply(h.to_device(&dev), &pt, region.geometry(), 0.1), dim);
        let mut corners: Vec<Vec<f64>> = (0..n)
            .filter(|&i| out.live[i] && i != 1)
            .map(|i| out.x[i * dim..(i + 1) * dim].to_vec())
            .collect();
        corners.sort_by(|a, b| a.partial_cmp(b).unwrap());
        assert_eq!(corners.len(), g);
        for (k, c) in corners.iter().enumerate() {
            for (j, &cj) in c.iter().enumerate() {
                let bit = (k >> (dim - 1 - j)) & 1;
                let expect = if bit == 1 { 0.55 } else { 0.45 };
                assert!((cj - expect).abs() < 1e-15, "{dim}D corner {k}: {c:?}");
            }
        }
        for i in (0..n).filter(|&i| out.live[i] && i != 1) {
            assert_eq!(out.m[i], 4.0 / g as f64);
            assert!(!out.coarse[i]);
            assert_eq!(&out.v[i * dim..(i + 1) * dim], &h.v[..dim]);
        }
        assert!(out.coarse[1] && out.x[dim..2 * dim] == h.x[dim..2 * dim]);
    }
}

#[test]
fn a_merge_across_the_periodic_seam_lands_at_the_minimum_image_centre() {
    // four fine particles around the corner (0, 0) of a periodic box, all in the coarse
    // region: their centre of mass is the corner, not the box centre
    let geometry = PeriodicBox::new(vec![0.0; 2], vec![1.0; 2], vec![true; 2]).unwrap();
    let region = Region::new(
        vec![Shape::Sphere {
            centre: vec![0.5, 0.5],
            radius: 0.2,
            velocity: None,
        }],
        geometry,
        "fine_region",
    )
    .unwrap();
    let x = vec![0.01, 0.01, 0.99, 0.01, 0.01, 0.99, 0.99, 0.99];
    let h = Host {
        dim: 2,
        x,
        v: vec![1.0, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, -1.0],
        m: vec![1.0; 4],
        live: vec![true; 4],
        coarse: vec![false; 4],
    };
    let params = AssignParams {
        dx_fine: 0.02,
        hysteresis: 0.02,
        max_group_radius: 0.05,
    };
    let p = plan(
        &region,
        0.0,
        h.view(),
        &params,
        &Capacity {
            nodes: 4,
            merges: 2,
            splits: 1,
        },
    )
    .unwrap();
    assert_eq!(p.report.merges, 1);
    let dev = cpu();
    let pt = PlanTensors::new(&p, &dev, DType::F64);
    let out = Host::from_device(&apply(h.to_device(&dev), &pt, region.geometry(), 0.02), 2);
    let lead = p.merge_members[0] as usize;
    let c = &out.x[2 * lead..2 * lead + 2];
    let off = |a: f64| a.min(1.0 - a);
    assert!(off(c[0]) < 1e-12 && off(c[1]) < 1e-12, "{c:?}");
    assert_eq!(out.m[lead], 4.0);
    assert!(out.v[2 * lead].abs() < 1e-15 && out.v[2 * lead + 1].abs() < 1e-15);
}

#[test]
fn overflow_is_reported_and_missing_capacity_is_an_error_with_the_numbers() {
    let (region, before, params) = band_scene(2, 0.025, 0.1, 50, 3);
    // few slots: real work beyond them is left for later and counted
    let p = plan(
        &region,
        0.0,
        before.view(),
        &params,
        &capacity(&before, 5, 5),
    )
    .unwrap();
    let r = p.report;
    assert_eq!(
        (r.merges, r.splits, r.merge_padding, r.split_padding),
        (5, 5, 0, 0)
    );
    assert!(r.merge_overflow > 0 && r.split_overflow > 0, "{r:?}");
    p.check_capacity().unwrap();
    // many split slots but 50 free rows (+ 3 per merge): splits beyond that are refused
    let p = plan(
        &region,
        0.0,
        before.view(),
        &params,
        &capacity(&before, 0, 400),
    )
    .unwrap();
    let r = p.report;
    assert_eq!(r.splits, 50 / 3);
    assert!(r.split_no_room > 0 && r.node_shortfall > 0, "{r:?}");
    let e = p.check_capacity().unwrap_err();
    let msg = e.to_string();
    eprintln!("{msg}");
    assert!(matches!(e, MultiresError::Capacity { short, .. } if short == r.node_shortfall));
    assert!(
        msg.contains(&before.m.len().to_string()) && msg.contains("more"),
        "{msg}"
    );
    // the refused splits did not touch the state
    let dev = cpu();
    let pt = PlanTensors::new(&p, &dev, DType::F64);
    let after = Host::from_device(
        &apply(before.to_device(&dev), &pt, region.geometry(), 0.025),
        2,
    );
    check_identity(&before, &after, &p);
}

#[test]
fn padding_only_plans_change_nothing() {
    let (region, before, params) = band_scene(2, 0.025, 0.0, 100, 4);
    // unshifted: every particle is where it belongs, so every slot is padding
    let p = plan(
        &region,
        0.0,
        before.view(),
        &params,
        &capacity(&before, 64, 64),
    )
    .unwrap();
    assert_eq!((p.report.merges, p.report.splits), (0, 0));
    assert_eq!((p.report.merge_padding, p.report.split_padding), (64, 64));
    let dev = cpu();
    let pt = PlanTensors::new(&p, &dev, DType::F64);
    let after = Host::from_device(
        &apply(before.to_device(&dev), &pt, region.geometry(), 0.025),
        2,
    );
    assert_eq!(after, before);
}

#[test]
fn hysteresis_keeps_split_daughters_from_merging_back() {
    let (region, before, params) = band_scene(2, 0.025, 0.1, 4000, 5);
    let dev = cpu();
    let geo = region.geometry().clone();
    let caps = capacity(&before, 0, 400);
    let p = plan(&region, 0.0, before.view(), &params, &caps).unwrap();
    let after = Host::from_device(
        &apply(
            before.to_device(&dev),
            &PlanTensors::new(&p, &dev, DType::F64),
            &geo,
            0.025,
        ),
        2,
    );
    // a second pass at once finds nothing to do: no daughter is a merge candidate
    let q = plan(
        &region,
        0.0,
        after.view(),
        &params,
        &capacity(&after, 400, 400),
    )
    .unwrap();
    assert_eq!(q.report.splits, 0);
    let daughters_merged = (0..q.report.merges).any(|op| {
        q.merge_members[op * 4..op * 4 + 4]
            .iter()
            .any(|&i| p.split_targets.contains(&i))
    });
    assert!(!daughters_merged);
    // and a hysteresis below dx_f / sqrt(2) is refused
    let bad = AssignParams {
        hysteresis: 0.5 * params.dx_fine,
        ..params
    };
    let e = plan(&region, 0.0, before.view(), &bad, &caps)
        .unwrap_err()
        .to_string();
    assert!(e.contains("hysteresis"), "{e}");
}

#[test]
fn inputs_of_the_wrong_length_are_errors() {
    let (region, before, params) = band_scene(2, 0.05, 0.1, 0, 6);
    let mut caps = capacity(&before, 4, 4);
    caps.nodes += 1;
    let e = plan(&region, 0.0, before.view(), &params, &caps).unwrap_err();
    assert!(
        matches!(
            e,
            MultiresError::Shape {
                what: "positions",
                ..
            }
        ),
        "{e}"
    );
}

/// `loss = sum w . (x', v', m')` after one apply, as a function of the inputs.
fn loss_of(
    inputs: &[f64],
    base: &Host,
    plan: &PlanTensors,
    geo: &mrflow_graphs::PeriodicBox,
    w: &[f64],
    dev: &Device,
) -> f64 {
    let n = base.m.len();
    let d = base.dim;
    let mut h = base.clone();
    h.x.copy_from_slice(&inputs[..n * d]);
    h.v.copy_from_slice(&inputs[n * d..2 * n * d]);
    h.m.copy_from_slice(&inputs[2 * n * d..]);
    let out = Host::from_device(&apply(h.to_device(dev), plan, geo, 0.025), d);
    let all: Vec<f64> = out.x.iter().chain(&out.v).chain(&out.m).copied().collect();
    all.iter().zip(w).map(|(a, b)| a * b).sum()
}

#[test]
fn gradients_through_merge_and_split_match_finite_differences() {
    let (region, before, params) = band_scene(2, 0.025, 0.1, 400, 7);
    let caps = capacity(&before, 40, 40);
    let p = plan(&region, 0.0, before.view(), &params, &caps).unwrap();
    assert!(p.report.merges > 0 && p.report.splits > 0);
    let geo = region.geometry().clone();
    let n = before.m.len();
    let d = 2;
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let w: Vec<f64> = (0..(2 * d + 1) * n)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    // autodiff
    let dev = cpu().autodiff();
    let pt = PlanTensors::new(&p, &dev, DType::F64);
    let nodes = before.to_device(&dev);
    let (x, v, m) = (
        nodes.positions.clone().require_grad(),
        nodes.velocities.clone().require_grad(),
        nodes.masses.clone().require_grad(),
    );
    let out = apply(
        Nodes {
            positions: x.clone(),
            velocities: v.clone(),
            masses: m.clone(),
            ..nodes
        },
        &pt,
        &geo,
        0.025,
    );
    let wt = |lo: usize, c: usize| {
        Tensor::<2>::from_data(
            TensorData::new(w[lo..lo + n * c].to_vec(), [n, c]),
            (&dev, DType::F64),
        )
    };
    let loss = (out.positions * wt(0, d)).sum()
        + (out.velocities * wt(n * d, d)).sum()
        + (out.masses * wt(2 * n * d, 1)).sum();
    let grads = loss.backward();
    let read = |t: Tensor<2>| t.into_data().convert::<f64>().try_to_vec::<f64>().unwrap();
    let g: Vec<f64> = [x.grad(&grads), v.grad(&grads), m.grad(&grads)]
        .into_iter()
        .flat_map(|t| read(t.expect("gradient")))
        .collect();
    // central differences on the plain device, at every input touched by a real op and
    // at some untouched ones
    let plain = cpu();
    let ptp = PlanTensors::new(&p, &plain, DType::F64);
    let inputs: Vec<f64> = before
        .x
        .iter()
        .chain(&before.v)
        .chain(&before.m)
        .copied()
        .collect();
    let mut rows: Vec<usize> = p
        .merge_members
        .iter()
        .chain(&p.split_parent)
        .map(|&i| i as usize)
        .filter(|&i| i < n)
        .collect();
    rows.extend([0, 1, 2]);
    rows.sort_unstable();
    rows.dedup();
    let mut worst: f64 = 0.0;
    let mut checked = 0;
    for &row in rows.iter().step_by(3) {
        let mut coords: Vec<usize> = (0..d).map(|k| row * d + k).collect();
        coords.extend((0..d).map(|k| n * d + row * d + k));
        coords.push(2 * n * d + row);
        for c in coords {
            // relative steps: the masses are ~6e-4, the positions ~0.5
            let eps = 1e-5 * inputs[c].abs().max(1e-4);
            let mut up = inputs.clone();
            up[c] += eps;
            let mut down = inputs.clone();
            down[c] -= eps;
            let fd = (loss_of(&up, &before, &ptp, &geo, &w, &plain)
                - loss_of(&down, &before, &ptp, &geo, &w, &plain))
                / (2.0 * eps);
            let err = (fd - g[c]).abs() / g[c].abs().max(1e-3);
            worst = worst.max(err);
            checked += 1;
        }
    }
    eprintln!(
        "gradient vs central differences at {checked} inputs: worst relative error {worst:.2e}"
    );
    assert!(worst < 1e-5, "{worst}");
}

#[test]
fn fields_are_mass_weighted_on_merge_and_inherited_on_split() {
    let (region, before, params) = band_scene(2, 0.025, 0.1, 4000, 9);
    let p = plan(
        &region,
        0.0,
        before.view(),
        &params,
        &capacity(&before, 400, 400),
    )
    .unwrap();
    let n = before.m.len();
    let field: Vec<f64> = (0..2 * n).map(|i| (i as f64 * 0.37).sin()).collect();
    let dev = cpu();
    let pt = PlanTensors::new(&p, &dev, DType::F64);
    let mut nodes = before.to_device(&dev);
    nodes.fields = Some(Tensor::<2>::from_data(
        TensorData::new(field.clone(), [n, 2]),
        (&dev, DType::F64),
    ));
    let out = apply(nodes, &pt, region.geometry(), 0.025);
    let f = out
        .fields
        .unwrap()
        .into_data()
        .convert::<f64>()
        .try_to_vec::<f64>()
        .unwrap();
    let g = p.group;
    for op in 0..p.report.merges {
        let members: Vec<usize> = p.merge_members[op * g..(op + 1) * g]
            .iter()
            .map(|&i| i as usize)
            .collect();
        let m: f64 = members.iter().map(|&i| before.m[i]).sum();
        for c in 0..2 {
            let mean = members
                .iter()
                .map(|&i| before.m[i] * field[2 * i + c])
                .sum::<f64>()
                / m;
            assert!((f[2 * members[0] + c] - mean).abs() < 1e-14, "merge {op}");
            for &i in &members[1..] {
                // freed rows hold zeros unless a daughter took them
                if !p.split_targets.contains(&(i as u32)) {
                    assert_eq!(f[2 * i + c], 0.0);
                }
            }
        }
    }
    for op in 0..p.report.splits {
        let parent = p.split_parent[op] as usize;
        for &t in &p.split_targets[op * g..(op + 1) * g] {
            let t = t as usize;
            assert_eq!(&f[2 * t..2 * t + 2], &field[2 * parent..2 * parent + 2]);
        }
    }
}

#[cfg(feature = "wgpu")]
#[test]
fn apply_on_wgpu_matches_the_cpu() {
    // Mesa's software Vulkan driver in CI, a GPU elsewhere; f32 as most GPUs lack f64
    let gpu = Device::wgpu(burn::tensor::DeviceKind::DefaultDevice);
    let (region, before, params) = band_scene(2, 0.025, 0.1, 4000, 10);
    let p = plan(
        &region,
        0.0,
        before.view(),
        &params,
        &capacity(&before, 400, 400),
    )
    .unwrap();
    assert!(p.report.merges > 0 && p.report.splits > 0);
    let geo = region.geometry().clone();
    let on = |dev: &Device, dtype: DType| {
        let n = before.m.len();
        let t = |v: Vec<f64>, c: usize| {
            Tensor::<2>::from_data(TensorData::new(v, [n, c]), (dev, dtype))
        };
        let h = before.to_device(&cpu());
        let back = |x: Tensor<2>| x.into_data().convert::<f64>().try_to_vec::<f64>().unwrap();
        let nodes = Nodes {
            positions: t(back(h.positions), 2),
            velocities: t(back(h.velocities), 2),
            masses: t(back(h.masses), 1),
            live: t(back(h.live), 1),
            coarse: t(back(h.coarse), 1),
            fields: None,
        };
        Host::from_device(
            &apply(nodes, &PlanTensors::new(&p, dev, dtype), &geo, 0.025),
            2,
        )
    };
    for dtype in [DType::F32, DType::F64] {
        if !gpu.supports_dtype(dtype) {
            eprintln!("the adapter has no {dtype:?}: skipped");
            continue;
        }
        let a = on(&cpu(), dtype);
        let b = on(&gpu, dtype);
        assert_eq!(a.live, b.live);
        assert_eq!(a.coarse, b.coarse);
        let worst =
            a.x.iter()
                .chain(&a.v)
                .chain(&a.m)
                .zip(b.x.iter().chain(&b.v).chain(&b.m))
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
        eprintln!("apply wgpu vs flex {dtype:?}: max difference {worst:.2e}");
        // positions O(1), masses O(1e-3): f32 round-off, or f64 round-off in f64
        let tolerance = if dtype == DType::F64 { 1e-13 } else { 1e-6 };
        assert!(worst < tolerance, "{dtype:?}: {worst}");
    }
}
