//! Apply a [`Plan`] on the device: merges (mass sum, centre of mass, mass-weighted
//! velocity), then splits (daughters on the fine lattice around the parent), as tensor
//! operations with static shapes that keep gradients (gather, arithmetic, scatter-add).
//!
//! Every operation slot runs whether it is real or padding: padding slots point at a sink
//! row appended below the node rows and carry a zero weight, so they add exactly zero and
//! the sink is dropped at the end.

use burn::tensor::{DType, Device, Int, Tensor, TensorData};

use crate::Plan;
use mrflow_graphs::{BoxRows, PeriodicBox, scatter_add_rows};

/// Per-particle state with a fixed number of rows (live particles and padding).
#[derive(Clone, Debug)]
pub struct Nodes {
    /// `[nodes, dim]` positions.
    pub positions: Tensor<2>,
    /// `[nodes, dim]` velocities.
    pub velocities: Tensor<2>,
    /// `[nodes, 1]` masses (0 on padding rows).
    pub masses: Tensor<2>,
    /// `[nodes, 1]` 1 on live rows, 0 on padding.
    pub live: Tensor<2>,
    /// `[nodes, 1]` 1 for coarse particles, 0 for fine ones and padding.
    pub coarse: Tensor<2>,
    /// `[nodes, f]` intensive per-particle quantities (density, latent features): merges
    /// give the mass-weighted mean of the members, splits copy the parent's to each daughter.
    pub fields: Option<Tensor<2>>,
}

/// Device copies of a plan's index lists.
#[derive(Clone, Debug)]
pub struct PlanTensors {
    /// `[merges * group]`
    merge_members: Tensor<1, Int>,
    /// `[merges]`: member 0 of each merge
    merge_lead: Tensor<1, Int>,
    /// `[merges, 1]` 1 real, 0 padding
    merge_valid: Tensor<2>,
    /// `[splits]`
    split_parent: Tensor<1, Int>,
    /// `[splits * group]`
    split_targets: Tensor<1, Int>,
    /// `[splits, 1]`
    split_valid: Tensor<2>,
    merges: usize,
    splits: usize,
    group: usize,
}

impl PlanTensors {
    /// Uploads `plan` to `device`, weights in `dtype`.
    pub fn new(plan: &Plan, device: &Device, dtype: DType) -> Self {
        let ints = |v: &[u32]| {
            let data: Vec<i64> = v.iter().map(|&i| i64::from(i)).collect();
            let n = data.len();
            Tensor::<1, Int>::from_data(TensorData::new(data, [n]), device)
        };
        let weights = |v: &[bool]| {
            let data: Vec<f64> = v.iter().map(|&b| if b { 1.0 } else { 0.0 }).collect();
            let n = data.len();
            Tensor::<2>::from_data(TensorData::new(data, [n, 1]), (device, dtype))
        };
        let g = plan.group;
        let lead: Vec<u32> = plan.merge_members.iter().step_by(g).copied().collect();
        Self {
            merge_members: ints(&plan.merge_members),
            merge_lead: ints(&lead),
            merge_valid: weights(&plan.merge_valid),
            split_parent: ints(&plan.split_parent),
            split_targets: ints(&plan.split_targets),
            split_valid: weights(&plan.split_valid),
            merges: plan.merge_valid.len(),
            splits: plan.split_valid.len(),
            group: g,
        }
    }
}

impl Nodes {
    /// The same rows plus a zero sink row at index `n`, where padding operations point.
    fn with_sink(self) -> Self {
        Self {
            positions: with_sink(self.positions),
            velocities: with_sink(self.velocities),
            masses: with_sink(self.masses),
            live: with_sink(self.live),
            coarse: with_sink(self.coarse),
            fields: self.fields.map(with_sink),
        }
    }
}

fn with_sink(t: Tensor<2>) -> Tensor<2> {
    let [_, c] = t.dims();
    let zero = Tensor::<2>::zeros([1, c], (&t.device(), t.dtype()));
    Tensor::cat(vec![t, zero], 0)
}

fn drop_sink(t: Tensor<2>) -> Tensor<2> {
    let [n, _] = t.dims();
    t.narrow(0, 0, n - 1)
}

/// Merges the plan's groups: each becomes one coarse particle in member 0's slot with
/// the group's mass, centre of mass (minimum image) and mass-weighted velocity; the other
/// members' slots become padding.
///
/// # Shapes
/// `nodes` fields `[n, dim]` / `[n, 1]` in, the same out.
pub fn merge(nodes: Nodes, plan: &PlanTensors, geo: &PeriodicBox) -> Nodes {
    let [n, dim] = nodes.positions.dims();
    let (device, dtype) = (nodes.positions.device(), nodes.positions.dtype());
    let (m_ops, g) = (plan.merges, plan.group);
    if m_ops == 0 {
        return nodes;
    }
    let Nodes {
        positions: x,
        velocities: v,
        masses: m,
        live,
        coarse,
        fields,
    } = nodes.with_sink();
    let idx = plan.merge_members.clone();
    let xm = x.clone().select(0, idx.clone()).reshape([m_ops, g, dim]); // [M, G, dim]
    let vm = v.clone().select(0, idx.clone()).reshape([m_ops, g, dim]);
    let mm = m.clone().select(0, idx.clone()).reshape([m_ops, g, 1]); // [M, G, 1]
    let lead = xm.clone().narrow(1, 0, 1); // [M, 1, dim]
    let rows = BoxRows::new(geo, &device, dtype);
    let offsets = rows
        .minimum_image((xm - lead.clone()).reshape([m_ops * g, dim]))
        .reshape([m_ops, g, dim]);
    let mass = mm.clone().sum_dim(1).reshape([m_ops, 1]); // [M, 1]
    let valid = plan.merge_valid.clone(); // [M, 1]
    // padding groups have zero mass: divide by 1 there, the weights are zero anyway
    let safe = mass.clone() + valid.clone().neg().add_scalar(1.0);
    let com = lead.reshape([m_ops, dim])
        + (offsets * mm.clone()).sum_dim(1).reshape([m_ops, dim]) / safe.clone();
    let com = rows.wrap(com);
    let vel = (vm * mm.clone()).sum_dim(1).reshape([m_ops, dim]) / safe.clone();
    let field_means = fields.as_ref().map(|f| {
        let c = f.dims()[1];
        let fm = f.clone().select(0, idx.clone()).reshape([m_ops, g, c]);
        (fm * mm.clone()).sum_dim(1).reshape([m_ops, c]) / safe.clone()
    });
    // every real member's row is cleared, then member 0's row receives the merged particle
    let hit = scatter_add_rows(
        Tensor::<2>::zeros([n + 1, 1], (&device, dtype)),
        idx,
        valid
            .clone()
            .reshape([m_ops, 1, 1])
            .expand([m_ops, g, 1])
            .reshape([m_ops * g, 1]),
    );
    let keep = hit.neg().add_scalar(1.0); // [n + 1, 1]
    let lead_idx = plan.merge_lead.clone();
    let put = |old: Tensor<2>, new: Tensor<2>| {
        scatter_add_rows(old * keep.clone(), lead_idx.clone(), new * valid.clone())
    };
    Nodes {
        positions: drop_sink(put(x, com)),
        velocities: drop_sink(put(v, vel)),
        masses: drop_sink(put(m, mass)),
        live: drop_sink(put(live, Tensor::<2>::ones([m_ops, 1], (&device, dtype)))),
        coarse: drop_sink(put(coarse, Tensor::<2>::ones([m_ops, 1], (&device, dtype)))),
        fields: fields
            .zip(field_means)
            .map(|(f, mean)| drop_sink(put(f, mean))),
    }
}

/// Splits the plan's parents: each becomes `2^dim` fine particles at
/// `x_p + (+-dx_fine/2, ...)`, with a `2^-dim` share of the mass and the parent's velocity,
/// in the parent's slot and free slots.
///
/// # Shapes
/// `nodes` fields `[n, dim]` / `[n, 1]` in, the same out.
pub fn split(nodes: Nodes, plan: &PlanTensors, geo: &PeriodicBox, dx_fine: f64) -> Nodes {
    let [n, dim] = nodes.positions.dims();
    let (device, dtype) = (nodes.positions.device(), nodes.positions.dtype());
    let (s_ops, g) = (plan.splits, plan.group);
    if s_ops == 0 {
        return nodes;
    }
    let Nodes {
        positions: x,
        velocities: v,
        masses: m,
        live,
        coarse,
        fields,
    } = nodes.with_sink();
    let parent = plan.split_parent.clone();
    // daughter k sits at offset (+-1, +-1, ...) dx_fine/2, bit j of k choosing the sign on axis j
    let corners: Vec<f64> = (0..g)
        .flat_map(|k| (0..dim).map(move |j| if (k >> j) & 1 == 1 { 0.5 } else { -0.5 }))
        .map(|s| s * dx_fine)
        .collect();
    let corners = Tensor::<2>::from_data(TensorData::new(corners, [g, dim]), (&device, dtype))
        .reshape([1, g, dim]);
    let xp = x.clone().select(0, parent.clone()).reshape([s_ops, 1, dim]);
    let daughters_x =
        BoxRows::new(geo, &device, dtype).wrap((xp + corners).reshape([s_ops * g, dim]));
    let rep = |t: Tensor<2>, c: usize| {
        t.reshape([s_ops, 1, c])
            .expand([s_ops, g, c])
            .reshape([s_ops * g, c])
    };
    let daughters_v = rep(v.clone().select(0, parent.clone()), dim);
    let daughters_m = rep(m.clone().select(0, parent.clone()).div_scalar(g as f64), 1);
    let daughters_f = fields.as_ref().map(|f| {
        let c = f.dims()[1];
        rep(f.clone().select(0, parent.clone()), c)
    });
    let valid = rep(plan.split_valid.clone(), 1); // [S * G, 1]
    let targets = plan.split_targets.clone();
    let hit = scatter_add_rows(
        Tensor::<2>::zeros([n + 1, 1], (&device, dtype)),
        targets.clone(),
        valid.clone(),
    );
    let keep = hit.neg().add_scalar(1.0);
    let put = |old: Tensor<2>, new: Tensor<2>| {
        scatter_add_rows(old * keep.clone(), targets.clone(), new * valid.clone())
    };
    Nodes {
        positions: drop_sink(put(x, daughters_x)),
        velocities: drop_sink(put(v, daughters_v)),
        masses: drop_sink(put(m, daughters_m)),
        live: drop_sink(put(
            live,
            Tensor::<2>::ones([s_ops * g, 1], (&device, dtype)),
        )),
        coarse: drop_sink(coarse * keep.clone()),
        fields: fields.zip(daughters_f).map(|(f, d)| drop_sink(put(f, d))),
    }
}

/// Merges, then splits: one pass of `plan`.
pub fn apply(nodes: Nodes, plan: &PlanTensors, geo: &PeriodicBox, dx_fine: f64) -> Nodes {
    split(merge(nodes, plan, geo), plan, geo, dx_fine)
}
