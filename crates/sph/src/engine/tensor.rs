//! The tensor engine: the same equations as the fused engine, as Burn tensor operations
//! over the edge list (gather, per-edge arithmetic, scatter-add), so it runs on every
//! device and could be differentiated.

use burn::tensor::{DType, Device, Int, Tensor, TensorData};
use mrflow_graphs::{BoxRows, NeighborList, scatter_add_rows};

use super::{Engine, Evaluation, StepStats};
use crate::SphError;
use crate::integrator::{Rates, predictor_corrector};
use crate::particles::Particles;
use crate::physics::Physics;
use crate::scene::Precision;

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
    /// The box on the device (minimum image, wrap).
    rows: BoxRows,
    edges: Option<(u64, Tensor<1, Int>, Tensor<1, Int>)>,
    /// The wall particles (the tail of the state), if the scene has walls.
    walls: Option<TensorWalls>,
}

/// What [`TensorEngine::accelerations`] returns: acceleration, density, shift, wall forces.
type Rates4 = (Tensor<2>, Tensor<2>, Option<Tensor<2>>, Option<Tensor<2>>);

/// Per-node constants of the wall particles on the device, `[n, 1]` or `[n, dim]` over
/// all nodes (fluid rows first).
struct TensorWalls {
    /// 1 for a fluid particle, 0 for a wall particle.
    fluid: Tensor<2>,
    /// 1 for a wall particle.
    wall: Tensor<2>,
    /// The wall's velocity on wall rows, 0 on fluid rows.
    velocity: Tensor<2>,
    /// 1 where a neighbour's viscous term counts (fluid, no-slip walls), 0 at free slip.
    viscous: Tensor<2>,
    /// `[n]` the index of a wall particle's wall (0 on fluid rows).
    group: Tensor<1, Int>,
    /// Number of walls.
    groups: usize,
}

impl TensorEngine {
    /// An engine holding `particles` on `device` in `precision`.
    pub fn new(
        physics: Physics,
        particles: &Particles,
        device: &Device,
        precision: Precision,
    ) -> Result<Self, SphError> {
        Self::with_walls(physics, particles, device, precision, None)
    }

    /// An engine holding `particles`, the last `walls.len()` of which are the wall
    /// particles `walls` describes (at rest in the state), with the fused engine's wall
    /// treatment ([`crate::forces::evaluate_with_walls`]) as tensor operations.
    pub fn with_walls(
        physics: Physics,
        particles: &Particles,
        device: &Device,
        precision: Precision,
        walls: Option<&crate::walls::WallParticles>,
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
        let walls = walls.filter(|w| !w.is_empty()).map(|w| {
            let first = n - w.len();
            let mut fluid = vec![1.0; n];
            fluid[first..].fill(0.0);
            let wall = fluid.iter().map(|f| 1.0 - f).collect();
            let mut velocity = vec![0.0; n * dim];
            velocity[first * dim..].copy_from_slice(&w.velocity);
            let mut viscous = vec![1.0; n];
            for (v, &no_slip) in viscous[first..].iter_mut().zip(&w.no_slip) {
                *v = if no_slip { 1.0 } else { 0.0 };
            }
            let mut group = vec![0i64; n];
            for (g, &k) in group[first..].iter_mut().zip(&w.wall) {
                *g = k as i64;
            }
            TensorWalls {
                fluid: mk(fluid, [n, 1]),
                wall: mk(wall, [n, 1]),
                velocity: mk(velocity, [n, dim]),
                viscous: mk(viscous, [n, 1]),
                group: Tensor::<1, Int>::from_data(TensorData::new(group, [n]), device),
                groups: w.walls(),
            }
        });
        Ok(Self {
            pos: mk(particles.positions.clone(), [n, dim]),
            vel: mk(particles.velocities.clone(), [n, dim]),
            mass: mk(particles.mass.clone(), [n, 1]),
            rows: BoxRows::new(&physics.geometry, device, dtype),
            edges: None,
            walls,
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

    /// Summation density and acceleration, eqs. (10), (12), (13).
    ///
    /// # Shapes
    /// - `pos`, `vel`: `[n, dim]`; `senders`, `receivers`: `[n_edge]`
    /// - returns acceleration `[n, dim]`, density `[n, 1]`, the transport-velocity shift
    ///   `tau b` `[n, dim]` (`None` without one) and, with `measure` and walls, the force
    ///   the fluid exerts on each wall `[walls, dim]` (minus the pair terms of the edges
    ///   from wall senders to fluid receivers, as the fused engine sums them)
    fn accelerations(
        &self,
        pos: Tensor<2>,
        vel: Tensor<2>,
        senders: &Tensor<1, Int>,
        receivers: &Tensor<1, Int>,
        measure: bool,
    ) -> Rates4 {
        let [n, dim] = pos.dims();
        let k = self.physics.kernel;
        let eos = self.physics.eos;
        let x_i = pos.clone().select(0, receivers.clone()); // [E, dim]
        let x_j = pos.clone().select(0, senders.clone()); // [E, dim]
        let d = self.rows.minimum_image(x_i - x_j); // [E, dim], x_ij
        let r2 = d.clone().square().sum_dim(1); // [E, 1]
        let r = r2.clone().sqrt(); // [E, 1]
        let (w, dw) = k.w_and_dw_dr(r.clone()); // [E, 1]
        let m_i = self.mass.clone().select(0, receivers.clone()); // [E, 1]
        let m_j = self.mass.clone().select(0, senders.clone()); // [E, 1]
        // a wall neighbour counts with the receiver's own mass (as the fused engine)
        let m_sum = match &self.walls {
            None => m_j.clone(),
            Some(walls) => {
                m_j.clone() * walls.fluid.clone().select(0, senders.clone())
                    + m_i.clone() * walls.wall.clone().select(0, senders.clone())
            }
        };
        let self_term = self.mass.clone().mul_scalar(k.w(0.0)); // [n, 1]
        let mut rho = scatter_add_rows(self_term, receivers.clone(), m_sum * w.clone()); // [n, 1]
        if self.physics.free_surface {
            // no tension at the free surface (wall rows are replaced below)
            rho = rho.clamp_min(eos.rho0);
        }
        let ratio = power(rho.clone().div_scalar(eos.rho0), eos.gamma);
        let p = ratio
            .sub_scalar(1.0)
            .mul_scalar(eos.p0)
            .add_scalar(eos.background); // [n, 1]
        let zeros = Tensor::<2>::zeros([n, dim], (&self.device, self.dtype));
        let g = self
            .physics
            .body_force
            .as_ref()
            .map(|g| g.field(&pos, &self.physics.geometry)); // [n, dim]
        let damping = (self.physics.damping.as_ref()).map(|z| z.field(&pos, &vel)); // [n, dim]
        // walls: pressure extrapolated from the fluid with the body force, density from the
        // inverse EOS, the ghost velocity the viscous term reads (Adami et al. 2012)
        let (rho, p, v_visc) = match &self.walls {
            None => (rho, p, vel.clone()),
            Some(walls) => self.wall_pass(
                walls,
                &d,
                &w,
                &rho,
                &p,
                &vel,
                g.as_ref(),
                senders,
                receivers,
            ),
        };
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
        let dw_r = dw / r.clamp_min(1e-12 * k.h); // [E, 1]
        let coef = (vol_i.square() + vol_j.square()) * dw_r.clone(); // [E, 1]
        let v_i = vel.clone().select(0, receivers.clone()); // [E, dim]
        // Monaghan's artificial viscosity on approaching pairs, a wall moving with its wall
        let artificial = (self.physics.artificial_viscosity > 0.0).then(|| {
            let u = match &self.walls {
                None => vel.clone(),
                Some(walls) => vel.clone() * walls.fluid.clone() + walls.velocity.clone(),
            };
            let u_j = u.select(0, senders.clone()); // [E, dim]
            let approach = ((v_i.clone() - u_j) * d.clone()).sum_dim(1).clamp_max(0.0); // [E, 1]
            let h = k.h;
            let alpha_hc = self.physics.artificial_viscosity * h * self.physics.sound_speed;
            let mu = approach / r2.add_scalar(0.01 * h * h); // [E, 1]
            let c = (m_i.clone() * m_j.clone() * mu).mul_scalar(2.0 * alpha_hc)
                / (rho_i.clone() + rho_j.clone())
                * dw_r.clone(); // [E, 1]
            d.clone() * c // [E, dim]
        });
        let v_j = vel.select(0, senders.clone()); // [E, dim]
        let mut stress = d.clone() * p_avg.neg(); // [E, dim]: -p~_ij x_ij
        // transport velocity: tau b_i = -(tau p_b/m_i) sum_j (V_i^2 + V_j^2) dW/dr x_ij / r,
        // and the stress gains (A_i + A_j)/2 . x_ij with A = rho v (x) tau b
        let shift = self.physics.transport.map(|tv| {
            let sum = scatter_add_rows(zeros.clone(), receivers.clone(), coef.clone() * d.clone());
            let mut shift = sum.mul_scalar(-tv.tau * tv.pressure) / self.mass.clone(); // [n, dim]
            if let Some(walls) = &self.walls {
                shift = shift * walls.fluid.clone(); // walls do not move
            }
            let sd_i = (shift.clone().select(0, receivers.clone()) * d.clone()).sum_dim(1); // [E, 1]
            let sd_j = (shift.clone().select(0, senders.clone()) * d.clone()).sum_dim(1); // [E, 1]
            let a = (v_i.clone() * (rho_i * sd_i) + v_j.clone() * (rho_j * sd_j)).mul_scalar(0.5);
            stress = stress.clone() + a;
            shift
        });
        let viscous = match &self.walls {
            None => (v_i - v_j).mul_scalar(self.physics.viscosity),
            Some(walls) => {
                // a wall neighbour's viscous term reads its ghost velocity, none at free slip
                let v_j = v_visc.select(0, senders.clone());
                let on = walls.viscous.clone().select(0, senders.clone()); // [E, 1]
                (v_i - v_j).mul_scalar(self.physics.viscosity) * on
            }
        };
        let mut f = coef * (viscous + stress); // [E, dim]
        if let Some(av) = artificial {
            f = f + av;
        }
        let wall_force = match (&self.walls, measure) {
            (Some(walls), true) => {
                let on = walls.wall.clone().select(0, senders.clone())
                    * walls.fluid.clone().select(0, receivers.clone()); // [E, 1]
                let out = Tensor::<2>::zeros([walls.groups, dim], (&self.device, self.dtype));
                let group = walls.group.clone().select(0, senders.clone()); // [E]
                Some(scatter_add_rows(out, group, f.clone() * on).neg()) // [walls, dim]
            }
            _ => None,
        };
        let mut acc = scatter_add_rows(zeros, receivers.clone(), f) / self.mass.clone(); // [n, dim]
        if let Some(g) = g {
            acc = acc + g;
        }
        if let Some(damping) = damping {
            acc = acc + damping;
        }
        if let Some(walls) = &self.walls {
            acc = acc * walls.fluid.clone();
        }
        (acc, rho, shift, wall_force)
    }

    /// The wall particles' density, pressure and viscous velocity (the fluid rows keep
    /// theirs): over the edges from fluid senders to wall receivers, `p_w = [sum_f p_f W +
    /// sum_f rho_f g_f . x_wf W] / sum_f W`, `rho_w` from the inverse EOS and
    /// `2 u_wall - sum_f v_f W / sum_f W`; a wall particle without fluid neighbours gets
    /// `rho0`, its pressure and its wall's velocity.
    ///
    /// # Shapes
    /// - `d`: `[E, dim]` `x_receiver - x_sender`, `w`: `[E, 1]` kernel values
    /// - `rho`, `p`: `[n, 1]`, `vel` and `g`: `[n, dim]`
    /// - returns `[n, 1]`, `[n, 1]`, `[n, dim]`
    #[allow(clippy::too_many_arguments)]
    fn wall_pass(
        &self,
        walls: &TensorWalls,
        d: &Tensor<2>,
        w: &Tensor<2>,
        rho: &Tensor<2>,
        p: &Tensor<2>,
        vel: &Tensor<2>,
        g: Option<&Tensor<2>>,
        senders: &Tensor<1, Int>,
        receivers: &Tensor<1, Int>,
    ) -> (Tensor<2>, Tensor<2>, Tensor<2>) {
        let [n, dim] = vel.dims();
        let eos = self.physics.eos;
        let column = Tensor::<2>::zeros([n, 1], (&self.device, self.dtype));
        let pairs = walls.fluid.clone().select(0, senders.clone())
            * walls.wall.clone().select(0, receivers.clone())
            * w.clone(); // [E, 1]: W on fluid -> wall edges, 0 elsewhere
        let mut p_f = p.clone().select(0, senders.clone()); // [E, 1]
        if let Some(g) = g {
            let gd = (g.clone().select(0, senders.clone()) * d.clone()).sum_dim(1); // [E, 1]
            p_f = p_f + rho.clone().select(0, senders.clone()) * gd;
        }
        let sw = scatter_add_rows(column.clone(), receivers.clone(), pairs.clone()); // [n, 1]
        let sp = scatter_add_rows(column, receivers.clone(), pairs.clone() * p_f); // [n, 1]
        let v_f = vel.clone().select(0, senders.clone()) * pairs; // [E, dim]
        let sv = scatter_add_rows(
            Tensor::<2>::zeros([n, dim], (&self.device, self.dtype)),
            receivers.clone(),
            v_f,
        ); // [n, dim]
        let lonely = sw.clone().equal_elem(0.0); // [n, 1]
        let sw = sw.mask_fill(lonely.clone(), 1.0);
        let p_w = (sp / sw.clone()).mask_fill(lonely.clone(), eos.background); // [n, 1]
        let base = p_w
            .clone()
            .sub_scalar(eos.background)
            .div_scalar(eos.p0)
            .add_scalar(1.0)
            .clamp_min(1e-3);
        let base = root(base, eos.gamma, self.dtype);
        let rho_w = base.mul_scalar(eos.rho0); // [n, 1]
        // a lonely wall particle's ghost velocity is its wall's: 2 u - u
        let average = (sv / sw).mask_where(lonely.expand([n, dim]), walls.velocity.clone()); // [n, dim]
        let ghost = walls.velocity.clone().mul_scalar(2.0) - average;
        let (fl, wl) = (walls.fluid.clone(), walls.wall.clone());
        (
            rho.clone() * fl.clone() + rho_w * wl.clone(),
            p.clone() * fl.clone() + p_w * wl.clone(),
            vel.clone() * fl + ghost * wl,
        )
    }

    fn read(&self, t: Tensor<2>) -> Result<Vec<f64>, SphError> {
        t.into_data()
            .convert::<f64>()
            .try_into_vec::<f64>()
            .map_err(|e| SphError::Readback(format!("{e:?}")))
    }
}

/// The largest integer exponent [`power`] multiplies out.
const MAX_INTEGER_GAMMA: f64 = 16.0;

/// `x^gamma` elementwise: by repeated squaring for a whole `gamma` up to
/// [`MAX_INTEGER_GAMMA`] (the Tait exponents 1 and 7; Vulkan has no f64 `pow`, whose
/// SPIR-V instruction takes 16 and 32-bit floats only), `powf` otherwise.
fn power(x: Tensor<2>, gamma: f64) -> Tensor<2> {
    if gamma.fract() != 0.0 || !(1.0..=MAX_INTEGER_GAMMA).contains(&gamma) {
        return x.powf_scalar(gamma);
    }
    let mut e = gamma as u32;
    let (mut base, mut out) = (x, None::<Tensor<2>>);
    loop {
        if e & 1 == 1 {
            out = Some(match out {
                None => base.clone(),
                Some(o) => o * base.clone(),
            });
        }
        e >>= 1;
        if e == 0 {
            break;
        }
        base = base.clone() * base;
    }
    out.unwrap_or(base)
}

/// `b^(1/gamma)` elementwise (`b > 0`): for a whole `gamma` up to [`MAX_INTEGER_GAMMA`] in
/// f64, the f32 root refined by two Newton steps on `y^gamma = b` (each doubles the
/// digits: 1e-7, 1e-14, round-off), so that no f64 `pow` runs (see [`power`]); `powf`
/// otherwise.
fn root(b: Tensor<2>, gamma: f64, dtype: DType) -> Tensor<2> {
    if gamma == 1.0 {
        return b;
    }
    if dtype != DType::F64 || gamma.fract() != 0.0 || gamma > MAX_INTEGER_GAMMA {
        return b.powf_scalar(1.0 / gamma);
    }
    let mut y = b
        .clone()
        .cast(DType::F32)
        .powf_scalar(1.0 / gamma)
        .cast(DType::F64);
    for _ in 0..2 {
        // y - (y^g - b) / (g y^(g-1)) = y (1 - 1/g) + b / (g y^(g-1))
        let lower = power(y.clone(), gamma - 1.0);
        y = y.mul_scalar(1.0 - 1.0 / gamma) + (b.clone() / lower).div_scalar(gamma);
    }
    y
}

impl Engine for TensorEngine {
    fn step(&mut self, dt: f64, nl: &NeighborList, generation: u64) -> Result<StepStats, SphError> {
        let (s, r) = self.edges(nl, generation);
        let x = self.pos.clone();
        let step = predictor_corrector(&x, &self.vel, dt, |x, v| {
            let (acceleration, _, shift, _) =
                self.accelerations(x.clone(), v.clone(), &s, &r, false);
            Ok::<_, SphError>(Rates {
                acceleration,
                shift,
            })
        })?;
        let max2 = |t: &Tensor<2>| t.clone().square().sum_dim(1).max(); // [1]
        let shift2 = match (&step.predictor.shift, &step.corrector.shift) {
            (Some(s0), Some(s1)) => max2(s0).max_pair(max2(s1)),
            _ => Tensor::<1>::zeros([1], (&self.device, self.dtype)),
        };
        let lost = ((step.position.clone() - x) - step.increment.clone())
            .abs()
            .sum();
        let intended = step.increment.abs().sum();
        let acc2 = max2(&step.predictor.acceleration).max_pair(max2(&step.corrector.acceleration));
        let stats = Tensor::cat(vec![max2(&step.velocity), acc2, lost, intended, shift2], 0); // [5]
        self.pos = self.rows.wrap(step.position);
        self.vel = step.velocity;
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
        let (a, rho, shift, walls) =
            self.accelerations(self.pos.clone(), self.vel.clone(), &s, &r, true);
        let shift = match shift {
            Some(s) => self.read(s)?,
            None => vec![0.0; a.dims()[0] * a.dims()[1]],
        };
        Ok(Evaluation {
            density: self.read(rho)?,
            acceleration: self.read(a)?,
            shift,
            wall_force: walls.map_or_else(|| Ok(Vec::new()), |w| self.read(w))?,
        })
    }

    fn describe(&self) -> String {
        format!("tensor {} on {:?}", self.precision.name(), self.device)
    }

    fn set_body_force(&mut self, force: Option<mrflow_graphs::BodyForce>) {
        self.physics.body_force = force;
    }

    fn set_damping_time(&mut self, t: f64) {
        if let Some(d) = &mut self.physics.damping {
            d.set_time(t);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The multiplied-out power and the Newton root agree with f64 `powf` to round-off
    /// over the densities (and wall pressure bases, clamped at 1e-3) they see.
    #[test]
    fn power_and_root_match_powf() {
        let device = Device::flex();
        let xs: Vec<f64> = (0..200).map(|k| 1e-3 * 1.04f64.powi(k)).collect();
        let n = xs.len();
        let t = Tensor::<2>::from_data(TensorData::new(xs.clone(), [n, 1]), (&device, DType::F64));
        let read = |t: Tensor<2>| t.into_data().convert::<f64>().try_to_vec::<f64>().unwrap();
        for gamma in [1.0, 2.0, 7.0, 16.0, 2.5] {
            let p = read(power(t.clone(), gamma));
            let r = read(root(t.clone(), gamma, DType::F64));
            for (k, &x) in xs.iter().enumerate() {
                let (ep, er) = (x.powf(gamma), x.powf(1.0 / gamma));
                assert!(
                    (p[k] - ep).abs() <= 1e-14 * ep,
                    "{x}^{gamma}: {} vs {ep}",
                    p[k]
                );
                assert!(
                    (r[k] - er).abs() <= 1e-15 * er,
                    "{x}^(1/{gamma}): {} vs {er}",
                    r[k]
                );
            }
        }
    }
}
