//! The tensor engine: the same equations as the fused engine, as Burn tensor operations
//! over the edge list (gather, per-edge arithmetic, scatter-add), so it runs on every
//! device and could be differentiated.

use burn::tensor::{DType, Device, Int, Tensor, TensorData};
use mrflow_graphs::NeighborList;

use super::{Engine, Evaluation, StepStats};
use crate::SphError;
use crate::particles::Particles;
use crate::physics::Physics;
use crate::scene::{BodyForce, Precision};

pub use mrflow_multires::tensor::{SCATTER_CHUNK, scatter_add_rows};

/// Device-resident state of the tensor engine.
pub struct TensorEngine {
    physics: Physics,
    device: Device,
    dtype: DType,
    precision: Precision,
    /// `[n, dim]`
    pos: Tensor<2>,
    /// `[n, dim]`
    vel: Tensor<2>,
    /// `[n, 1]`
    mass: Tensor<2>,
    /// `[1, dim]`: box length on periodic axes, 0 on open axes.
    period: Tensor<2>,
    /// `[1, dim]`: box length on every axis (the divisor of the minimum image).
    length: Tensor<2>,
    any_periodic: bool,
    edges: Option<(u64, Tensor<1, Int>, Tensor<1, Int>)>,
}

impl TensorEngine {
    /// An engine holding `particles` on `device` in `precision`.
    pub fn new(
        physics: Physics,
        particles: &Particles,
        device: &Device,
        precision: Precision,
    ) -> Result<Self, SphError> {
        let dtype = match precision {
            Precision::F32 => DType::F32,
            Precision::F64 => DType::F64,
        };
        if !device.supports_dtype(dtype) {
            return Err(SphError::Unsupported {
                device: format!("{device:?}"),
                precision: precision.name(),
            });
        }
        let n = particles.len();
        let dim = physics.dim;
        let mk = |v: Vec<f64>, shape: [usize; 2]| {
            Tensor::<2>::from_data(TensorData::new(v, shape), (device, dtype))
        };
        let period: Vec<f64> = (0..dim)
            .map(|k| {
                if physics.periodic[k] {
                    physics.box_size[k]
                } else {
                    0.0
                }
            })
            .collect();
        Ok(Self {
            pos: mk(particles.positions.clone(), [n, dim]),
            vel: mk(particles.velocities.clone(), [n, dim]),
            mass: mk(particles.mass.clone(), [n, 1]),
            period: mk(period, [1, dim]),
            length: mk(physics.box_size.clone(), [1, dim]),
            any_periodic: physics.periodic.iter().any(|&p| p),
            edges: None,
            device: device.clone(),
            dtype,
            precision,
            physics,
        })
    }

    fn edges(&mut self, nl: &NeighborList, generation: u64) -> (Tensor<1, Int>, Tensor<1, Int>) {
        if let Some((g, s, r)) = &self.edges
            && *g == generation
        {
            return (s.clone(), r.clone());
        }
        let e = nl.n_edges();
        let senders: Vec<i64> = nl.senders.iter().map(|&s| s as i64).collect();
        let receivers: Vec<i64> = nl.receivers().into_iter().map(|r| r as i64).collect();
        let s = Tensor::<1, Int>::from_data(TensorData::new(senders, [e]), &self.device);
        let r = Tensor::<1, Int>::from_data(TensorData::new(receivers, [e]), &self.device);
        self.edges = Some((generation, s.clone(), r.clone()));
        (s, r)
    }

    /// Body-force field at positions `pos`.
    ///
    /// # Shapes
    /// - `pos`: `[n, dim]`; returns `[n, dim]` or `None` when no force acts.
    fn body_force(&self, pos: &Tensor<2>) -> Option<Tensor<2>> {
        let [n, dim] = pos.dims();
        let unit = |k: usize, value: f64| {
            let mut v = vec![0.0; dim];
            v[k] = value;
            Tensor::<2>::from_data(TensorData::new(v, [1, dim]), (&self.device, self.dtype))
        };
        match &self.physics.body_force {
            None => None,
            Some(BodyForce::Constant { acceleration }) => Some(
                Tensor::<2>::from_data(
                    TensorData::new(acceleration.clone(), [1, dim]),
                    (&self.device, self.dtype),
                )
                .expand([n, dim]),
            ),
            Some(BodyForce::ReversePoiseuille { magnitude }) => {
                let mid = 0.5 * self.physics.box_size[1];
                let y = pos.clone().slice([0..n, 1..2]); // [n, 1]
                let sign = Tensor::<2>::ones([n, 1], (&self.device, self.dtype))
                    .mask_fill(y.greater_equal_elem(mid), -1.0); // [n, 1]
                Some(sign * unit(0, *magnitude))
            }
        }
    }

    /// Summation density and acceleration, seed eqs. (10), (12), (13).
    ///
    /// # Shapes
    /// - `pos`, `vel`: `[n, dim]`; `senders`, `receivers`: `[n_edge]`
    /// - returns acceleration `[n, dim]`, density `[n, 1]` and the transport-velocity
    ///   shift `tau b` `[n, dim]` (`None` without one)
    fn accelerations(
        &self,
        pos: Tensor<2>,
        vel: Tensor<2>,
        senders: &Tensor<1, Int>,
        receivers: &Tensor<1, Int>,
    ) -> (Tensor<2>, Tensor<2>, Option<Tensor<2>>) {
        let [n, dim] = pos.dims();
        let k = self.physics.kernel;
        let eos = self.physics.eos;
        let x_i = pos.clone().select(0, receivers.clone()); // [E, dim]
        let x_j = pos.clone().select(0, senders.clone()); // [E, dim]
        let mut d = x_i - x_j; // [E, dim], x_ij
        if self.any_periodic {
            d = d.clone() - (d / self.length.clone()).round() * self.period.clone();
        }
        let r = d.clone().square().sum_dim(1).sqrt(); // [E, 1]
        let (w, dw) = k.w_and_dw_dr(r.clone()); // [E, 1]
        let m_j = self.mass.clone().select(0, senders.clone()); // [E, 1]
        let self_term = self.mass.clone().mul_scalar(k.w(0.0)); // [n, 1]
        let rho = scatter_add_rows(self_term, receivers.clone(), m_j * w); // [n, 1]
        let ratio = rho.clone().div_scalar(eos.rho0);
        let ratio = if eos.gamma == 1.0 {
            ratio
        } else {
            ratio.powf_scalar(eos.gamma)
        };
        let p = ratio
            .sub_scalar(1.0)
            .mul_scalar(eos.p0)
            .add_scalar(eos.background); // [n, 1]
        let vol = self.mass.clone() / rho.clone(); // [n, 1]
        let node = Tensor::cat(vec![vol, rho.clone(), p], 1); // [n, 3]: V, rho, p
        let node_i = node.clone().select(0, receivers.clone()); // [E, 3]
        let node_j = node.select(0, senders.clone()); // [E, 3]
        let e = node_i.dims()[0];
        let col = |t: &Tensor<2>, c: usize| t.clone().slice([0..e, c..c + 1]); // [E, 1]
        let (vol_i, rho_i, p_i) = (col(&node_i, 0), col(&node_i, 1), col(&node_i, 2));
        let (vol_j, rho_j, p_j) = (col(&node_j, 0), col(&node_j, 1), col(&node_j, 2));
        let p_avg = (rho_j.clone() * p_i + rho_i.clone() * p_j) / (rho_i.clone() + rho_j.clone()); // [E, 1]
        // dW/dr(0) = 0, so coincident particles contribute nothing instead of 0/0
        let coef = (vol_i.square() + vol_j.square()) * dw / r.clamp_min(1e-12 * k.h); // [E, 1]
        let zeros = Tensor::<2>::zeros([n, dim], (&self.device, self.dtype));
        let v_i = vel.clone().select(0, receivers.clone()); // [E, dim]
        let v_j = vel.select(0, senders.clone()); // [E, dim]
        let mut stress = d.clone() * p_avg.neg(); // [E, dim]: -p~_ij x_ij
        // transport velocity: tau b_i = -(tau p_b/m_i) sum_j (V_i^2 + V_j^2) dW/dr x_ij / r,
        // and the stress gains (A_i + A_j)/2 . x_ij with A = rho v (x) tau b
        let shift = self.physics.transport.map(|tv| {
            let sum = scatter_add_rows(zeros.clone(), receivers.clone(), coef.clone() * d.clone());
            let shift = sum.mul_scalar(-tv.tau * tv.pressure) / self.mass.clone(); // [n, dim]
            let sd_i = (shift.clone().select(0, receivers.clone()) * d.clone()).sum_dim(1); // [E, 1]
            let sd_j = (shift.clone().select(0, senders.clone()) * d.clone()).sum_dim(1); // [E, 1]
            let a = (v_i.clone() * (rho_i * sd_i) + v_j.clone() * (rho_j * sd_j)).mul_scalar(0.5);
            stress = stress.clone() + a;
            shift
        });
        let v_ij = v_i - v_j; // [E, dim]
        let f = coef * (v_ij.mul_scalar(self.physics.viscosity) + stress); // [E, dim]
        let mut acc = scatter_add_rows(zeros, receivers.clone(), f) / self.mass.clone(); // [n, dim]
        if let Some(g) = self.body_force(&pos) {
            acc = acc + g;
        }
        (acc, rho, shift)
    }

    fn wrap(&self, x: Tensor<2>) -> Tensor<2> {
        if !self.any_periodic {
            return x;
        }
        x.clone() - (x / self.length.clone()).floor() * self.period.clone()
    }

    fn read(&self, t: Tensor<2>) -> Result<Vec<f64>, SphError> {
        t.into_data()
            .convert::<f64>()
            .try_into_vec::<f64>()
            .map_err(|e| SphError::Readback(format!("{e:?}")))
    }
}

impl Engine for TensorEngine {
    fn step(&mut self, dt: f64, nl: &NeighborList, generation: u64) -> Result<StepStats, SphError> {
        let (s, r) = self.edges(nl, generation);
        let (x, v) = (self.pos.clone(), self.vel.clone());
        let (a0, _, s0) = self.accelerations(x.clone(), v.clone(), &s, &r);
        let transported = |v: Tensor<2>, shift: &Option<Tensor<2>>| match shift {
            Some(s) => v + s.clone(),
            None => v,
        };
        let xp = x.clone() + transported(v.clone(), &s0).mul_scalar(0.5 * dt);
        let vp = v.clone() + a0.clone().mul_scalar(0.5 * dt);
        let (a1, _, s1) = self.accelerations(xp, vp, &s, &r);
        let increment =
            transported(v.clone() + a1.clone().mul_scalar(0.5 * dt), &s1).mul_scalar(dt);
        let shift2 = match (&s0, &s1) {
            (Some(s0), Some(s1)) => s0
                .clone()
                .square()
                .sum_dim(1)
                .max()
                .max_pair(s1.clone().square().sum_dim(1).max()),
            _ => Tensor::<1>::zeros([1], (&self.device, self.dtype)),
        };
        let new = x.clone() + increment.clone();
        let lost = ((new.clone() - x) - increment.clone()).abs().sum();
        let intended = increment.abs().sum();
        let v_new = v + a1.clone().mul_scalar(dt);
        let speed2 = v_new.clone().square().sum_dim(1).max(); // [1]
        let acc2 = a0
            .square()
            .sum_dim(1)
            .max()
            .max_pair(a1.square().sum_dim(1).max());
        let stats = Tensor::cat(vec![speed2, acc2, lost, intended, shift2], 0); // [5]
        self.pos = self.wrap(new);
        self.vel = v_new;
        let s = stats
            .into_data()
            .convert::<f64>()
            .try_into_vec::<f64>()
            .map_err(|e| SphError::Readback(format!("{e:?}")))?;
        Ok(StepStats {
            max_speed: s[0].sqrt(),
            max_accel: s[1].sqrt(),
            lost_displacement: s[2],
            intended_displacement: s[3],
            max_shift: s[4].sqrt(),
        })
    }

    fn positions(&self) -> Result<Vec<f64>, SphError> {
        self.read(self.pos.clone())
    }

    fn velocities(&self) -> Result<Vec<f64>, SphError> {
        self.read(self.vel.clone())
    }

    fn evaluate(&mut self, nl: &NeighborList, generation: u64) -> Result<Evaluation, SphError> {
        let (s, r) = self.edges(nl, generation);
        let (a, rho, shift) = self.accelerations(self.pos.clone(), self.vel.clone(), &s, &r);
        let shift = match shift {
            Some(s) => self.read(s)?,
            None => vec![0.0; a.dims()[0] * a.dims()[1]],
        };
        Ok(Evaluation {
            density: self.read(rho)?,
            acceleration: self.read(a)?,
            shift,
        })
    }

    fn describe(&self) -> String {
        format!("tensor {} on {:?}", self.precision.name(), self.device)
    }
}
