//! The fused CPU engine: one pass over the neighbours per particle for the density and one
//! for the acceleration, rayon across particles, no per-edge temporaries.

use mrflow_graphs::NeighborList;
use num_traits::Float;
use rayon::prelude::*;

use super::{Engine, Evaluation, StepStats};
use crate::SphError;
use crate::particles::Particles;
use crate::physics::Physics;

/// Scalar types the fused engine computes in (`f32` or `f64`).
pub trait Real: Float + Send + Sync + std::fmt::Debug + 'static {
    /// Name for messages.
    const NAME: &'static str;
}
impl Real for f32 {
    const NAME: &'static str = "f32";
}
impl Real for f64 {
    const NAME: &'static str = "f64";
}

#[inline(always)]
fn c<T: Real>(x: f64) -> T {
    T::from(x).unwrap_or_else(T::nan)
}

/// Per-particle state and scratch buffers of the fused engine.
pub struct FusedEngine<T: Real> {
    physics: Physics,
    pos: Vec<T>,
    vel: Vec<T>,
    mass: Vec<T>,
    rho: Vec<T>,
    pressure: Vec<T>,
    acc: Vec<T>,
    /// `tau b`, the transport-velocity shift (zero when the scene has none).
    shift: Vec<T>,
    scratch_pos: Vec<T>,
    scratch_vel: Vec<T>,
    /// Box length on periodic axes, 0 on open axes.
    period: [T; 3],
}

impl<T: Real> FusedEngine<T> {
    /// An engine holding `particles` (converted to `T`).
    pub fn new(physics: Physics, particles: &Particles) -> Self {
        let conv = |v: &[f64]| v.iter().map(|&x| c::<T>(x)).collect::<Vec<T>>();
        let n = particles.len();
        let dim = physics.dim;
        let mut period = [T::zero(); 3];
        for ((p, &periodic), &l) in period
            .iter_mut()
            .zip(&physics.periodic)
            .zip(&physics.box_size)
        {
            if periodic {
                *p = c(l);
            }
        }
        Self {
            pos: conv(&particles.positions),
            vel: conv(&particles.velocities),
            mass: conv(&particles.mass),
            rho: vec![T::zero(); n],
            pressure: vec![T::zero(); n],
            acc: vec![T::zero(); n * dim],
            shift: vec![T::zero(); n * dim],
            scratch_pos: vec![T::zero(); n * dim],
            scratch_vel: vec![T::zero(); n * dim],
            period,
            physics,
        }
    }

    fn accelerations(&mut self, use_scratch: bool, nl: &NeighborList) {
        let (pos, vel) = if use_scratch {
            (&self.scratch_pos, &self.scratch_vel)
        } else {
            (&self.pos, &self.vel)
        };
        let ctx = Ctx {
            physics: &self.physics,
            period: self.period,
            pos,
            vel,
            mass: &self.mass,
            nl,
        };
        let out = Out {
            rho: &mut self.rho,
            pressure: &mut self.pressure,
            shift: &mut self.shift,
            acc: &mut self.acc,
        };
        match self.physics.dim {
            2 => ctx.run::<2>(out),
            _ => ctx.run::<3>(out),
        }
    }

    fn wrap(&self, x: &mut [T]) {
        let dim = self.physics.dim;
        for k in 0..dim {
            let l = self.period[k];
            if l > T::zero() {
                for xi in x.iter_mut().skip(k).step_by(dim) {
                    *xi = *xi - l * (*xi / l).floor();
                    if *xi >= l {
                        *xi = *xi - l;
                    }
                }
            }
        }
    }
}

/// What one evaluation writes.
struct Out<'a, T> {
    rho: &'a mut [T],
    pressure: &'a mut [T],
    shift: &'a mut [T],
    acc: &'a mut [T],
}

struct Ctx<'a, T: Real> {
    physics: &'a Physics,
    period: [T; 3],
    pos: &'a [T],
    vel: &'a [T],
    mass: &'a [T],
    nl: &'a NeighborList,
}

impl<T: Real> Ctx<'_, T> {
    #[inline(always)]
    fn offset<const D: usize>(&self, i: usize, j: usize) -> ([T; D], T) {
        let mut d = [T::zero(); D];
        let mut r2 = T::zero();
        for (k, dk) in d.iter_mut().enumerate() {
            let mut x = self.pos[i * D + k] - self.pos[j * D + k];
            // minimum image: positions lie within half a step of [0, L), so |x| < 1.5 L
            // and one conditional shift equals x - L round(x/L) without the division
            let l = self.period[k];
            if l > T::zero() {
                let half = l * c(0.5);
                if x > half {
                    x = x - l;
                } else if x < -half {
                    x = x + l;
                }
            }
            *dk = x;
            r2 = r2 + x * x;
        }
        (d, r2)
    }

    fn run<const D: usize>(&self, out: Out<'_, T>) {
        let Out {
            rho,
            pressure,
            shift,
            acc,
        } = out;
        let k = self.physics.kernel;
        let support2: T = c(k.support() * k.support());
        let w0 = c::<T>(k.w(0.0));
        // density, eq. (10), self term included
        rho.par_iter_mut().enumerate().for_each(|(i, rho_i)| {
            let mut sum = self.mass[i] * w0;
            for &j in self.nl.senders_of(i) {
                let j = j as usize;
                let (_, r2) = self.offset::<D>(i, j);
                if r2 < support2 {
                    sum = sum + self.mass[j] * k.w(r2.sqrt());
                }
            }
            *rho_i = sum;
        });
        let eos = self.physics.eos;
        pressure
            .par_iter_mut()
            .zip(rho.par_iter())
            .for_each(|(p, &r)| *p = c(eos.pressure(r.to_f64().unwrap_or(f64::NAN))));
        let rho: &[T] = rho;
        let pressure: &[T] = pressure;
        // transport-velocity shift tau b_i = -(tau p_b/m_i) sum_j (V_i^2 + V_j^2) dW/dr x_ij / r
        let transport = self.physics.transport;
        if let Some(tv) = transport {
            let scale: T = c(-tv.tau * tv.pressure);
            shift
                .par_chunks_exact_mut(D)
                .enumerate()
                .for_each(|(i, s)| {
                    let vol_i = self.mass[i] / rho[i];
                    let mut f = [T::zero(); D];
                    for &j in self.nl.senders_of(i) {
                        let j = j as usize;
                        let (d, r2) = self.offset::<D>(i, j);
                        if r2 >= support2 || r2 == T::zero() {
                            continue;
                        }
                        let r = r2.sqrt();
                        let vol_j = self.mass[j] / rho[j];
                        let coef = (vol_i * vol_i + vol_j * vol_j) * k.dw_dr(r) / r;
                        for k in 0..D {
                            f[k] = f[k] + coef * d[k];
                        }
                    }
                    let scale = scale / self.mass[i];
                    for k in 0..D {
                        s[k] = scale * f[k];
                    }
                });
        }
        let shift: &[T] = shift;
        // momentum, eq. (12): a_i = 1/m_i sum_j (V_i^2 + V_j^2) dW/dr / r [-p~_ij x_ij + eta v_ij] + g_i,
        // with the transport term + (A_i + A_j)/2 . x_ij, A = rho v (x) tau b, when it is on
        let eta: T = c(self.physics.viscosity);
        let half: T = c(0.5);
        acc.par_chunks_exact_mut(D).enumerate().for_each(|(i, a)| {
            let vol_i = self.mass[i] / rho[i];
            let (rho_i, p_i) = (rho[i], pressure[i]);
            let mut f = [T::zero(); D];
            for &j in self.nl.senders_of(i) {
                let j = j as usize;
                let (d, r2) = self.offset::<D>(i, j);
                if r2 >= support2 || r2 == T::zero() {
                    // outside the support, or coincident particles (dW/dr(0) = 0)
                    continue;
                }
                let r = r2.sqrt();
                let dw = k.dw_dr(r);
                let vol_j = self.mass[j] / rho[j];
                let (rho_j, p_j) = (rho[j], pressure[j]);
                let p_avg = (rho_j * p_i + rho_i * p_j) / (rho_i + rho_j);
                let coef = (vol_i * vol_i + vol_j * vol_j) * dw / r;
                if transport.is_some() {
                    let (mut sd_i, mut sd_j) = (T::zero(), T::zero());
                    for k in 0..D {
                        sd_i = sd_i + shift[i * D + k] * d[k];
                        sd_j = sd_j + shift[j * D + k] * d[k];
                    }
                    let (a_i, a_j) = (half * rho_i * sd_i, half * rho_j * sd_j);
                    for (k, fk) in f.iter_mut().enumerate() {
                        let a = a_i * self.vel[i * D + k] + a_j * self.vel[j * D + k];
                        *fk = *fk + coef * a;
                    }
                }
                for k in 0..D {
                    let v_ij = self.vel[i * D + k] - self.vel[j * D + k];
                    f[k] = f[k] + coef * (eta * v_ij - p_avg * d[k]);
                }
            }
            let mut g = [0.0f64; D];
            let x: [f64; D] =
                std::array::from_fn(|k| self.pos[i * D + k].to_f64().unwrap_or(f64::NAN));
            self.physics.body_force_at(&x, &mut g);
            let inv_m = T::one() / self.mass[i];
            for k in 0..D {
                a[k] = f[k] * inv_m + c(g[k]);
            }
        });
    }
}

fn max_norm<T: Real>(v: &[T], dim: usize) -> f64 {
    v.par_chunks_exact(dim)
        .map(|x| x.iter().fold(T::zero(), |s, &y| s + y * y))
        .reduce(T::zero, |a, b| a.max(b))
        .sqrt()
        .to_f64()
        .unwrap_or(f64::NAN)
}

impl<T: Real> Engine for FusedEngine<T> {
    fn step(
        &mut self,
        dt: f64,
        nl: &NeighborList,
        _generation: u64,
    ) -> Result<StepStats, SphError> {
        let dim = self.physics.dim;
        let half: T = c(0.5 * dt);
        let dt_t: T = c(dt);
        // predictor, eq. (14)
        self.accelerations(false, nl);
        let a0_max = max_norm(&self.acc, dim);
        let s0_max = max_norm(&self.shift, dim);
        for i in 0..self.pos.len() {
            self.scratch_pos[i] = self.pos[i] + half * (self.vel[i] + self.shift[i]);
            self.scratch_vel[i] = self.vel[i] + half * self.acc[i];
        }
        // corrector, eqs. (15)-(16)
        self.accelerations(true, nl);
        let a1_max = max_norm(&self.acc, dim);
        let s1_max = max_norm(&self.shift, dim);
        let mut lost = 0.0f64;
        let mut intended = 0.0f64;
        for i in 0..self.pos.len() {
            let increment = dt_t * (self.vel[i] + half * self.acc[i] + self.shift[i]);
            let new = self.pos[i] + increment;
            let moved = new - self.pos[i];
            lost += (moved - increment).abs().to_f64().unwrap_or(f64::NAN);
            intended += increment.abs().to_f64().unwrap_or(f64::NAN);
            self.pos[i] = new;
            self.vel[i] = self.vel[i] + dt_t * self.acc[i];
        }
        let mut pos = std::mem::take(&mut self.pos);
        self.wrap(&mut pos);
        self.pos = pos;
        Ok(StepStats {
            max_speed: max_norm(&self.vel, dim),
            max_accel: a0_max.max(a1_max),
            max_shift: s0_max.max(s1_max),
            lost_displacement: lost,
            intended_displacement: intended,
        })
    }

    fn positions(&self) -> Result<Vec<f64>, SphError> {
        Ok(self
            .pos
            .iter()
            .map(|x| x.to_f64().unwrap_or(f64::NAN))
            .collect())
    }

    fn velocities(&self) -> Result<Vec<f64>, SphError> {
        Ok(self
            .vel
            .iter()
            .map(|x| x.to_f64().unwrap_or(f64::NAN))
            .collect())
    }

    fn evaluate(&mut self, nl: &NeighborList, _generation: u64) -> Result<Evaluation, SphError> {
        self.accelerations(false, nl);
        let f = |v: &[T]| v.iter().map(|x| x.to_f64().unwrap_or(f64::NAN)).collect();
        Ok(Evaluation {
            density: f(&self.rho),
            acceleration: f(&self.acc),
            shift: f(&self.shift),
        })
    }

    fn describe(&self) -> String {
        format!(
            "fused {} on the host ({} rayon threads)",
            T::NAME,
            rayon::current_num_threads()
        )
    }
}
