//! Input features of the graph network simulator, only those a scene needs
//! (Sanchez-Gonzalez et al. 2020, sec. 3; LagrangeBench's GNS featurizer).
//!
//! Nodes: the normalised velocity history (always); optionally the latest accelerations of
//! that history, `v_k - v_(k-1)` normalised by the acceleration statistics (the per-frame
//! change a flow that spins up or brakes is made of, which the velocity history shows only
//! as a small fraction of its normalised values); a one-hot particle type when the
//! dataset has more than one type; a one-hot resolution when the scene is multi-resolution;
//! the external force when the scene has one; `ln s`, the graph's speed scale, when the
//! inputs are read in units of the graph's speed; the clipped distances to the box's faces
//! along open (non-periodic) axes only, i.e. only when the scene has walls; and for each
//! solid body inside the fluid (a disc, sphere or block wall: [`SolidBody`](mrflow_graphs::SolidBody), the geometry the
//! solver's walls are made of) the signed distance `d` to its surface (nearest periodic
//! image, negative inside) as `clip(d / R, -1, 1)` and the surface's outward normal at its
//! nearest point weighted by `1 - |clip(d / R, -1, 1)|`: one at the surface, zero from `R`
//! away, so that, like the faces', these features say nothing about a particle more than
//! `R` from the body and are continuous in its position. Edges: the
//! minimum-image displacement `(x_s - x_r) / R` and its norm. Velocities and displacements
//! are differences, so the features are invariant under translation; those built from
//! distances are invariant under rotation as well.

use burn::prelude::*;
use serde::{Deserialize, Serialize};

use mrflow_graphs::{BoxRows, GraphsTuple, SPEED_SCALE_FLOOR, SolidBody};

/// Which features to build, decided from the dataset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Features {
    /// Spatial dimension.
    pub dim: usize,
    /// Velocities in the history (input frames - 1; LagrangeBench: 5).
    pub n_velocities: usize,
    /// The latest accelerations of the velocity history as node features, each
    /// `v_k - v_(k-1)` normalised like the target acceleration (at most `n_velocities - 1`;
    /// default 0, LagrangeBench's features).
    #[serde(default)]
    pub n_accelerations: usize,
    /// Particle types; a one-hot type feature is added when more than one.
    pub n_particle_types: usize,
    /// Multi-resolution: a one-hot fine/coarse feature.
    pub resolution: bool,
    /// The scene has an external force: it is a node feature.
    pub external_force: bool,
    /// `[lo, hi]` per axis.
    pub bounds: Vec<[f64; 2]>,
    /// Periodic axes; the others are walls and get distance features.
    pub periodic: Vec<bool>,
    /// Solid bodies inside the fluid; each gives `dim + 1` node features (see the module
    /// documentation). Default: none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub bodies: Vec<SolidBody>,
    /// Connectivity radius `R` (length units).
    pub radius: f64,
    /// Speed scaling: the training data's mean frame speed `c` (frame units,
    /// root-mean-square over particles and axes). Each graph is read in units of its own
    /// speed `s = max(speed / c, SPEED_SCALE_FLOOR)` (its [`GraphsTuple::speed`]): the
    /// velocity history and accelerations divided by `s`, `ln s` one more node feature,
    /// the target acceleration divided by `s` ([`Features::target`]) and the prediction
    /// multiplied by it ([`Features::acceleration`]). `None` (the default): off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_reference: Option<f64>,
}

impl Features {
    fn open_axes(&self) -> Vec<usize> {
        (0..self.dim).filter(|&a| !self.periodic[a]).collect()
    }

    /// Width of the node features.
    pub fn node_width(&self) -> usize {
        let mut w = (self.n_velocities + self.n_accelerations) * self.dim;
        if self.n_particle_types > 1 {
            w += self.n_particle_types;
        }
        if self.resolution {
            w += 2;
        }
        if self.external_force {
            w += self.dim;
        }
        if self.speed_reference.is_some() {
            w += 1;
        }
        w + 2 * self.open_axes().len() + self.bodies.len() * (self.dim + 1)
    }

    /// The box as tensor rows on `device` (for the minimum image).
    fn box_rows(&self, device: &Device, dtype: burn::tensor::DType) -> BoxRows {
        let lo: Vec<f64> = self.bounds.iter().map(|b| b[0]).collect();
        let lengths: Vec<f64> = self.bounds.iter().map(|b| b[1] - b[0]).collect();
        BoxRows::from_parts(&lo, &lengths, &self.periodic, device, dtype)
    }

    /// Width of the edge features: displacement and distance.
    pub fn edge_width(&self) -> usize {
        self.dim + 1
    }
}

/// Per-axis affine normalisation of velocities and accelerations (frame units), with the
/// standard deviations combined with the training noise as LagrangeBench does
/// (`std = sqrt(std_data^2 + noise^2)`), so noisy inputs stay of order one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normaliser {
    /// Velocity mean per axis.
    pub velocity_mean: Vec<f64>,
    /// Velocity standard deviation per axis (noise included).
    pub velocity_std: Vec<f64>,
    /// Acceleration mean per axis.
    pub acceleration_mean: Vec<f64>,
    /// Acceleration standard deviation per axis (noise included).
    pub acceleration_std: Vec<f64>,
}

impl Normaliser {
    /// From dataset statistics and the noise standard deviation.
    pub fn new(velocity: (&[f64], &[f64]), acceleration: (&[f64], &[f64]), noise_std: f64) -> Self {
        let combine = |s: &[f64]| -> Vec<f64> {
            s.iter()
                .map(|x| {
                    (x * x + noise_std * noise_std)
                        .sqrt()
                        .max(f64::MIN_POSITIVE)
                })
                .collect()
        };
        Self {
            velocity_mean: velocity.0.to_vec(),
            velocity_std: combine(velocity.1),
            acceleration_mean: acceleration.0.to_vec(),
            acceleration_std: combine(acceleration.1),
        }
    }

    fn row(v: &[f64], device: &Device) -> Tensor<2> {
        let data: Vec<f32> = v.iter().map(|&x| x as f32).collect();
        Tensor::from_data(TensorData::new(data, [1, v.len()]), device)
    }

    /// Normalised acceleration `(a - mean) / std`.
    ///
    /// # Shapes
    /// `[n, dim] -> [n, dim]`.
    pub fn normalise_acceleration(&self, a: Tensor<2>) -> Tensor<2> {
        let device = a.device();
        (a - Self::row(&self.acceleration_mean, &device))
            / Self::row(&self.acceleration_std, &device)
    }

    /// Acceleration from its normalised form, `a * std + mean`.
    ///
    /// # Shapes
    /// `[n, dim] -> [n, dim]`.
    pub fn denormalise_acceleration(&self, a: Tensor<2>) -> Tensor<2> {
        let device = a.device();
        a * Self::row(&self.acceleration_std, &device) + Self::row(&self.acceleration_mean, &device)
    }
}

impl Features {
    /// The speed scale `s` of each node's graph, `[nodes, 1]`, when speed scaling is on.
    pub fn speed_scale(&self, g: &GraphsTuple) -> Option<Tensor<2>> {
        let c = self.speed_reference?;
        let [n] = g.speed.dims();
        Some(
            (g.speed.clone() / c)
                .clamp_min(SPEED_SCALE_FLOOR)
                .reshape([n, 1]),
        )
    }

    /// The network's target for the accelerations `a` of `g` (frame units): normalised,
    /// in units of the graph's speed when speed scaling is on.
    ///
    /// # Shapes
    /// `[nodes, dim] -> [nodes, dim]`.
    pub fn target(&self, g: &GraphsTuple, norm: &Normaliser, a: Tensor<2>) -> Tensor<2> {
        match self.speed_scale(g) {
            Some(s) => norm.normalise_acceleration(a / s),
            None => norm.normalise_acceleration(a),
        }
    }

    /// The accelerations (frame units) of the network's output for `g`: the inverse of
    /// [`Features::target`].
    ///
    /// # Shapes
    /// `[nodes, dim] -> [nodes, dim]`.
    pub fn acceleration(&self, g: &GraphsTuple, norm: &Normaliser, out: Tensor<2>) -> Tensor<2> {
        let a = norm.denormalise_acceleration(out);
        match self.speed_scale(g) {
            Some(s) => a * s,
            None => a,
        }
    }

    /// Node features.
    ///
    /// # Shapes
    /// `g.velocity_history [t - 1, nodes, dim]` -> `[nodes, node_width]`.
    ///
    /// # Panics
    /// When the graph's history or force disagree with these features (a programming
    /// error: the features are decided from the same dataset).
    pub fn nodes(&self, g: &GraphsTuple, norm: &Normaliser) -> Tensor<2> {
        let [t1, n, d] = g.velocity_history.dims();
        assert!(
            t1 == self.n_velocities && d == self.dim,
            "graph has {t1} velocities in {d}D, features expect {} in {}D",
            self.n_velocities,
            self.dim
        );
        let device = g.velocity_history.device();
        let scale = self.speed_scale(g); // [n, 1]
        let history = match &scale {
            Some(s) => g.velocity_history.clone() / s.clone().reshape([1, n, 1]),
            None => g.velocity_history.clone(),
        };
        let mean = Normaliser::row(&norm.velocity_mean, &device).reshape([1, 1, d]);
        let std = Normaliser::row(&norm.velocity_std, &device).reshape([1, 1, d]);
        let v = (history.clone() - mean) / std; // [t-1, n, d]
        let mut parts = vec![v.swap_dims(0, 1).reshape([n, t1 * d])]; // [n, (t-1) d]
        let k = self.n_accelerations;
        if k > 0 {
            assert!(
                k < t1,
                "{k} accelerations need more than {t1} velocities in the history"
            );
            let h = &history;
            let a = h.clone().slice(s![t1 - k..t1]) - h.clone().slice(s![t1 - k - 1..t1 - 1]);
            let mean = Normaliser::row(&norm.acceleration_mean, &device).reshape([1, 1, d]);
            let std = Normaliser::row(&norm.acceleration_std, &device).reshape([1, 1, d]);
            let a = (a - mean) / std; // [k, n, d]
            parts.push(a.swap_dims(0, 1).reshape([n, k * d]));
        }
        if self.n_particle_types > 1 {
            let types = g.particle_type.clone();
            let onehot: Vec<Tensor<2>> = (0..self.n_particle_types)
                .map(|k| types.clone().equal_elem(k as i64).float().reshape([n, 1]))
                .collect();
            parts.push(Tensor::cat(onehot, 1));
        }
        if self.resolution {
            let c = g.is_coarse.clone().reshape([n, 1]);
            parts.push(Tensor::cat(vec![c.clone().neg() + 1.0, c], 1));
        }
        if let Some(s) = scale {
            parts.push(s.log());
        }
        if self.external_force {
            parts.push(
                g.force
                    .clone()
                    .expect("the scene has an external force: the graph must carry it"),
            );
        }
        let open = self.open_axes();
        if !open.is_empty() {
            let x = g.current_position(); // [n, d]
            for &a in &open {
                let xa = x.clone().slice(s![.., a..a + 1]); // [n, 1]
                let [lo, hi] = self.bounds[a];
                let to_lo = ((xa.clone() - lo) / self.radius).clamp(-1.0, 1.0);
                let to_hi = ((xa.neg() + hi) / self.radius).clamp(-1.0, 1.0);
                parts.push(to_lo);
                parts.push(to_hi);
            }
        }
        if !self.bodies.is_empty() {
            let x = g.current_position(); // [n, d]
            let rows = self.box_rows(&device, x.dtype());
            for body in &self.bodies {
                let (distance, normal) = body.surface_rows(x.clone(), &rows);
                let near = (distance / self.radius).clamp(-1.0, 1.0); // [n, 1]
                let weight = near.clone().abs().neg() + 1.0;
                parts.push(near);
                parts.push(normal * weight);
            }
        }
        if parts.len() == 1 {
            parts.pop().expect("one part")
        } else {
            Tensor::cat(parts, 1)
        }
    }

    /// Edge features: minimum-image `(x_s - x_r) / R` and its norm.
    ///
    /// # Shapes
    /// `g.position_history [t, nodes, dim]`, `g.senders [edges]` -> `[edges, dim + 1]`.
    pub fn edges(&self, g: &GraphsTuple) -> Tensor<2> {
        let x = g.current_position(); // [n, d]
        let device = x.device();
        let xs = x.clone().select(0, g.senders.clone()); // [e, d]
        let xr = x.select(0, g.receivers.clone()); // [e, d]
        let disp = self.box_rows(&device, xs.dtype()).minimum_image(xs - xr); // [e, d]
        let rel = disp / self.radius; // [e, d]
        let dist = rel.clone().powi_scalar(2).sum_dim(1).sqrt(); // [e, 1]
        Tensor::cat(vec![rel, dist], 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mrflow_graphs::{Capacity, GraphSample, HostGraph, PeriodicBox};

    fn features(periodic: bool, types: usize, force: bool) -> Features {
        Features {
            dim: 2,
            n_velocities: 2,
            n_accelerations: 0,
            n_particle_types: types,
            resolution: false,
            external_force: force,
            bounds: vec![[0.0, 1.0], [0.0, 1.0]],
            periodic: vec![periodic, true],
            radius: 0.2,
            bodies: vec![],
            speed_reference: None,
        }
    }

    fn norm() -> Normaliser {
        Normaliser::new(
            (&[0.0, 0.0], &[0.01, 0.02]),
            (&[0.0, 0.0], &[0.001, 0.001]),
            0.0,
        )
    }

    fn graph(positions: &[f32], types: &[i32], periodic: bool) -> GraphsTuple {
        let bx =
            PeriodicBox::new(vec![0.0, 0.0], vec![1.0, 1.0], vec![periodic, true]).expect("box");
        let n = types.len();
        let force: Vec<f32> = (0..n).flat_map(|i| [i as f32, 0.0]).collect();
        HostGraph::build(
            &[GraphSample {
                positions,
                n_frames: 3,
                particle_type: types,
                mass: None,
                is_coarse: None,
                target: None,
                force: Some(&force),
            }],
            &bx,
            0.2,
            Capacity {
                nodes: n + 2,
                edges: 32,
            },
        )
        .expect("graph")
        .to_device(&Device::flex())
    }

    fn to_vec(t: Tensor<2>) -> Vec<f32> {
        t.into_data().try_to_vec().expect("f32")
    }

    /// Three frames of three particles; particle 0 near the x = 0 face.
    fn frames(shift: [f32; 2]) -> Vec<f32> {
        frames_at_speed(shift, 1.0)
    }

    /// [`frames`] with every displacement `k` times as large.
    fn frames_at_speed(shift: [f32; 2], k: f32) -> Vec<f32> {
        let base = [[0.05, 0.5], [0.15, 0.55], [0.6, 0.4]];
        let vel = [[0.01, 0.0], [-0.01, 0.02], [0.0, -0.01]];
        (0..3)
            .flat_map(|t| {
                (0..3).flat_map(move |i| {
                    [0, 1].map(|a| {
                        (base[i][a] + k * vel[i][a] * t as f32 * (1.0 + 0.1 * t as f32) + shift[a])
                            .rem_euclid(1.0)
                    })
                })
            })
            .collect()
    }

    #[test]
    fn widths_count_only_the_needed_features() {
        assert_eq!(features(true, 1, false).node_width(), 4);
        assert_eq!(features(true, 3, false).node_width(), 7);
        assert_eq!(features(true, 1, true).node_width(), 6);
        // one open axis: distances to both of its faces
        assert_eq!(features(false, 1, false).node_width(), 6);
        assert_eq!(features(true, 1, false).edge_width(), 3);
    }

    #[test]
    fn features_are_invariant_under_periodic_translation() {
        let f = features(true, 2, false);
        let types = [0, 1, 0];
        let a = graph(&frames([0.0, 0.0]), &types, true);
        // a shift that carries particles across both periodic faces
        let b = graph(&frames([0.93, 0.47]), &types, true);
        let (na, nb) = (to_vec(f.nodes(&a, &norm())), to_vec(f.nodes(&b, &norm())));
        for (x, y) in na.iter().zip(&nb) {
            assert!((x - y).abs() < 1e-3, "{x} vs {y}");
        }
        // edges: same pairs in the same order (the search is by position, so compare sorted)
        let sort = |g: &GraphsTuple, e: Vec<f32>| {
            let s: Vec<i32> = g
                .senders
                .clone()
                .into_data()
                .convert::<i32>()
                .try_to_vec()
                .expect("i");
            let r: Vec<i32> = g
                .receivers
                .clone()
                .into_data()
                .convert::<i32>()
                .try_to_vec()
                .expect("i");
            let mut rows: Vec<(i32, i32, Vec<f32>)> = (0..g.n_edge)
                .map(|k| (s[k], r[k], e[k * 3..k * 3 + 3].to_vec()))
                .collect();
            rows.sort_by_key(|x| (x.0, x.1));
            rows
        };
        let (ea, eb) = (sort(&a, to_vec(f.edges(&a))), sort(&b, to_vec(f.edges(&b))));
        assert_eq!(ea.len(), eb.len());
        assert!(!ea.is_empty());
        for (x, y) in ea.iter().zip(&eb) {
            assert_eq!((x.0, x.1), (y.0, y.1));
            for (u, v) in x.2.iter().zip(&y.2) {
                assert!((u - v).abs() < 1e-4, "{u} vs {v}");
            }
        }
    }

    #[test]
    fn edge_features_are_the_scaled_minimum_image_displacement() {
        let f = features(true, 1, false);
        let g = graph(&frames([0.0, 0.0]), &[0, 0, 0], true);
        let e = to_vec(f.edges(&g));
        let x: Vec<f32> = g.current_position().into_data().try_to_vec().expect("x");
        let s: Vec<i32> = g
            .senders
            .clone()
            .into_data()
            .convert::<i32>()
            .try_to_vec()
            .expect("i");
        let r: Vec<i32> = g
            .receivers
            .clone()
            .into_data()
            .convert::<i32>()
            .try_to_vec()
            .expect("i");
        for k in 0..g.edge_capacity() {
            let (si, ri) = (s[k] as usize, r[k] as usize);
            let mut norm2 = 0.0f32;
            for a in 0..2 {
                let mut d = x[si * 2 + a] - x[ri * 2 + a];
                d -= d.round();
                assert!((e[k * 3 + a] - d / 0.2).abs() < 1e-5);
                norm2 += (d / 0.2).powi(2);
            }
            assert!((e[k * 3 + 2] - norm2.sqrt()).abs() < 1e-5);
            if k >= g.n_edge {
                assert_eq!(&e[k * 3..k * 3 + 3], &[0.0, 0.0, 0.0]);
            }
        }
    }

    #[test]
    fn speed_scaling_reads_a_faster_copy_of_a_flow_as_the_same_flow() {
        // frames() moves particle i by vel_i * t * (1 + 0.1 t): last velocity 1.3 vel_i,
        // rms over the particles and axes 1.3 sqrt(7e-4 / 6); the copy moves 3x as far
        let c = 0.004;
        let f = Features {
            n_accelerations: 1,
            speed_reference: Some(c),
            ..features(true, 1, false)
        };
        assert_eq!(f.node_width(), 7);
        let norm = Normaliser::new(
            (&[0.0, 0.0], &[0.5, 0.7]),
            (&[0.01, -0.02], &[0.1, 0.2]),
            0.0,
        );
        let types = [0, 0, 0];
        let slow = graph(&frames_at_speed([0.0, 0.0], 1.0), &types, true);
        let fast = graph(&frames_at_speed([0.0, 0.0], 3.0), &types, true);
        let (a, b) = (to_vec(f.nodes(&slow, &norm)), to_vec(f.nodes(&fast, &norm)));
        let ln_s = (1.3 * (7e-4f64 / 6.0).sqrt() / c).ln();
        for i in 0..3 {
            for k in 0..6 {
                let (x, y) = (a[i * 7 + k], b[i * 7 + k]);
                assert!(
                    (x - y).abs() < 1e-4,
                    "node {i} feature {k}: {x} against {y}"
                );
            }
            assert!(
                (f64::from(a[i * 7 + 6]) - ln_s).abs() < 1e-4,
                "{}",
                a[i * 7 + 6]
            );
            assert!(
                (f64::from(b[i * 7 + 6]) - ln_s - 3f64.ln()).abs() < 1e-4,
                "{}",
                b[i * 7 + 6]
            );
        }
        // the target of 3x the acceleration in the fast copy is the slow one's, and the
        // prediction maps back to 3x the acceleration
        let n = slow.node_capacity();
        let acc: Vec<f32> = (0..n * 2).map(|k| 1e-3 * (k as f32 - 3.0)).collect();
        let rows =
            |v: Vec<f32>| Tensor::<2>::from_data(TensorData::new(v, [n, 2]), &Device::flex());
        let t_slow = to_vec(f.target(&slow, &norm, rows(acc.clone())));
        let t_fast = to_vec(f.target(&fast, &norm, rows(acc.iter().map(|x| 3.0 * x).collect())));
        for k in 0..6 {
            assert!(
                (t_slow[k] - t_fast[k]).abs() < 1e-4,
                "{k}: {} against {}",
                t_slow[k],
                t_fast[k]
            );
        }
        let back = to_vec(f.acceleration(&fast, &norm, rows(t_fast)));
        for k in 0..6 {
            assert!(
                (back[k] - 3.0 * acc[k]).abs() < 1e-6,
                "{k}: {} against {}",
                back[k],
                3.0 * acc[k]
            );
        }
        // off, the target is the plain normalisation
        let plain = Features {
            speed_reference: None,
            ..f.clone()
        };
        let t_plain = to_vec(plain.target(&slow, &norm, rows(acc.clone())));
        assert!((t_plain[0] - (acc[0] - 0.01) / 0.1).abs() < 1e-6);
    }

    #[test]
    fn acceleration_features_are_the_normalised_second_differences_across_the_seam() {
        // frames() moves particle i by vel_i * t * (1 + 0.1 t): velocities 1.1 vel and
        // 1.3 vel, so the one acceleration of the history is 0.2 vel
        let f = Features {
            n_accelerations: 1,
            ..features(true, 1, false)
        };
        assert_eq!(f.node_width(), 6);
        let vel = [[0.01f32, 0.0], [-0.01, 0.02], [0.0, -0.01]];
        let norm = Normaliser::new(
            (&[0.0, 0.0], &[0.01, 0.02]),
            (&[5e-4, -1e-4], &[1e-3, 2e-3]),
            0.0,
        );
        // a shift that carries particle 0 across x = 0 between its frames
        for shift in [[0.0, 0.0], [0.95, 0.47]] {
            let g = graph(&frames(shift), &[0, 0, 0], true);
            let nodes = to_vec(f.nodes(&g, &norm));
            for (i, v) in vel.iter().enumerate() {
                for a in 0..2 {
                    let want = (0.2 * v[a] - norm.acceleration_mean[a] as f32)
                        / norm.acceleration_std[a] as f32;
                    let got = nodes[i * 6 + 4 + a];
                    assert!(
                        (got - want).abs() < 2e-3,
                        "particle {i} axis {a}: {got} vs {want}"
                    );
                    // the velocity columns are unchanged by the option
                    let vel_got = nodes[i * 6 + 2 + a];
                    let vel_want = 1.3 * v[a] / norm.velocity_std[a] as f32;
                    assert!((vel_got - vel_want).abs() < 2e-3, "{vel_got} vs {vel_want}");
                }
            }
        }
    }

    #[test]
    fn walls_and_force_appear_only_when_the_scene_has_them() {
        let f = features(false, 1, true);
        let g = graph(&frames([0.0, 0.0]), &[0, 0, 0], false);
        let nodes = to_vec(f.nodes(&g, &norm()));
        let w = f.node_width();
        // columns: 4 velocity, 2 force, then distance to x = 0 and x = 1 over R, clipped
        let x: Vec<f32> = g.current_position().into_data().try_to_vec().expect("x");
        for i in 0..3 {
            assert_eq!(nodes[i * w + 4], i as f32);
            let lo = (x[i * 2] / 0.2).clamp(-1.0, 1.0);
            let hi = ((1.0 - x[i * 2]) / 0.2).clamp(-1.0, 1.0);
            assert!((nodes[i * w + 6] - lo).abs() < 1e-6);
            assert!((nodes[i * w + 7] - hi).abs() < 1e-6);
        }
        // particle 0 sits 0.074 from the x = 0 wall: 0.37 R; the far wall is clipped to 1
        assert!((nodes[6] - 0.37).abs() < 1e-5, "{}", nodes[6]);
        assert_eq!(nodes[7], 1.0);
    }

    fn bodies(shift: [f64; 2]) -> Vec<SolidBody> {
        let at = |x: f64, a: usize| x + shift[a];
        vec![
            SolidBody::Disc {
                centre: vec![at(0.1, 0), at(0.42, 1)],
                radius: 0.05,
            },
            SolidBody::Block {
                lo: vec![at(0.55, 0), at(0.3, 1)],
                hi: vec![at(0.7, 0), at(0.38, 1)],
            },
        ]
    }

    #[test]
    fn body_features_are_the_clipped_distance_and_normal_of_the_geometry() {
        let mut f = features(true, 1, false);
        f.bodies = bodies([0.0, 0.0]);
        assert_eq!(f.node_width(), 4 + 2 * 3);
        let bx = PeriodicBox::new(vec![0.0, 0.0], vec![1.0, 1.0], vec![true, true]).expect("box");
        for b in &f.bodies {
            b.validate(&bx, f.radius)
                .expect("a body the features can see");
        }
        let g = graph(&frames([0.0, 0.0]), &[0, 0, 0], true);
        let nodes = to_vec(f.nodes(&g, &norm()));
        let x: Vec<f32> = g.current_position().into_data().try_to_vec().expect("x");
        let w = f.node_width();
        let mut seen = [0usize; 3]; // near outside, inside, beyond R
        for i in 0..3 {
            let xi = [x[i * 2] as f64, x[i * 2 + 1] as f64];
            for (k, b) in f.bodies.iter().enumerate() {
                let s = b.surface(&xi, &bx);
                let near = (s.distance / f.radius).clamp(-1.0, 1.0);
                let col = i * w + 4 + 3 * k;
                let got = &nodes[col..col + 3];
                let want = [
                    near,
                    s.normal[0] * (1.0 - near.abs()),
                    s.normal[1] * (1.0 - near.abs()),
                ];
                for (g, w) in got.iter().zip(want) {
                    assert!(
                        (*g as f64 - w).abs() < 1e-5,
                        "particle {i} body {k}: {got:?} vs {want:?}"
                    );
                }
                if s.distance > f.radius {
                    // beyond R: saturated distance, no direction
                    assert_eq!(got, [1.0, 0.0, 0.0], "particle {i} body {k}");
                    seen[2] += 1;
                } else if s.distance < 0.0 {
                    seen[1] += 1;
                } else {
                    seen[0] += 1;
                }
            }
        }
        assert!(seen.iter().all(|&c| c > 0), "cases covered: {seen:?}");
        // the scene translated by a periodic shift, its bodies with it: the same features
        let shift = [0.93, 0.47];
        f.bodies = bodies(shift);
        let moved = graph(&frames([0.93, 0.47]), &[0, 0, 0], true);
        let again = to_vec(f.nodes(&moved, &norm()));
        // (the real nodes: padding sits where the graph puts it)
        for (k, (a, b)) in nodes[..3 * w].iter().zip(&again).enumerate() {
            assert!(
                (a - b).abs() < 1e-3,
                "node {} column {}: {a} vs {b}",
                k / w,
                k % w
            );
        }
    }

    #[test]
    fn normalisation_round_trips_and_combines_noise() {
        let n = Normaliser::new((&[0.0], &[3e-4]), (&[1e-5], &[4e-4]), 3e-4);
        assert!((n.acceleration_std[0] - 5e-4).abs() < 1e-12);
        let device = Device::flex();
        let a = Tensor::<2>::from_data([[1e-3f32], [-2e-3]], &device);
        let back = to_vec(n.denormalise_acceleration(n.normalise_acceleration(a)));
        assert!((back[0] - 1e-3).abs() < 1e-9 && (back[1] + 2e-3).abs() < 1e-9);
    }
}
