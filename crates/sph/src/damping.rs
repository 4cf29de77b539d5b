//! A damping zone (a sponge layer) across a periodic axis: the fluid that crosses it is
//! relaxed towards a stated inflow velocity, so the flow that leaves it, and re-enters the
//! box at the other end, is that inflow and not the wake that came in. A periodic channel
//! with a zone behind its outflow is an inflow/outflow channel: the cylinder benchmark of
//! Schaefer & Turek (1996) in a box without open boundaries.
//!
//! In the zone `x_a` in `[from, to]` along `axis` the fluid feels
//! `a_i += -sigma(x_a) (v_i - f(t) u(x))`, with
//! - the rate `sigma = rate s^2 (3 - 2 s)`, `s = (x_a - from) / (to - from)`: zero, with
//!   a zero slope, where the zone starts (no step for the wake to reflect from), `rate` at
//!   its end, where the fluid leaves it (a polynomial, not a cosine: Burn's wgpu backend
//!   has no `f64` trigonometry, its `cos` returns 1);
//! - the target `u` along `axis` (zero across it): uniform, or the parabola of plane
//!   Poiseuille flow between the box's sides on axis `across`,
//!   `u = 6 U y (H - y) / H^2` (`y` from the low side, `H` the box's length, `U` the mean);
//! - the ramp `f(t) = (1 - cos(pi t / T)) / 2` for `t < T`, 1 after, so that a run from rest
//!   starts smoothly (`T = 0`: no ramp).
//!
//! The zone drives the flow: in a steady state its force balances the walls' and the
//! bodies' drag. That force is not part of the walls' pressure extrapolation (Adami et
//! al. 2012's body-force term), which sees the scene's body force only; the zone is meant
//! to lie away from bodies, where its acceleration is small.

use burn::tensor::Tensor;
use mrflow_graphs::Real;
use mrflow_io::Invalid;
use serde::{Deserialize, Serialize};

/// A damping zone as a scene states it (`damping:`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DampingZone {
    /// The axis the flow crosses the zone along (periodic).
    pub axis: usize,
    /// Where the zone starts and ends along `axis`, `[from, to]`, inside the box.
    pub span: [f64; 2],
    /// The largest relaxation rate `sigma` (1 / time), reached at the zone's end.
    pub rate: f64,
    /// The velocity the zone relaxes the fluid to (see [`Target`]).
    pub target: Target,
    /// The ramp time `T` over which the target grows from 0 (default: `0.0`, none).
    #[serde(default)]
    pub ramp: f64,
}

/// The velocity along the zone's axis that it relaxes the fluid to.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Target {
    /// The same velocity everywhere.
    Uniform {
        /// Velocity along the zone's axis.
        velocity: f64,
    },
    /// Plane Poiseuille flow between the box's sides on axis `across`:
    /// `6 U y (H - y) / H^2`, its mean `U` (its peak 1.5 U).
    Parabolic {
        /// The mean velocity `U`.
        mean_velocity: f64,
        /// The axis the profile varies along (not periodic: walls close it).
        across: usize,
    },
}

impl Target {
    /// The target's scale: the uniform velocity or the parabola's mean.
    pub fn mean_velocity(&self) -> f64 {
        match *self {
            Self::Uniform { velocity } => velocity,
            Self::Parabolic { mean_velocity, .. } => mean_velocity,
        }
    }
}

impl DampingZone {
    /// Checks the zone against a box of edge lengths `lengths` with periodic axes
    /// `periodic`; keys are relative to `damping`.
    ///
    /// # Errors
    /// An axis out of range or not periodic, a span outside the box or empty, a rate that
    /// is not positive, a ramp that is negative, a target that is not finite, a parabola
    /// across the zone's own axis or a periodic one.
    pub fn validate(&self, lengths: &[f64], periodic: &[bool]) -> Result<(), Invalid> {
        let dim = lengths.len();
        Invalid::check(
            self.axis < dim && periodic[self.axis],
            "axis",
            self.axis,
            format!(
                "must be a periodic axis of the box (periodic: {periodic:?}): the flow leaving the zone re-enters the box"
            ),
        )?;
        let [from, to] = self.span;
        let length = lengths[self.axis];
        Invalid::check(
            from.is_finite() && to.is_finite() && 0.0 <= from && from < to && to <= length,
            "span",
            format!("{:?}", self.span),
            format!(
                "must satisfy 0 <= from < to <= {length} (the box along axis {})",
                self.axis
            ),
        )?;
        Invalid::positive("rate", self.rate)?;
        Invalid::non_negative("ramp", self.ramp)?;
        match self.target {
            Target::Uniform { velocity } => Invalid::finite("target.velocity", velocity),
            Target::Parabolic {
                mean_velocity,
                across,
            } => {
                Invalid::finite("target.mean_velocity", mean_velocity)?;
                Invalid::check(
                    across < dim && across != self.axis && !periodic[across],
                    "target.across",
                    across,
                    format!(
                        "must be an axis other than {} that is not periodic (periodic: {periodic:?}): the parabola runs between walls",
                        self.axis
                    ),
                )
            }
        }
    }
}

/// A validated zone in solver form, at one time (see the module's documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct Damping {
    axis: usize,
    from: f64,
    to: f64,
    rate: f64,
    /// `(across, H)` of the parabola; `None` for a uniform target.
    parabola: Option<(usize, f64)>,
    /// The target's scale: the uniform velocity or the parabola's mean.
    speed: f64,
    ramp: f64,
    /// The ramp's factor `f(t)` now.
    factor: f64,
}

impl Damping {
    /// The zone of a validated scene in a box of edge lengths `lengths`, at `t = 0`.
    pub fn new(zone: &DampingZone, lengths: &[f64]) -> Self {
        let parabola = match zone.target {
            Target::Uniform { .. } => None,
            Target::Parabolic { across, .. } => Some((across, lengths[across])),
        };
        let mut d = Self {
            axis: zone.axis,
            from: zone.span[0],
            to: zone.span[1],
            rate: zone.rate,
            parabola,
            speed: zone.target.mean_velocity(),
            ramp: zone.ramp,
            factor: 1.0,
        };
        d.set_time(0.0);
        d
    }

    /// The zone's largest rate `sigma`.
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// Sets the time the ramp reads.
    pub fn set_time(&mut self, t: f64) {
        self.factor = if t < self.ramp {
            0.5 * (1.0 - (std::f64::consts::PI * t / self.ramp).cos())
        } else {
            1.0
        };
    }

    /// The relaxation rate at coordinate `x_a` along the zone's axis.
    pub fn rate_at(&self, x_a: f64) -> f64 {
        if x_a < self.from || x_a > self.to {
            return 0.0;
        }
        let s = (x_a - self.from) / (self.to - self.from);
        self.rate * s * s * (3.0 - 2.0 * s)
    }

    /// The target velocity along the zone's axis at position `x`, the ramp included.
    pub fn target_at<T: Real>(&self, x: &[T]) -> f64 {
        self.factor
            * match self.parabola {
                None => self.speed,
                Some((across, h)) => {
                    let y = x[across].f64();
                    6.0 * self.speed * y * (h - y) / (h * h)
                }
            }
    }

    /// Adds the zone's acceleration at position `x` and velocity `v` to `a`.
    #[inline]
    pub fn add<T: Real>(&self, x: &[T], v: &[T], a: &mut [T]) {
        let sigma = self.rate_at(x[self.axis].f64());
        if sigma == 0.0 {
            return;
        }
        let sigma = T::of(sigma);
        let target = T::of(self.target_at(x));
        for (k, (ak, &vk)) in a.iter_mut().zip(v).enumerate() {
            let goal = if k == self.axis { target } else { T::zero() };
            *ak = *ak - sigma * (vk - goal);
        }
    }

    /// The zone's acceleration at every row of `pos` and `vel`, on their device and in
    /// their dtype.
    ///
    /// # Shapes
    /// - `pos`, `vel`: `[n, dim]`; returns `[n, dim]`.
    pub fn field(&self, pos: &Tensor<2>, vel: &Tensor<2>) -> Tensor<2> {
        let [n, dim] = pos.dims();
        let (device, dtype) = (pos.device(), pos.dtype());
        let column = |t: &Tensor<2>, k: usize| t.clone().slice([0..n, k..k + 1]); // [n, 1]
        let x_a = column(pos, self.axis);
        let outside = x_a
            .clone()
            .lower_elem(self.from)
            .bool_or(x_a.clone().greater_elem(self.to));
        let s = (x_a.sub_scalar(self.from)).div_scalar(self.to - self.from);
        let sigma = (s.clone() * s.clone() * s.mul_scalar(-2.0).add_scalar(3.0))
            .mul_scalar(self.rate)
            .mask_fill(outside, 0.0); // [n, 1]
        let target = match self.parabola {
            None => Tensor::<2>::full([n, 1], self.factor * self.speed, (&device, dtype)),
            Some((across, h)) => {
                let y = column(pos, across);
                (y.clone() * y.neg().add_scalar(h))
                    .mul_scalar(6.0 * self.factor * self.speed / (h * h))
            }
        }; // [n, 1]
        let mut unit = vec![0.0; dim];
        unit[self.axis] = 1.0;
        let unit = Tensor::<2>::from_data(
            burn::tensor::TensorData::new(unit, [1, dim]),
            (&device, dtype),
        );
        let goal = target * unit; // [n, dim]
        (vel.clone() - goal) * sigma.neg() // [n, dim]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn zone(target: Target) -> DampingZone {
        DampingZone {
            axis: 0,
            span: [2.0, 3.0],
            rate: 40.0,
            target,
            ramp: 1.0,
        }
    }

    #[test]
    fn the_rate_rises_smoothly_from_zero_to_its_peak_at_the_zone_end() {
        let d = Damping::new(&zone(Target::Uniform { velocity: 1.0 }), &[3.0, 1.0]);
        assert_eq!(d.rate_at(1.999), 0.0);
        assert_eq!(d.rate_at(2.0), 0.0);
        assert!((d.rate_at(2.5) - 20.0).abs() < 1e-12);
        assert!((d.rate_at(3.0) - 40.0).abs() < 1e-12);
        // s^2 (3 - 2 s) at s = 1/4: 5/32
        assert!((d.rate_at(2.25) - 40.0 * 5.0 / 32.0).abs() < 1e-12);
        // the slope is zero where the zone starts: sigma ~ 3 rate s^2
        let s = 1e-4;
        assert!((d.rate_at(2.0 + s) / (3.0 * 40.0 * s * s) - 1.0).abs() < 1e-3);
    }

    #[test]
    fn the_parabola_has_the_stated_mean_and_the_ramp_its_cosine() {
        let mut d = Damping::new(
            &zone(Target::Parabolic {
                mean_velocity: 1.0,
                across: 1,
            }),
            &[3.0, 0.41],
        );
        d.set_time(2.0);
        // the midpoint rule over 4,100 cells integrates the parabola to 1e-7
        let n = 4100;
        let mean: f64 = (0..n)
            .map(|k| d.target_at(&[2.5, (k as f64 + 0.5) * 0.41 / n as f64]))
            .sum::<f64>()
            / n as f64;
        assert!((mean - 1.0).abs() < 1e-6, "{mean}");
        assert!((d.target_at(&[2.5, 0.205]) - 1.5).abs() < 1e-12);
        assert_eq!(d.target_at(&[2.5, 0.0]), 0.0);
        d.set_time(0.25);
        let f = 0.5 * (1.0 - (std::f64::consts::PI / 4.0).cos());
        assert!((d.target_at(&[2.5, 0.205]) - 1.5 * f).abs() < 1e-12);
        d.set_time(0.0);
        assert_eq!(d.target_at(&[2.5, 0.205]), 0.0);
    }

    #[test]
    fn the_host_and_the_tensor_forms_agree() {
        let mut d = Damping::new(
            &zone(Target::Parabolic {
                mean_velocity: 1.0,
                across: 1,
            }),
            &[3.0, 0.41],
        );
        d.set_time(0.6);
        let pos = [1.9, 0.1, 2.1, 0.2, 2.7, 0.3, 3.0, 0.4, 2.5, 0.05];
        let vel = [0.3, -0.2, 1.1, 0.4, 0.2, 0.0, -0.5, 0.1, 2.0, 2.0];
        let mut host = vec![0.0; 10];
        for i in 0..5 {
            d.add(
                &pos[2 * i..2 * i + 2],
                &vel[2 * i..2 * i + 2],
                &mut host[2 * i..2 * i + 2],
            );
        }
        assert_eq!(&host[..2], &[0.0, 0.0], "outside the zone");
        let device = burn::tensor::Device::flex();
        let t = |v: &[f64]| {
            Tensor::<2>::from_data(
                burn::tensor::TensorData::new(v.to_vec(), [5, 2]),
                (&device, burn::tensor::DType::F64),
            )
        };
        let field: Vec<f64> = d
            .field(&t(&pos), &t(&vel))
            .into_data()
            .try_to_vec::<f64>()
            .unwrap();
        for (a, b) in host.iter().zip(&field) {
            assert!((a - b).abs() < 1e-12, "{host:?} {field:?}");
        }
    }

    fn scene(text: &str) -> crate::Scene {
        crate::Scene::from_yaml(text, std::path::Path::new("damped.yaml"), &[])
            .unwrap_or_else(|e| panic!("{e}"))
    }

    /// A shear flow `v = (0, 1)` in a periodic box, no viscosity: the zone's columns
    /// (the flow keeps them in place) decay as `exp(-sigma(x) t)`, the rest keeps its
    /// velocity.
    #[test]
    fn a_column_in_the_zone_decays_at_the_local_rate() {
        let s = scene(
            r#"
name: shear
box: [1.0, 1.0]
periodic: [true, true]
dx: 0.05
fluid: {density: 1.0, viscosity: 0.0, sound_speed: 10.0}
damping: {axis: 0, span: [0.2, 0.8], rate: 10.0, target: {kind: uniform, velocity: 0.0}}
t_end: 0.2
dt: 0.001
output: {every: 100}
"#,
        );
        let mut p = crate::Particles::lattice(&s);
        for v in p.velocities.chunks_exact_mut(2) {
            v[1] = 1.0;
        }
        let d = Damping::new(s.damping.as_ref().unwrap(), &s.box_size);
        let device = burn::tensor::Device::default();
        let mut sim = crate::Simulation::from_particles(&s, p.clone(), 0, 0.0, &device).unwrap();
        while !sim.finished() {
            sim.advance().unwrap();
        }
        let q = sim.particles().unwrap();
        let (mut worst, mut drift) = (0.0f64, 0.0f64);
        for i in 0..q.len() {
            let x0 = p.positions[2 * i];
            let exact = (-d.rate_at(x0) * sim.time).exp();
            worst = worst.max((q.velocities[2 * i + 1] - exact).abs());
            drift = drift.max(q.velocities[2 * i].abs());
        }
        eprintln!(
            "shear through a zone, t = {}: |v - exp(-sigma t)| max {worst:.2e}, |u| max {drift:.2e}",
            sim.time
        );
        // measured 5.9e-6 and 4.5e-4 (the sheared lattice's density is not quite uniform)
        assert!(worst < 1e-4 && drift < 2e-3, "{worst} {drift}");
    }

    /// Plane Poiseuille flow in a channel periodic along x, without a body force, started
    /// on its profile: the zone holds it (the pressure gradient it builds drives the rest
    /// of the channel), and its force on the fluid balances the walls' drag, `12 eta U L /
    /// H` for the two walls per unit depth.
    #[test]
    fn a_zone_drives_poiseuille_flow_through_a_periodic_channel() {
        let s = scene(
            r#"
name: damped_channel
box: [1.0, 0.5]
periodic: [true, false]
dx: 0.025
fluid: {density: 1.0, viscosity: 0.01, sound_speed: 10.0}
walls:
  - {kind: side, axis: 1, side: low}
  - {kind: side, axis: 1, side: high}
damping: {axis: 0, span: [0.7, 1.0], rate: 500.0, target: {kind: parabolic, mean_velocity: 1.0, across: 1}}
t_end: 1.0
dt: 0.0005
output: {every: 100}
"#,
        );
        let d = Damping::new(s.damping.as_ref().unwrap(), &s.box_size);
        let mut p = crate::Particles::lattice(&s);
        for (x, v) in p
            .positions
            .chunks_exact(2)
            .zip(p.velocities.chunks_exact_mut(2))
        {
            v[0] = d.target_at(x);
        }
        let device = burn::tensor::Device::default();
        let mut sim = crate::Simulation::from_particles(&s, p, 0, 0.0, &device).unwrap();
        while !sim.finished() {
            sim.advance().unwrap();
        }
        let q = sim.particles().unwrap();
        let (mut se, mut n, mut cross) = (0.0f64, 0usize, 0.0f64);
        for (x, v) in q
            .positions
            .chunks_exact(2)
            .zip(q.velocities.chunks_exact(2))
        {
            if (0.2..0.5).contains(&x[0]) {
                se += (v[0] - d.target_at(x)).powi(2);
                n += 1;
                cross = cross.max(v[1].abs());
            }
        }
        let rms = (se / n as f64).sqrt() / 1.5;
        // the walls' drag on the fluid, balanced by the zone: 2 walls x eta 6U/H x L
        let walls: f64 = sim
            .evaluate()
            .unwrap()
            .wall_force
            .chunks_exact(2)
            .map(|f| f[0])
            .sum();
        let drag = 12.0 * 0.01 * 1.0 * 1.0 / 0.5;
        eprintln!(
            "poiseuille driven by a zone, t = {}: rms {rms:.2e} of the peak, |v| max {cross:.2e}, wall force {walls:.4} against {drag:.4}",
            sim.time
        );
        // measured: rms 6.3e-3 of the peak (the zone's flow deficit, about F / (M_zone
        // sigma_mean), is 0.6% at rate 500 and was 2% at 200), |v| 2.2e-2 (acoustic), the
        // walls' force 3.0% short of Poiseuille's at 20 spacings across
        assert!(rms < 0.01 && cross < 0.04, "{rms} {cross}");
        assert!((walls / drag - 1.0).abs() < 0.05, "{walls} {drag}");
    }

    #[test]
    fn a_zone_outside_the_rules_is_refused_naming_the_key() {
        let lengths = [3.0, 0.41];
        let periodic = [true, false];
        let ok = zone(Target::Parabolic {
            mean_velocity: 1.0,
            across: 1,
        });
        assert!(ok.validate(&lengths, &periodic).is_ok());
        let cases: Vec<(DampingZone, &str)> = vec![
            (
                DampingZone {
                    axis: 1,
                    ..ok.clone()
                },
                "axis",
            ),
            (
                DampingZone {
                    span: [2.0, 3.5],
                    ..ok.clone()
                },
                "span",
            ),
            (
                DampingZone {
                    span: [2.0, 2.0],
                    ..ok.clone()
                },
                "span",
            ),
            (
                DampingZone {
                    rate: 0.0,
                    ..ok.clone()
                },
                "rate",
            ),
            (
                DampingZone {
                    ramp: -1.0,
                    ..ok.clone()
                },
                "ramp",
            ),
            (
                DampingZone {
                    target: Target::Parabolic {
                        mean_velocity: 1.0,
                        across: 0,
                    },
                    ..ok.clone()
                },
                "target.across",
            ),
            (
                DampingZone {
                    target: Target::Uniform { velocity: f64::NAN },
                    ..ok.clone()
                },
                "target.velocity",
            ),
        ];
        for (z, key) in cases {
            let e = z.validate(&lengths, &periodic).unwrap_err();
            assert_eq!(e.key, key, "{e:?}");
        }
    }

    #[test]
    fn a_scene_refuses_a_zone_beside_a_flow_controller_or_too_long_a_step() {
        let text = r#"
name: zoned
box: [1.0, 0.5]
periodic: [true, false]
dx: 0.05
fluid: {density: 1.0, viscosity: 0.1, sound_speed: 10.0}
walls: [{kind: side, axis: 1, side: low}, {kind: side, axis: 1, side: high}]
damping: {axis: 0, span: [0.7, 1.0], rate: 50.0, target: {kind: uniform, velocity: 1.0}}
t_end: 1.0
dt: 0.001
output: {every: 100}
"#;
        let parse = |o: &[&str]| {
            let o: Vec<String> = o.iter().map(|s| s.to_string()).collect();
            crate::Scene::from_yaml(text, std::path::Path::new("zoned.yaml"), &o)
        };
        assert!(parse(&[]).is_ok());
        for (o, key) in [
            (
                vec![
                    "body_force={kind: constant, acceleration: [0.0, 0.0]}",
                    "flow_control={axis: 0, mean_velocity: 1.0, time_scale: 0.1}",
                ],
                "damping",
            ),
            (vec!["dt=0.02"], "damping.rate"),
            (vec!["damping.span=[0.7, 1.2]"], "damping.span"),
            (vec!["damping.axis=1"], "damping.axis"),
        ] {
            let e = parse(&o).unwrap_err().to_string();
            assert!(e.contains(key), "{o:?}: {e}");
        }
    }
}
