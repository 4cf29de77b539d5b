//! Host-side assignment: which fine particles merge (seed Algorithm 2), which coarse
//! particles split (seed Algorithm 1), and into which node slots, always as the same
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

/// Plans one split/merge pass at time `t`.
pub fn plan(
    region: &Region,
    t: f64,
    nodes: NodeView<'_>,
    params: &AssignParams,
    capacity: &Capacity,
) -> Result<Plan, MultiresError> {
    params.validate()?;
    let geometry = region.geometry();
    let dim = geometry.dim();
    let n = capacity.nodes;
    let shape = |what, expected, got| {
        if expected == got {
            Ok(())
        } else {
            Err(MultiresError::Shape {
                what,
                expected,
                got,
            })
        }
    };
    shape("positions", n * dim, nodes.positions.len())?;
    shape("masses", n, nodes.masses.len())?;
    shape("live", n, nodes.live.len())?;
    shape("coarse", n, nodes.coarse.len())?;
    if n >= u32::MAX as usize {
        return Err(MultiresError::Parameter {
            key: "capacity.nodes",
            value: n.to_string(),
            reason: "must be below 2^32 - 1".into(),
        });
    }
    let group = 1usize << dim;
    let x = |i: usize| &nodes.positions[i * dim..(i + 1) * dim];
    let depth: Vec<f64> = (0..n)
        .map(|i| {
            if nodes.live[i] {
                region.depth(x(i), t)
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

    // --- merges (Algorithm 2) ---
    // The seed groups each candidate with its three nearest fellow candidates. Where
    // particles leave the fine region column by column, the three nearest are the lead's
    // column, and the coarse particles made from such columns sit 4 dx apart in one
    // direction and dx in the other. So each group here is a lattice square (cube) with
    // the lead as a corner, the most compact one available, within the size cap; only a
    // lead without one falls back to its nearest candidates.
    let mut candidates: Vec<usize> = (0..n)
        .filter(|&i| nodes.live[i] && !nodes.coarse[i] && depth[i] < -params.hysteresis)
        .collect();
    // deepest inside the coarse region first; ties by index, so the plan is deterministic
    candidates.sort_by(|&a, &b| depth[a].total_cmp(&depth[b]).then(a.cmp(&b)));
    let mut merge_members = Vec::with_capacity(capacity.merges * group);
    let mut merge_valid = Vec::with_capacity(capacity.merges);
    let mut freed = Vec::new();
    if !candidates.is_empty() {
        let cand_pos: Vec<f64> = candidates.iter().flat_map(|&i| x(i).to_vec()).collect();
        // members lie within 2 R of the lead when all lie within R of the centre of mass
        let near = search(
            &cand_pos,
            Radius::Uniform(2.0 * params.max_group_radius),
            geometry,
            SearchMethod::CellList,
            false,
        )?;
        let mut used = vec![false; candidates.len()];
        let mut scratch = Grouping::new(dim);
        for c in 0..candidates.len() {
            if used[c] {
                continue;
            }
            let lead = candidates[c];
            let mut others: Vec<(f64, usize)> = near
                .senders_of(c)
                .iter()
                .map(|&s| s as usize)
                .filter(|&s| !used[s])
                .map(|s| (geometry.distance_squared(x(lead), x(candidates[s])), s))
                .collect();
            if others.len() < group - 1 {
                report.ungrouped += 1;
                continue;
            }
            others.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let pool: Vec<usize> = others.iter().map(|&(_, s)| candidates[s]).collect();
            let Some((members, com)) = scratch.most_compact(lead, &pool, &nodes, geometry, params)
            else {
                report.ungrouped += 1;
                continue;
            };
            if region.depth(&com, t) >= -params.hysteresis {
                report.ungrouped += 1;
                continue;
            }
            used[c] = true;
            for &k in &members {
                used[others[k].1] = true;
            }
            if merge_valid.len() < capacity.merges {
                merge_members.push(lead as u32);
                for &k in &members {
                    merge_members.push(pool[k] as u32);
                    freed.push(pool[k]);
                }
                merge_valid.push(true);
            } else {
                report.merge_overflow += 1;
            }
        }
    }
    report.merges = merge_valid.len();
    report.merge_padding = capacity.merges - report.merges;
    while merge_valid.len() < capacity.merges {
        merge_members.extend(std::iter::repeat_n(n as u32, group));
        merge_valid.push(false);
    }

    // --- splits (Algorithm 1) ---
    let mut free: Vec<usize> = (0..n).filter(|&i| !nodes.live[i]).collect();
    free.extend_from_slice(&freed);
    free.sort_unstable();
    let mut parents: Vec<usize> = (0..n)
        .filter(|&i| nodes.live[i] && nodes.coarse[i] && depth[i] > params.hysteresis)
        .collect();
    parents.sort_by(|&a, &b| depth[b].total_cmp(&depth[a]).then(a.cmp(&b)));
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
    let mut split_parent = Vec::with_capacity(capacity.splits);
    let mut split_targets = Vec::with_capacity(capacity.splits * group);
    let mut split_valid = Vec::with_capacity(capacity.splits);
    let mut next_free = free.into_iter();
    for &p in &parents[..done] {
        split_parent.push(p as u32);
        split_targets.push(p as u32);
        for _ in 1..group {
            let slot = next_free.next().expect("room was counted");
            split_targets.push(slot as u32);
        }
        split_valid.push(true);
    }
    report.splits = done;
    report.split_padding = capacity.splits - done;
    while split_valid.len() < capacity.splits {
        split_parent.push(n as u32);
        split_targets.extend(std::iter::repeat_n(n as u32, group));
        split_valid.push(false);
    }
    report.live_after = live_before - report.merges * (group - 1) + report.splits * (group - 1);
    Ok(Plan {
        dim,
        group,
        nodes: n,
        merge_members,
        merge_valid,
        split_parent,
        split_targets,
        split_valid,
        report,
    })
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
    /// centre of mass (the seed's rule, for leftovers). Returns the members and the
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
        let tolerance2 = 0.25 * params.dx_fine * params.dx_fine;
        let cap2 = params.max_group_radius * params.max_group_radius;
        let m_lead = nodes.masses[lead];
        let offsets = &self.offsets;
        // centre of mass of lead + members (offset from the lead), mass-weighted second
        // moment about it, and the largest squared distance from it
        let spread = |members: &[usize]| -> (f64, f64, [f64; 3]) {
            let mut m = m_lead;
            let mut c = [0.0; 3];
            for &p in members {
                let mp = nodes.masses[pool[p]];
                m += mp;
                for (a, ca) in c.iter_mut().enumerate().take(dim) {
                    *ca += mp * offsets[p * dim + a];
                }
            }
            c.iter_mut().for_each(|v| *v /= m);
            let lead_r2: f64 = c[..dim].iter().map(|v| v * v).sum();
            let (mut moment, mut worst) = (m_lead * lead_r2, lead_r2);
            for &p in members {
                let o = &offsets[p * dim..(p + 1) * dim];
                let d2: f64 = (0..dim).map(|a| (o[a] - c[a]).powi(2)).sum();
                moment += nodes.masses[pool[p]] * d2;
                worst = worst.max(d2);
            }
            (moment, worst, c)
        };
        let mut best: Option<(f64, Vec<usize>, [f64; 3])> = None;
        let mut members = Vec::with_capacity(corners - 1);
        for orientation in 0..corners {
            members.clear();
            self.taken.clear();
            self.taken.resize(pool.len(), false);
            for corner in 1..corners {
                let mut target = [0.0; 3];
                for (a, t) in target.iter_mut().enumerate().take(dim) {
                    if (corner >> a) & 1 == 1 {
                        let sign = if (orientation >> a) & 1 == 1 {
                            -1.0
                        } else {
                            1.0
                        };
                        *t = sign * params.dx_fine;
                    }
                }
                let nearest = (0..pool.len())
                    .filter(|&p| !self.taken[p])
                    .map(|p| {
                        let o = &self.offsets[p * dim..(p + 1) * dim];
                        let d2: f64 = (0..dim).map(|a| (o[a] - target[a]).powi(2)).sum();
                        (d2, p)
                    })
                    .filter(|&(d2, _)| d2 <= tolerance2)
                    .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                match nearest {
                    Some((_, p)) => {
                        self.taken[p] = true;
                        members.push(p);
                    }
                    None => break,
                }
            }
            if members.len() != corners - 1 {
                continue;
            }
            let (moment, worst, c) = spread(&members);
            if worst <= cap2 && best.as_ref().is_none_or(|b| moment < b.0) {
                best = Some((moment, members.clone(), c));
            }
        }
        if best.is_none() && pool.len() >= corners - 1 {
            // no lattice cube (leftovers of sheared rows): the seed's nearest candidates,
            // within twice the size cap
            let members: Vec<usize> = (0..corners - 1).collect();
            let (_, worst, c) = spread(&members);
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
}
