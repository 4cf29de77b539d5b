//! Host-side assignment: which fine particles merge (Bohaju et al. 2023, Algorithm 2), which coarse
//! particles split (Bohaju et al. 2023, Algorithm 1), and into which node slots, always as the same
//! number of merge and split slots: unused slots are padding operations that point at a
//! sink row and change nothing.

use mrflow_graphs::{Radius, SearchMethod, search};

use crate::MultiresError;
use crate::region::Region;

/// Fixed sizes of the node arrays and of the operation lists.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Capacity {
    /// Node slots (live particles plus padding).
    pub nodes: usize,
    /// Merge slots per pass.
    pub merges: usize,
    /// Split slots per pass.
    pub splits: usize,
}

/// How particles are grouped and placed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AssignParams {
    /// Fine spacing: daughters sit at `+-dx_fine/2` per axis around their parent.
    pub dx_fine: f64,
    /// Hysteresis band: a coarse particle splits once it is deeper than this inside the
    /// fine region, fine particles merge once they (and their centre of mass) are deeper
    /// than this inside the coarse region. At least `dx_fine / sqrt(2)` keeps a daughter
    /// from being a merge candidate at once (`validate` checks).
    pub hysteresis: f64,
    /// Cap on a merge group's size: every member lies within this distance of the
    /// group's centre of mass. A square of four fine particles has `dx_fine / sqrt(2)`;
    /// a column of four, `1.5 dx_fine`.
    pub max_group_radius: f64,
}

impl AssignParams {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), MultiresError> {
        let bad = |key: &'static str, v: f64, reason: &str| MultiresError::Parameter {
            key,
            value: v.to_string(),
            reason: reason.into(),
        };
        if !(self.dx_fine.is_finite() && self.dx_fine > 0.0) {
            return Err(bad("dx_fine", self.dx_fine, "must be finite and > 0"));
        }
        if !(self.hysteresis.is_finite()
            && self.hysteresis >= self.dx_fine / std::f64::consts::SQRT_2)
        {
            return Err(bad(
                "hysteresis",
                self.hysteresis,
                &format!(
                    "must be at least dx_fine / sqrt(2) = {:.4} so daughters of a split do not merge at once",
                    self.dx_fine / std::f64::consts::SQRT_2
                ),
            ));
        }
        if !(self.max_group_radius.is_finite()
            && self.max_group_radius >= self.dx_fine * 0.75f64.sqrt())
        {
            return Err(bad(
                "max_group_radius",
                self.max_group_radius,
                "must be finite and at least dx_fine sqrt(3)/2 (a cube of eight fine particles)",
            ));
        }
        Ok(())
    }
}

/// What a pass did and could not do.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PlanReport {
    /// Live particles before the pass.
    pub live_before: usize,
    /// Live particles after it.
    pub live_after: usize,
    /// Real merges emitted.
    pub merges: usize,
    /// Real splits emitted.
    pub splits: usize,
    /// Merge slots filled with padding (underflow of real work).
    pub merge_padding: usize,
    /// Split slots filled with padding.
    pub split_padding: usize,
    /// Merge groups found beyond the merge slots (overflow: left for a later pass).
    pub merge_overflow: usize,
    /// Coarse particles in the fine region beyond the split slots (left for later).
    pub split_overflow: usize,
    /// Splits that fitted the split slots but not the free node slots.
    pub split_no_room: usize,
    /// Node slots the skipped splits would need beyond the capacity.
    pub node_shortfall: usize,
    /// Merge candidates left ungrouped for now (no group within the size cap, or the
    /// group's centre of mass not inside the coarse region).
    pub ungrouped: usize,
}

/// Merges and splits of one pass, as fixed-size index lists.
///
/// Slot indices refer to node rows `0..capacity.nodes`; padding entries are
/// `capacity.nodes`, the sink row that `apply` appends and drops.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// Spatial dimension.
    pub dim: usize,
    /// Group size `2^dim` (four in 2D, eight in 3D).
    pub group: usize,
    /// Node capacity (= the sink row's index).
    pub nodes: usize,
    /// `[merges * group]`: the members of each merge; member 0's slot receives the
    /// merged particle, the others become free.
    pub merge_members: Vec<u32>,
    /// `[merges]`: 1 for a real merge, 0 for padding.
    pub merge_valid: Vec<bool>,
    /// `[splits]`: the parent of each split.
    pub split_parent: Vec<u32>,
    /// `[splits * group]`: the slots of the daughters; daughter 0 takes the parent's slot.
    pub split_targets: Vec<u32>,
    /// `[splits]`: 1 for a real split, 0 for padding.
    pub split_valid: Vec<bool>,
    /// What the pass did.
    pub report: PlanReport,
}

impl Plan {
    /// An error with the numbers when real splits were skipped for lack of node slots.
    pub fn check_capacity(&self) -> Result<(), MultiresError> {
        let r = &self.report;
        if r.node_shortfall == 0 {
            return Ok(());
        }
        let wanted = r.splits + r.split_no_room;
        let needed = r.live_before - r.merges * (self.group - 1) + wanted * (self.group - 1);
        Err(MultiresError::Capacity {
            capacity: self.nodes,
            live: r.live_before,
            wanted,
            needed,
            short: r.node_shortfall,
        })
    }
}

/// The particle state the assignment reads (host copies).
#[derive(Clone, Copy, Debug)]
pub struct NodeView<'a> {
    /// `[nodes * dim]` positions.
    pub positions: &'a [f64],
    /// `[nodes]` masses (used for the merge group's centre of mass).
    pub masses: &'a [f64],
    /// `[nodes]` live (true) or padding (false).
    pub live: &'a [bool],
    /// `[nodes]` coarse (true) or fine (false); ignored for padding.
    pub coarse: &'a [bool],
}

/// Plans one split/merge pass at time `t`: merges first (their freed slots take split
/// daughters), then splits, each padded to its fixed number of slots.
///
/// # Errors
/// Invalid parameters, node arrays that do not have `capacity.nodes` entries, or a
/// neighbour-search failure.
pub fn plan(
    region: &Region,
    t: f64,
    nodes: NodeView<'_>,
    params: &AssignParams,
    capacity: &Capacity,
) -> Result<Plan, MultiresError> {
    params.validate()?;
    let dim = region.geometry().dim();
    check_inputs(&nodes, capacity, dim)?;
    let n = capacity.nodes;
    let group = 1usize << dim;
    let depth: Vec<f64> = (0..n)
        .map(|i| {
            if nodes.live[i] {
                region.depth(&nodes.positions[i * dim..(i + 1) * dim], t)
            } else {
                f64::NAN
            }
        })
        .collect();
    let live_before = nodes.live.iter().filter(|&&l| l).count();
    let mut report = PlanReport {
        live_before,
        ..Default::default()
    };
    let pass = Pass {
        region,
        t,
        nodes: &nodes,
        params,
        capacity,
        depth: &depth,
        group,
    };
    let merges = pass.merges(&mut report)?;
    let splits = pass.splits(&merges.freed, &mut report);
    report.live_after = live_before - report.merges * (group - 1) + report.splits * (group - 1);
    Ok(Plan {
        dim,
        group,
        nodes: n,
        merge_members: merges.members,
        merge_valid: merges.valid,
        split_parent: splits.parent,
        split_targets: splits.targets,
        split_valid: splits.valid,
        report,
    })
}

/// Node arrays of `capacity.nodes` entries, and a capacity that fits `u32` slot indices.
fn check_inputs(
    nodes: &NodeView<'_>,
    capacity: &Capacity,
    dim: usize,
) -> Result<(), MultiresError> {
    let n = capacity.nodes;
    for (what, expected, got) in [
        ("positions", n * dim, nodes.positions.len()),
        ("masses", n, nodes.masses.len()),
        ("live", n, nodes.live.len()),
        ("coarse", n, nodes.coarse.len()),
    ] {
        if expected != got {
            return Err(MultiresError::Shape {
                what,
                expected,
                got,
            });
        }
    }
    if n >= u32::MAX as usize {
        return Err(MultiresError::Parameter {
            key: "capacity.nodes",
            value: n.to_string(),
            reason: "must be below 2^32 - 1".into(),
        });
    }
    Ok(())
}

/// What one pass plans from.
struct Pass<'a> {
    region: &'a Region,
    t: f64,
    nodes: &'a NodeView<'a>,
    params: &'a AssignParams,
    capacity: &'a Capacity,
    /// Signed depth of each live node inside the fine region (NaN for padding).
    depth: &'a [f64],
    /// Particles per merge group and daughters per split, `2^dim`.
    group: usize,
}

/// The merge slots of a plan, and the node slots the merges free.
struct Merges {
    members: Vec<u32>,
    valid: Vec<bool>,
    freed: Vec<usize>,
}

/// The merge candidates of a pass: node ids (deepest first), their neighbours within
/// twice the group radius, which are taken, and scratch space.
struct Candidates {
    ids: Vec<usize>,
    near: mrflow_graphs::NeighborList,
    used: Vec<bool>,
    scratch: Grouping,
}

/// The split slots of a plan.
struct Splits {
    parent: Vec<u32>,
    targets: Vec<u32>,
    valid: Vec<bool>,
}

impl Pass<'_> {
    fn x(&self, i: usize) -> &[f64] {
        let dim = self.region.geometry().dim();
        &self.nodes.positions[i * dim..(i + 1) * dim]
    }

    /// Merges (Bohaju et al. 2023, Algorithm 2). The report groups each candidate with its
    /// three nearest fellow candidates. Where particles leave the fine region column by
    /// column, the three nearest are the lead's column, and the coarse particles made from
    /// such columns sit 4 dx apart in one direction and dx in the other. So each group
    /// here is a lattice square (cube) with the lead as a corner, the most compact one
    /// available, within the size cap; only a lead without one falls back to its nearest
    /// candidates.
    fn merges(&self, report: &mut PlanReport) -> Result<Merges, MultiresError> {
        let (nodes, params, capacity, group) = (self.nodes, self.params, self.capacity, self.group);
        let geometry = self.region.geometry();
        let n = capacity.nodes;
        let mut candidates: Vec<usize> = (0..n)
            .filter(|&i| nodes.live[i] && !nodes.coarse[i] && self.depth[i] < -params.hysteresis)
            .collect();
        // deepest inside the coarse region first; ties by index, so the plan is deterministic
        candidates.sort_by(|&a, &b| self.depth[a].total_cmp(&self.depth[b]).then(a.cmp(&b)));
        let mut out = Merges {
            members: Vec::with_capacity(capacity.merges * group),
            valid: Vec::with_capacity(capacity.merges),
            freed: Vec::new(),
        };
        if !candidates.is_empty() {
            let cand_pos: Vec<f64> = candidates
                .iter()
                .flat_map(|&i| self.x(i).to_vec())
                .collect();
            // members lie within 2 R of the lead when all lie within R of the centre of mass
            let near = search(
                &cand_pos,
                Radius::Uniform(2.0 * params.max_group_radius),
                geometry,
                SearchMethod::CellList,
                false,
            )?;
            let mut cands = Candidates {
                used: vec![false; candidates.len()],
                ids: candidates,
                near,
                scratch: Grouping::new(geometry.dim()),
            };
            for c in 0..cands.ids.len() {
                if !cands.used[c] {
                    self.group_lead(c, &mut cands, &mut out, report);
                }
            }
        }
        report.merges = out.valid.len();
        report.merge_padding = capacity.merges - report.merges;
        while out.valid.len() < capacity.merges {
            out.members.extend(std::iter::repeat_n(n as u32, group));
            out.valid.push(false);
        }
        Ok(out)
    }

    /// Finds the group of candidate `c` (a lead not yet used) and records it as a merge, or
    /// counts it as ungrouped or as overflow.
    fn group_lead(
        &self,
        c: usize,
        cands: &mut Candidates,
        out: &mut Merges,
        report: &mut PlanReport,
    ) {
        let geometry = self.region.geometry();
        let Candidates {
            ids: candidates,
            near,
            used,
            scratch,
        } = cands;
        let lead = candidates[c];
        let mut others: Vec<(f64, usize)> = near
            .senders_of(c)
            .iter()
            .map(|&s| s as usize)
            .filter(|&s| !used[s])
            .map(|s| {
                (
                    geometry.distance_squared(self.x(lead), self.x(candidates[s])),
                    s,
                )
            })
            .collect();
        if others.len() < self.group - 1 {
            report.ungrouped += 1;
            return;
        }
        others.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let pool: Vec<usize> = others.iter().map(|&(_, s)| candidates[s]).collect();
        let Some((members, com)) =
            scratch.most_compact(lead, &pool, self.nodes, geometry, self.params)
        else {
            report.ungrouped += 1;
            return;
        };
        if self.region.depth(&com, self.t) >= -self.params.hysteresis {
            report.ungrouped += 1;
            return;
        }
        used[c] = true;
        for &k in &members {
            used[others[k].1] = true;
        }
        if out.valid.len() < self.capacity.merges {
            out.members.push(lead as u32);
            for &k in &members {
                out.members.push(pool[k] as u32);
                out.freed.push(pool[k]);
            }
            out.valid.push(true);
        } else {
            report.merge_overflow += 1;
        }
    }

    /// Splits (Bohaju et al. 2023, Algorithm 1): the coarse particles deepest in the fine
    /// region first, their daughters in empty slots and those `freed` by this pass's
    /// merges, lowest slot first.
    fn splits(&self, freed: &[usize], report: &mut PlanReport) -> Splits {
        let (nodes, capacity, group) = (self.nodes, self.capacity, self.group);
        let n = capacity.nodes;
        let mut free: Vec<usize> = (0..n).filter(|&i| !nodes.live[i]).collect();
        free.extend_from_slice(freed);
        free.sort_unstable();
        let mut parents: Vec<usize> = (0..n)
            .filter(|&i| nodes.live[i] && nodes.coarse[i] && self.depth[i] > self.params.hysteresis)
            .collect();
        parents.sort_by(|&a, &b| self.depth[b].total_cmp(&self.depth[a]).then(a.cmp(&b)));
        let fit = parents.len().min(capacity.splits);
        report.split_overflow = parents.len() - fit;
        let room = free.len() / (group - 1);
        let done = fit.min(room);
        report.split_no_room = fit - done;
        let leftover = free.len() - done * (group - 1);
        report.node_shortfall = if report.split_no_room > 0 {
            report.split_no_room * (group - 1) - leftover
        } else {
            0
        };
        let mut out = Splits {
            parent: Vec::with_capacity(capacity.splits),
            targets: Vec::with_capacity(capacity.splits * group),
            valid: Vec::with_capacity(capacity.splits),
        };
        // `done` parents take `group - 1` free slots each, and `room` counted them
        for (&p, slots) in parents[..done].iter().zip(free.chunks_exact(group - 1)) {
            out.parent.push(p as u32);
            out.targets.push(p as u32);
            out.targets.extend(slots.iter().map(|&s| s as u32));
            out.valid.push(true);
        }
        report.splits = done;
        report.split_padding = capacity.splits - done;
        while out.valid.len() < capacity.splits {
            out.parent.push(n as u32);
            out.targets.extend(std::iter::repeat_n(n as u32, group));
            out.valid.push(false);
        }
        out
    }
}

/// Scratch space for choosing merge groups.
struct Grouping {
    dim: usize,
    offsets: Vec<f64>,
    taken: Vec<bool>,
}

impl Grouping {
    fn new(dim: usize) -> Self {
        Self {
            dim,
            offsets: Vec::new(),
            taken: Vec::new(),
        }
    }

    /// The most compact group of `2^dim` made of `lead` and members of `pool` (indices
    /// into it): for each of the `2^dim` lattice cubes that have the lead as a corner, the
    /// candidate nearest to each other corner (within `dx_fine / 2` of it), kept if every
    /// member lies within `max_group_radius` of the group's centre of mass; of those, the
    /// one with the smallest mass-weighted second moment. Without any, the `2^dim - 1`
    /// nearest (`pool` is sorted by distance) if they lie within twice the cap of their
    /// centre of mass (the rule of Bohaju et al. 2023, for leftovers). Returns the members and the
    /// centre (wrapped into the box). Offsets are minimum-image offsets from the lead, so
    /// groups across a periodic face are found too.
    fn most_compact(
        &mut self,
        lead: usize,
        pool: &[usize],
        nodes: &NodeView<'_>,
        geometry: &mrflow_graphs::PeriodicBox,
        params: &AssignParams,
    ) -> Option<(Vec<usize>, Vec<f64>)> {
        let dim = self.dim;
        let corners = 1usize << dim;
        let x = |i: usize| &nodes.positions[i * dim..(i + 1) * dim];
        self.offsets.clear();
        self.offsets.resize(pool.len() * dim, 0.0);
        for (p, &j) in pool.iter().enumerate() {
            geometry.displacement(x(j), x(lead), &mut self.offsets[p * dim..(p + 1) * dim]);
        }
        let cap2 = params.max_group_radius * params.max_group_radius;
        let masses: Vec<f64> = pool.iter().map(|&j| nodes.masses[j]).collect();
        let m_lead = nodes.masses[lead];
        let mut best: Option<(f64, Vec<usize>, [f64; 3])> = None;
        let mut members = Vec::with_capacity(corners - 1);
        for orientation in 0..corners {
            if !self.cube(orientation, params.dx_fine, &mut members) {
                continue;
            }
            let (moment, worst, c) = self.spread(&members, &masses, m_lead);
            if worst <= cap2 && best.as_ref().is_none_or(|b| moment < b.0) {
                best = Some((moment, members.clone(), c));
            }
        }
        if best.is_none() && pool.len() >= corners - 1 {
            // no lattice cube (leftovers of sheared rows): the report's nearest candidates,
            // within twice the size cap
            let members: Vec<usize> = (0..corners - 1).collect();
            let (_, worst, c) = self.spread(&members, &masses, m_lead);
            if worst <= 4.0 * cap2 {
                best = Some((0.0, members, c));
            }
        }
        best.map(|(_, members, c)| {
            let mut com = x(lead).to_vec();
            for (a, v) in com.iter_mut().enumerate() {
                *v += c[a];
            }
            geometry.wrap(&mut com);
            (members, com)
        })
    }

    /// The members (indices into the pool whose offsets from the lead are in
    /// `self.offsets`) of the lattice cube of spacing `dx` with the lead as the corner
    /// `orientation` (bit `a` set: the cube extends along `-a`): for each other corner, the
    /// nearest untaken candidate within `dx / 2` of it. False when a corner has none.
    fn cube(&mut self, orientation: usize, dx: f64, members: &mut Vec<usize>) -> bool {
        let dim = self.dim;
        let corners = 1usize << dim;
        let n = self.offsets.len() / dim;
        let tolerance2 = 0.25 * dx * dx;
        members.clear();
        self.taken.clear();
        self.taken.resize(n, false);
        for corner in 1..corners {
            let mut target = [0.0; 3];
            for (a, t) in target.iter_mut().enumerate().take(dim) {
                if (corner >> a) & 1 == 1 {
                    let sign = if (orientation >> a) & 1 == 1 {
                        -1.0
                    } else {
                        1.0
                    };
                    *t = sign * dx;
                }
            }
            let nearest = (0..n)
                .filter(|&p| !self.taken[p])
                .map(|p| {
                    let o = &self.offsets[p * dim..(p + 1) * dim];
                    let d2: f64 = (0..dim).map(|a| (o[a] - target[a]).powi(2)).sum();
                    (d2, p)
                })
                .filter(|&(d2, _)| d2 <= tolerance2)
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let Some((_, p)) = nearest else {
                return false;
            };
            self.taken[p] = true;
            members.push(p);
        }
        true
    }

    /// Of the lead (mass `m_lead`, at the origin) and `members` (pool indices, masses
    /// `masses`): the mass-weighted second moment about their centre of mass, the largest
    /// squared distance from it, and the centre of mass (offset from the lead).
    fn spread(&self, members: &[usize], masses: &[f64], m_lead: f64) -> (f64, f64, [f64; 3]) {
        let dim = self.dim;
        let offsets = &self.offsets;
        let mut m = m_lead;
        let mut c = [0.0; 3];
        for &p in members {
            m += masses[p];
            for (a, ca) in c.iter_mut().enumerate().take(dim) {
                *ca += masses[p] * offsets[p * dim + a];
            }
        }
        c.iter_mut().for_each(|v| *v /= m);
        let lead_r2: f64 = c[..dim].iter().map(|v| v * v).sum();
        let (mut moment, mut worst) = (m_lead * lead_r2, lead_r2);
        for &p in members {
            let o = &offsets[p * dim..(p + 1) * dim];
            let d2: f64 = (0..dim).map(|a| (o[a] - c[a]).powi(2)).sum();
            moment += masses[p] * d2;
            worst = worst.max(d2);
        }
        (moment, worst, c)
    }
}
