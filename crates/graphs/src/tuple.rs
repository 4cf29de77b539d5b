//! The padded graph every learned stage works on (Bohaju et al. 2023, sec. 3.3.2).
//!
//! A [`GraphsTuple`] holds node fields (position and velocity history with time leading,
//! mass, resolution, padding mask, targets, and the slots later stages fill: latent,
//! acceleration mean and covariance, coarse score), edge fields and the edge index
//! (`senders`, `receivers`), all as Burn tensors on one device. Shapes are static: a run
//! fixes a [`Capacity`] in nodes and edges, and everything beyond the real graph is
//! padding. At least one padding node always exists, every padding edge points from and to
//! the first padding node, so gathers and scatter-adds stay in bounds and padding never
//! touches a real node; losses and metrics take [`masked_mean`]s.
//!
//! Building is split in two: [`HostGraph::build`] does the host work (neighbour search,
//! minimum-image velocities, targets, padding) and is `Send`, so a loader thread can make
//! the next batch while the device computes; [`HostGraph::to_device`] uploads it.

use burn::prelude::*;

use crate::error::{GraphsError, Slots};
use crate::geometry::PeriodicBox;
use crate::neighbors::{Radius, SearchMethod, search};

/// Fixed sizes of a padded graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Capacity {
    /// Node slots, real and padding (at least one more than the real nodes).
    pub nodes: usize,
    /// Edge slots.
    pub edges: usize,
}

impl Capacity {
    /// A capacity for `nodes` particles with room for `edges` edges times `headroom`
    /// (e.g. 1.2: 20 % more edges than seen), plus the one padding node.
    pub fn with_headroom(nodes: usize, edges: usize, headroom: f64) -> Self {
        Self {
            nodes: nodes + 1,
            edges: ((edges as f64) * headroom.max(1.0)).ceil() as usize,
        }
    }
}

/// One graph's input on the host: a window of frames of one trajectory.
#[derive(Clone, Copy, Debug)]
pub struct GraphSample<'a> {
    /// Positions `[t, n, dim]`, oldest first; the last frame is the current one.
    pub positions: &'a [f32],
    /// Frames in `positions` (`t >= 2`: at least one velocity).
    pub n_frames: usize,
    /// Particle type `[n]`.
    pub particle_type: &'a [i32],
    /// Mass `[n]` (`None`: every particle has mass 1).
    pub mass: Option<&'a [f32]>,
    /// Coarse particles `[n]` (`None`: all fine).
    pub is_coarse: Option<&'a [bool]>,
    /// The next frame's positions `[n, dim]`, for training (`None` in a rollout).
    pub target: Option<&'a [f32]>,
    /// External force per unit mass at the current positions `[n, dim]`, if the scene has one.
    pub force: Option<&'a [f32]>,
}

/// The smallest speed, relative to the training data's mean, that the speed-dependent
/// training options use (speed scaling, the loss weights by speed): a graph at rest is
/// read at a hundredth of the mean speed, not divided by zero.
pub const SPEED_SCALE_FLOOR: f64 = 0.01;

/// A padded graph on the host: the arrays of a [`GraphsTuple`], flat and row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct HostGraph {
    /// Spatial dimension.
    pub dim: usize,
    /// The capacity the arrays are padded to.
    pub capacity: Capacity,
    /// Real nodes (the first `n_node` slots).
    pub n_node: usize,
    /// Real edges (the first `n_edge` slots).
    pub n_edge: usize,
    /// Graphs in the batch, with their first node index (`[n_graph + 1]`, last = `n_node`).
    pub node_offsets: Vec<usize>,
    /// Frames of position history `t`.
    pub n_frames: usize,
    /// `[t, nodes, dim]`.
    pub position_history: Vec<f32>,
    /// `[t - 1, nodes, dim]`, minimum-image differences of consecutive frames.
    pub velocity_history: Vec<f32>,
    /// `[nodes]`.
    pub particle_type: Vec<i32>,
    /// `[nodes]`, padding 0.
    pub mass: Vec<f32>,
    /// `[nodes]`, 1 for coarse.
    pub is_coarse: Vec<f32>,
    /// `[nodes]`, 1 for real nodes, 0 for padding.
    pub node_mask: Vec<f32>,
    /// `[nodes, dim]` next positions (training).
    pub target_position: Option<Vec<f32>>,
    /// `[nodes, dim]` `x_{t+1} - 2 x_t + x_{t-1}` with the minimum image (training).
    pub target_acceleration: Option<Vec<f32>>,
    /// `[nodes, dim]` external force.
    pub force: Option<Vec<f32>>,
    /// `[nodes]` weight of each node in the training loss (padding 0); `None`: all 1
    /// ([`HostGraph::set_loss_weights`]).
    pub loss_weight: Option<Vec<f32>>,
    /// `[nodes]` the root-mean-square speed of the node's graph in its last velocity frame
    /// (over the graph's particles and axes, frame units; padding 0): the scale a
    /// speed-scaled network reads its inputs in.
    pub speed: Vec<f32>,
    /// `[edges]`.
    pub senders: Vec<i32>,
    /// `[edges]`.
    pub receivers: Vec<i32>,
    /// `[edges]`, 1 for real edges.
    pub edge_mask: Vec<f32>,
}

impl HostGraph {
    /// Builds the padded graph of a batch of samples (a disjoint union: node indices of
    /// sample `k` start at `node_offsets[k]`): edges from a radius search on each sample's
    /// current frame (no self edges), velocities and the target acceleration with the
    /// minimum image of `bx`.
    ///
    /// # Errors
    /// [`GraphsError::Capacity`] when the nodes plus one padding node or the edges exceed
    /// `capacity` (with the numbers); [`GraphsError::Input`] when a sample's arrays disagree
    /// in length; the neighbour-search errors for non-finite positions or a radius too
    /// large for the box.
    pub fn build(
        samples: &[GraphSample<'_>],
        bx: &PeriodicBox,
        radius: f64,
        capacity: Capacity,
    ) -> Result<Self, GraphsError> {
        let dim = bx.dim();
        let (t, node_offsets) = check_samples(samples, dim)?;
        let n_node = node_offsets[samples.len()];
        if n_node + 1 > capacity.nodes {
            return Err(GraphsError::Capacity {
                what: Slots::Nodes,
                needed: n_node + 1,
                capacity: capacity.nodes,
            });
        }
        let (has_target, has_force) = (samples[0].target.is_some(), samples[0].force.is_some());
        let cap = capacity.nodes;
        let mut g = Self {
            dim,
            capacity,
            n_node,
            n_edge: 0,
            node_offsets: node_offsets.clone(),
            n_frames: t,
            position_history: vec![0.0; t * cap * dim],
            velocity_history: vec![0.0; (t - 1) * cap * dim],
            particle_type: vec![0; cap],
            mass: vec![0.0; cap],
            is_coarse: vec![0.0; cap],
            node_mask: vec![0.0; cap],
            target_position: has_target.then(|| vec![0.0; cap * dim]),
            target_acceleration: has_target.then(|| vec![0.0; cap * dim]),
            force: has_force.then(|| vec![0.0; cap * dim]),
            loss_weight: None,
            speed: vec![0.0; cap],
            senders: Vec::new(),
            receivers: Vec::new(),
            edge_mask: Vec::new(),
        };
        for (s, &off) in samples.iter().zip(&node_offsets) {
            g.fill_nodes(s, off, bx);
            g.add_edges(s, off, bx, radius)?;
        }
        g.n_edge = g.senders.len();
        // padding edges: from and to the first padding node
        let pad = n_node as i32;
        g.senders.resize(capacity.edges, pad);
        g.receivers.resize(capacity.edges, pad);
        g.edge_mask = vec![0.0; capacity.edges];
        g.edge_mask[..g.n_edge].fill(1.0);
        Ok(g)
    }

    /// Weights every node of graph `k` of the batch by `per_graph[k]` in the training loss
    /// (padding nodes 0).
    ///
    /// # Errors
    /// [`GraphsError::Input`] unless there is one finite, non-negative weight per graph.
    pub fn set_loss_weights(&mut self, per_graph: &[f32]) -> Result<(), GraphsError> {
        let graphs = self.node_offsets.len() - 1;
        if per_graph.len() != graphs || per_graph.iter().any(|w| !w.is_finite() || *w < 0.0) {
            return Err(GraphsError::Input(format!(
                "loss weights {per_graph:?}: need one finite weight >= 0 per graph ({graphs})"
            )));
        }
        let mut w = vec![0.0; self.capacity.nodes];
        for (k, &x) in per_graph.iter().enumerate() {
            w[self.node_offsets[k]..self.node_offsets[k + 1]].fill(x);
        }
        self.loss_weight = Some(w);
        Ok(())
    }

    /// The node rows of sample `s` from slot `off`: position and velocity history
    /// (minimum image), type, mass, coarse flag, mask, target and force.
    fn fill_nodes(&mut self, s: &GraphSample<'_>, off: usize, bx: &PeriodicBox) {
        let (dim, t, cap) = (self.dim, self.n_frames, self.capacity.nodes);
        let n = s.particle_type.len();
        for f in 0..t {
            let src = &s.positions[f * n * dim..(f + 1) * n * dim];
            let dst = (f * cap + off) * dim;
            self.position_history[dst..dst + n * dim].copy_from_slice(src);
        }
        // velocities v_f = x_{f+1} - x_f (minimum image), f = 0..t-1
        let mut d = vec![0.0f64; dim];
        for f in 0..t - 1 {
            for i in 0..n {
                let p0 = &s.positions[(f * n + i) * dim..(f * n + i + 1) * dim];
                let p1 = &s.positions[((f + 1) * n + i) * dim..((f + 1) * n + i + 1) * dim];
                displacement(bx, p1, p0, &mut d);
                let dst = (f * cap + off + i) * dim;
                for (o, x) in self.velocity_history[dst..dst + dim].iter_mut().zip(&d) {
                    *o = *x as f32;
                }
            }
        }
        self.particle_type[off..off + n].copy_from_slice(s.particle_type);
        match s.mass {
            Some(m) => self.mass[off..off + n].copy_from_slice(m),
            None => self.mass[off..off + n].fill(1.0),
        }
        if let Some(c) = s.is_coarse {
            for (o, &x) in self.is_coarse[off..off + n].iter_mut().zip(c) {
                *o = if x { 1.0 } else { 0.0 };
            }
        }
        self.node_mask[off..off + n].fill(1.0);
        let current = &s.positions[(t - 1) * n * dim..t * n * dim];
        if let (Some(x), Some(tp), Some(ta)) = (
            s.target,
            self.target_position.as_mut(),
            self.target_acceleration.as_mut(),
        ) {
            tp[off * dim..(off + n) * dim].copy_from_slice(x);
            let v_last = &self.velocity_history[((t - 2) * cap + off) * dim..];
            for i in 0..n {
                displacement(
                    bx,
                    &x[i * dim..(i + 1) * dim],
                    &current[i * dim..(i + 1) * dim],
                    &mut d,
                );
                for ax in 0..dim {
                    ta[(off + i) * dim + ax] = (d[ax] - v_last[i * dim + ax] as f64) as f32;
                }
            }
        }
        if let (Some(fs), Some(fd)) = (s.force, self.force.as_mut()) {
            fd[off * dim..(off + n) * dim].copy_from_slice(fs);
        }
        let last =
            &self.velocity_history[((t - 2) * cap + off) * dim..((t - 2) * cap + off + n) * dim];
        let sum: f64 = last.iter().map(|&v| f64::from(v) * f64::from(v)).sum();
        let rms = (sum / (n * dim).max(1) as f64).sqrt() as f32;
        self.speed[off..off + n].fill(rms);
    }

    /// The edges of sample `s` (radius search on its current frame), shifted to its node
    /// slots from `off`.
    fn add_edges(
        &mut self,
        s: &GraphSample<'_>,
        off: usize,
        bx: &PeriodicBox,
        radius: f64,
    ) -> Result<(), GraphsError> {
        let (dim, t) = (self.dim, self.n_frames);
        let n = s.particle_type.len();
        let current: Vec<f64> = s.positions[(t - 1) * n * dim..t * n * dim]
            .iter()
            .map(|&x| x as f64)
            .collect();
        let list = search(
            &current,
            Radius::Uniform(radius),
            bx,
            SearchMethod::CellList,
            false,
        )?;
        let needed = self.senders.len() + list.n_edges();
        if needed > self.capacity.edges {
            return Err(GraphsError::Capacity {
                what: Slots::Edges,
                needed,
                capacity: self.capacity.edges,
            });
        }
        self.senders
            .extend(list.senders.iter().map(|&s| (s as usize + off) as i32));
        self.receivers
            .extend(list.receivers().iter().map(|&r| (r as usize + off) as i32));
        Ok(())
    }

    /// Uploads the arrays to `device`.
    pub fn to_device(&self, device: &Device) -> GraphsTuple {
        let cap = self.capacity.nodes;
        let dim = self.dim;
        let t = self.n_frames;
        let f3 = |v: &[f32], shape: [usize; 3]| {
            Tensor::<3>::from_data(TensorData::new(v.to_vec(), shape), device)
        };
        let f2 =
            |v: &[f32]| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [cap, dim]), device);
        let f1 = |v: &[f32]| Tensor::<1>::from_data(TensorData::new(v.to_vec(), [v.len()]), device);
        let i1 =
            |v: &[i32]| Tensor::<1, Int>::from_data(TensorData::new(v.to_vec(), [v.len()]), device);
        let node_mask = f1(&self.node_mask);
        GraphsTuple {
            dim,
            n_node: self.n_node,
            n_edge: self.n_edge,
            node_offsets: self.node_offsets.clone(),
            position_history: f3(&self.position_history, [t, cap, dim]),
            velocity_history: f3(&self.velocity_history, [t - 1, cap, dim]),
            particle_type: i1(&self.particle_type),
            mass: f1(&self.mass),
            is_coarse: f1(&self.is_coarse),
            is_padding: node_mask.clone().lower_elem(0.5),
            node_mask,
            target_position: self.target_position.as_deref().map(f2),
            target_acceleration: self.target_acceleration.as_deref().map(f2),
            force: self.force.as_deref().map(f2),
            loss_weight: self.loss_weight.as_deref().map(f1),
            speed: f1(&self.speed),
            latent: None,
            acceleration_mean: None,
            acceleration_cov: None,
            coarse_score: None,
            edges: None,
            senders: i1(&self.senders),
            receivers: i1(&self.receivers),
            edge_mask: f1(&self.edge_mask),
        }
    }
}

fn widen(x: &[f32], out: &mut [f64]) {
    for (o, v) in out.iter_mut().zip(x) {
        *o = *v as f64;
    }
}

/// The frame count and node offsets of a batch, after checking every sample against the
/// first (same frames, same optional fields, array lengths that fit).
fn check_samples(
    samples: &[GraphSample<'_>],
    dim: usize,
) -> Result<(usize, Vec<usize>), GraphsError> {
    let Some(first) = samples.first() else {
        return Err(GraphsError::Input(
            "a batch needs at least one sample".into(),
        ));
    };
    let t = first.n_frames;
    if t < 2 {
        return Err(GraphsError::Input(format!(
            "a sample needs at least 2 frames of history, got {t}"
        )));
    }
    let (has_target, has_force) = (first.target.is_some(), first.force.is_some());
    let mut node_offsets = vec![0];
    for (k, s) in samples.iter().enumerate() {
        let n = s.particle_type.len();
        let check = |what: &str, len: usize, want: usize| {
            if len == want {
                Ok(())
            } else {
                Err(GraphsError::Input(format!(
                    "sample {k}: {what} has {len} values, expected {want} \
                     ({n} particles, {t} frames, dim {dim})"
                )))
            }
        };
        if s.n_frames != t {
            return Err(GraphsError::Input(format!(
                "sample {k} has {} frames, sample 0 has {t}",
                s.n_frames
            )));
        }
        if s.target.is_some() != has_target || s.force.is_some() != has_force {
            return Err(GraphsError::Input(format!(
                "sample {k}: every sample of a batch needs the same optional fields"
            )));
        }
        check("positions", s.positions.len(), t * n * dim)?;
        for (what, len, want) in [
            ("mass", s.mass.map(<[f32]>::len), n),
            ("is_coarse", s.is_coarse.map(<[bool]>::len), n),
            ("target", s.target.map(<[f32]>::len), n * dim),
            ("force", s.force.map(<[f32]>::len), n * dim),
        ] {
            if let Some(len) = len {
                check(what, len, want)?;
            }
        }
        node_offsets.push(node_offsets[k] + n);
    }
    Ok((t, node_offsets))
}

/// `to - from` (f32 points) with the minimum image of `bx`, in f64, into `out`.
fn displacement(bx: &PeriodicBox, to: &[f32], from: &[f32], out: &mut [f64]) {
    let (mut a, mut b) = ([0.0f64; 3], [0.0f64; 3]);
    let dim = bx.dim();
    widen(to, &mut a[..dim]);
    widen(from, &mut b[..dim]);
    bx.displacement(&a[..dim], &b[..dim], out);
}

/// A padded graph on a device (Bohaju et al. 2023, sec. 3.3.2). Node tensors have `nodes = capacity`
/// rows; the first `n_node` are real.
#[derive(Clone, Debug)]
pub struct GraphsTuple {
    /// Spatial dimension.
    pub dim: usize,
    /// Real nodes.
    pub n_node: usize,
    /// Real edges.
    pub n_edge: usize,
    /// First node of each graph of the batch, `[n_graph + 1]`.
    pub node_offsets: Vec<usize>,
    /// `[t, nodes, dim]`, oldest first.
    pub position_history: Tensor<3>,
    /// `[t - 1, nodes, dim]`, oldest first.
    pub velocity_history: Tensor<3>,
    /// `[nodes]`.
    pub particle_type: Tensor<1, Int>,
    /// `[nodes]`.
    pub mass: Tensor<1>,
    /// `[nodes]`, 1 for coarse particles.
    pub is_coarse: Tensor<1>,
    /// `[nodes]`, true for padding.
    pub is_padding: Tensor<1, Bool>,
    /// `[nodes]`, 1 for real nodes, 0 for padding (for [`masked_mean`]).
    pub node_mask: Tensor<1>,
    /// `[nodes, dim]`, training target.
    pub target_position: Option<Tensor<2>>,
    /// `[nodes, dim]`, training target (frame units).
    pub target_acceleration: Option<Tensor<2>>,
    /// `[nodes, dim]` external force per unit mass.
    pub force: Option<Tensor<2>>,
    /// `[nodes]` weight of each node in the training loss; `None`: all 1.
    pub loss_weight: Option<Tensor<1>>,
    /// `[nodes]` the root-mean-square speed of the node's graph in its last velocity frame
    /// ([`HostGraph::speed`]).
    pub speed: Tensor<1>,
    /// `[nodes, latent]`, set by an encoder.
    pub latent: Option<Tensor<2>>,
    /// `[nodes, dim]`, set by a decoder.
    pub acceleration_mean: Option<Tensor<2>>,
    /// `[nodes, dim, dim]`, set by a distribution decoder.
    pub acceleration_cov: Option<Tensor<3>>,
    /// `[nodes]`, set by the multi-resolution stage.
    pub coarse_score: Option<Tensor<1>>,
    /// `[edges, f_edge]` edge features or latents.
    pub edges: Option<Tensor<2>>,
    /// `[edges]`.
    pub senders: Tensor<1, Int>,
    /// `[edges]`.
    pub receivers: Tensor<1, Int>,
    /// `[edges]`, 1 for real edges.
    pub edge_mask: Tensor<1>,
}

impl GraphsTuple {
    /// Node capacity (real plus padding).
    pub fn node_capacity(&self) -> usize {
        self.node_mask.dims()[0]
    }

    /// Edge capacity.
    pub fn edge_capacity(&self) -> usize {
        self.edge_mask.dims()[0]
    }

    /// The current positions `[nodes, dim]` (the last frame of the history).
    pub fn current_position(&self) -> Tensor<2> {
        let [t, n, d] = self.position_history.dims();
        self.position_history
            .clone()
            .slice(s![t - 1..t, .., ..])
            .reshape([n, d])
    }

    /// The most recent velocity `[nodes, dim]`.
    pub fn current_velocity(&self) -> Tensor<2> {
        let [t, n, d] = self.velocity_history.dims();
        self.velocity_history
            .clone()
            .slice(s![t - 1..t, .., ..])
            .reshape([n, d])
    }
}

/// Mean of `values [nodes, f]` over the rows where `mask [nodes]` is 1 and over the
/// columns, a scalar `[1]`; padding rows do not count however large they are.
///
/// # Shapes
/// - `values`: `[nodes, f]`, `mask`: `[nodes]` (0 or 1) -> `[1]`.
pub fn masked_mean(values: Tensor<2>, mask: Tensor<1>) -> Tensor<1> {
    let [n, f] = values.dims();
    let m = mask.reshape([n, 1]);
    let count = m.clone().sum() * (f as f64);
    // where(mask) instead of values * mask, so a NaN in a padding row cannot leak.
    let kept = values.mask_fill(m.clone().lower_elem(0.5).expand([n, f]), 0.0);
    kept.sum() / count.clamp_min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_box(periodic: bool) -> PeriodicBox {
        PeriodicBox::new(vec![0.0, 0.0], vec![1.0, 1.0], vec![periodic, periodic])
            .expect("unit box")
    }

    /// Three particles in a periodic unit square, two frames of history and a target.
    fn sample_arrays() -> (Vec<f32>, Vec<i32>, Vec<f32>) {
        // frame 0 and frame 1; particle 0 crosses the periodic face x = 1 -> 0.
        let pos = vec![
            0.98, 0.5, 0.5, 0.5, 0.52, 0.5, // frame 0
            0.01, 0.5, 0.5, 0.51, 0.53, 0.5, // frame 1
        ];
        let types = vec![0, 0, 1];
        let target = vec![0.05, 0.5, 0.5, 0.53, 0.54, 0.5];
        (pos, types, target)
    }

    #[test]
    fn velocities_and_target_use_the_minimum_image() {
        let (pos, types, target) = sample_arrays();
        let s = GraphSample {
            positions: &pos,
            n_frames: 2,
            particle_type: &types,
            mass: None,
            is_coarse: None,
            target: Some(&target),
            force: None,
        };
        let g = HostGraph::build(
            &[s],
            &unit_box(true),
            0.1,
            Capacity {
                nodes: 5,
                edges: 12,
            },
        )
        .expect("build");
        // particle 0 moved +0.03 across the face, not -0.97
        assert!((g.velocity_history[0] - 0.03).abs() < 1e-6);
        // its acceleration: (0.05 - 0.01) - 0.03 = 0.01
        let ta = g.target_acceleration.as_ref().expect("target");
        assert!((ta[0] - 0.01).abs() < 1e-6, "{}", ta[0]);
        // particle 1: v = (0, 0.01), next displacement (0, 0.02): a = (0, 0.01)
        assert!((ta[3] - 0.01).abs() < 1e-6);
        // padding: mask 0, zero mass, edges point at the first padding node (3)
        assert_eq!(g.node_mask, vec![1.0, 1.0, 1.0, 0.0, 0.0]);
        assert_eq!(g.mass[3], 0.0);
        // edges among the real nodes at the current frame: 1-2 (0.02 apart), 0 alone
        // (0 is at x = 0.01, 1 at 0.5): pairs (1,2) and (2,1)
        assert_eq!(g.n_edge, 2);
        let mut pairs: Vec<(i32, i32)> = (0..g.n_edge)
            .map(|e| (g.senders[e], g.receivers[e]))
            .collect();
        pairs.sort();
        assert_eq!(pairs, vec![(1, 2), (2, 1)]);
        assert!(g.senders[2..].iter().all(|&s| s == 3));
        assert!(g.receivers[2..].iter().all(|&r| r == 3));
        assert_eq!(g.edge_mask.iter().sum::<f32>(), 2.0);
    }

    #[test]
    fn a_batch_offsets_the_second_graph() {
        let (pos, types, target) = sample_arrays();
        let s = GraphSample {
            positions: &pos,
            n_frames: 2,
            particle_type: &types,
            mass: None,
            is_coarse: None,
            target: Some(&target),
            force: None,
        };
        let one = HostGraph::build(&[s], &unit_box(true), 0.1, Capacity { nodes: 4, edges: 2 })
            .expect("one");
        let two = HostGraph::build(
            &[s, s],
            &unit_box(true),
            0.1,
            Capacity { nodes: 7, edges: 4 },
        )
        .expect("two");
        assert_eq!(two.node_offsets, vec![0, 3, 6]);
        assert_eq!(two.n_edge, 2 * one.n_edge);
        for e in 0..one.n_edge {
            assert_eq!(two.senders[one.n_edge + e], one.senders[e] + 3);
            assert_eq!(two.receivers[one.n_edge + e], one.receivers[e] + 3);
        }
        // the two copies carry the same velocities
        assert_eq!(two.velocity_history[..6], two.velocity_history[6..12]);
    }

    #[test]
    fn capacity_errors_carry_the_numbers() {
        let (pos, types, _) = sample_arrays();
        let s = GraphSample {
            positions: &pos,
            n_frames: 2,
            particle_type: &types,
            mass: None,
            is_coarse: None,
            target: None,
            force: None,
        };
        let e = HostGraph::build(&[s], &unit_box(true), 0.1, Capacity { nodes: 3, edges: 8 })
            .expect_err("no padding node");
        assert!(e.to_string().contains("4 nodes needed, capacity 3"), "{e}");
        let e = HostGraph::build(&[s], &unit_box(true), 0.1, Capacity { nodes: 4, edges: 1 })
            .expect_err("too few edges");
        assert!(e.to_string().contains("2 edges needed, capacity 1"), "{e}");
        let short = &pos[..10];
        let bad = GraphSample {
            positions: short,
            ..s
        };
        let e = HostGraph::build(
            &[bad],
            &unit_box(true),
            0.1,
            Capacity { nodes: 4, edges: 8 },
        )
        .expect_err("short positions");
        assert!(
            e.to_string()
                .contains("positions has 10 values, expected 12"),
            "{e}"
        );
    }

    #[test]
    fn each_graph_carries_the_rms_speed_of_its_last_frame_across_the_seam() {
        // graph a: velocities (0.1, 0) and (0, -0.2) in the last frame (the first differs);
        // graph b: one particle crossing x = 1 by +0.1, one at rest
        let a = [
            0.2, 0.2, 0.6, 0.6, // frame 0
            0.25, 0.2, 0.6, 0.5, // frame 1
            0.35, 0.2, 0.6, 0.3, // frame 2
        ];
        let b = [
            0.9, 0.5, 0.3, 0.3, //
            0.95, 0.5, 0.3, 0.3, //
            0.05, 0.5, 0.3, 0.3,
        ];
        let types = [0, 0];
        let sample = |positions| GraphSample {
            positions,
            n_frames: 3,
            particle_type: &types,
            mass: None,
            is_coarse: None,
            target: None,
            force: None,
        };
        let cap = Capacity {
            nodes: 6,
            edges: 16,
        };
        let g = HostGraph::build(&[sample(&a[..]), sample(&b[..])], &unit_box(true), 0.1, cap)
            .expect("build");
        let (sa, sb) = ((0.05f64 / 4.0).sqrt(), (0.01f64 / 4.0).sqrt());
        let expect = [sa, sa, sb, sb, 0.0, 0.0];
        for (k, (got, want)) in g.speed.iter().zip(expect).enumerate() {
            assert!(
                (f64::from(*got) - want).abs() < 1e-6,
                "node {k}: {got} against {want}"
            );
        }
        let up: Vec<f32> = g
            .to_device(&Device::flex())
            .speed
            .into_data()
            .try_to_vec()
            .expect("f32");
        assert_eq!(up, g.speed);
    }

    #[test]
    fn loss_weights_cover_each_graph_of_the_batch_and_not_the_padding() {
        let (pos, types, target) = sample_arrays();
        let s = GraphSample {
            positions: &pos,
            n_frames: 2,
            particle_type: &types,
            mass: None,
            is_coarse: None,
            target: Some(&target),
            force: None,
        };
        let cap = Capacity {
            nodes: 8,
            edges: 16,
        };
        let mut g = HostGraph::build(&[s, s], &unit_box(true), 0.1, cap).expect("build");
        assert!(g.loss_weight.is_none());
        assert!(g.to_device(&Device::flex()).loss_weight.is_none());
        g.set_loss_weights(&[2.0, 0.5])
            .expect("two graphs, two weights");
        assert_eq!(
            g.loss_weight.as_deref(),
            Some(&[2.0, 2.0, 2.0, 0.5, 0.5, 0.5, 0.0, 0.0][..])
        );
        let w: Vec<f32> = g
            .to_device(&Device::flex())
            .loss_weight
            .expect("uploaded")
            .into_data()
            .try_to_vec()
            .expect("f32");
        assert_eq!(w, g.loss_weight.clone().expect("set"));
        for bad in [&[1.0][..], &[1.0, -1.0], &[1.0, f32::NAN]] {
            let e = g.set_loss_weights(bad).expect_err("refused").to_string();
            assert!(e.contains("loss weights"), "{e}");
        }
    }

    #[test]
    fn masked_mean_ignores_padding_rows() {
        let device = Device::flex();
        let (pos, types, target) = sample_arrays();
        let s = GraphSample {
            positions: &pos,
            n_frames: 2,
            particle_type: &types,
            mass: None,
            is_coarse: None,
            target: Some(&target),
            force: None,
        };
        let g = HostGraph::build(&[s], &unit_box(true), 0.1, Capacity { nodes: 5, edges: 4 })
            .expect("build")
            .to_device(&device);
        let values = Tensor::<2>::from_data(
            [
                [1.0f32, 2.0],
                [3.0, 4.0],
                [5.0, 6.0],
                [1e30, f32::NAN],
                [7.0, 8.0],
            ],
            &device,
        );
        let m: f32 = masked_mean(values, g.node_mask.clone()).into_scalar();
        assert!((m - 3.5).abs() < 1e-6, "{m}");
        let v: Vec<f32> = g.current_velocity().into_data().try_to_vec().expect("f32");
        assert!((v[0] - 0.03).abs() < 1e-6);
        let p: Vec<f32> = g.current_position().into_data().try_to_vec().expect("f32");
        assert_eq!(&p[..6], &pos[6..]);
        let pad: Vec<bool> = g.is_padding.into_data().try_to_vec().expect("bool");
        assert_eq!(pad, vec![false, false, false, true, true]);
    }
}
