//! The weakly compressible model: equation of state, body force, time-step bound.
//!
//! Seed eqs. (13) and (17); REFERENCE.md section 1.

use crate::kernel::QuinticKernel;
use crate::scene::{BodyForce, Scene};

/// Tait equation of state, seed eq. (13): `p = p0 [(rho/rho0)^gamma - 1] + chi`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaitEos {
    /// Reference density `rho0`.
    pub rho0: f64,
    /// Reference pressure `p0 = rho0 c0^2 / gamma`, so that `dp/drho = c0^2` at `rho0`.
    pub p0: f64,
    /// Exponent `gamma`.
    pub gamma: f64,
    /// Background pressure `chi`.
    pub background: f64,
}

impl TaitEos {
    /// Pressure at density `rho`.
    #[inline(always)]
    pub fn pressure(&self, rho: f64) -> f64 {
        let ratio = rho / self.rho0;
        let pow = if self.gamma == 1.0 {
            ratio
        } else {
            ratio.powf(self.gamma)
        };
        self.p0 * (pow - 1.0) + self.background
    }
}

/// Resolved, per-run physical parameters shared by every engine.
#[derive(Clone, Debug, PartialEq)]
pub struct Physics {
    /// Spatial dimension.
    pub dim: usize,
    /// The smoothing kernel.
    pub kernel: QuinticKernel,
    /// The equation of state.
    pub eos: TaitEos,
    /// Dynamic viscosity `eta`.
    pub viscosity: f64,
    /// Artificial sound speed `c0`.
    pub sound_speed: f64,
    /// Body force, if any.
    pub body_force: Option<BodyForce>,
    /// Box edge lengths.
    pub box_size: Vec<f64>,
    /// Periodic axes.
    pub periodic: Vec<bool>,
    /// The transport-velocity shift, if the scene asks for it.
    pub transport: Option<Transport>,
}

/// The transport-velocity shift in solver units: particles move with `v + tau b`,
/// `b = -(p_b/m_i) sum_j (V_i^2 + V_j^2) dW/dr e_ij` (see `scene::TransportVelocity`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transport {
    /// Background pressure `p_b`.
    pub pressure: f64,
    /// Time scale `tau` (time units).
    pub tau: f64,
}

impl Physics {
    /// The physics of a (validated) scene.
    pub fn from_scene(scene: &Scene) -> Self {
        let f = &scene.fluid;
        Self {
            dim: scene.dim(),
            kernel: QuinticKernel::new(scene.dim(), scene.h()),
            eos: TaitEos {
                rho0: f.density,
                p0: f.density * f.sound_speed * f.sound_speed / f.gamma,
                gamma: f.gamma,
                background: f.background_pressure,
            },
            viscosity: f.viscosity,
            sound_speed: f.sound_speed,
            body_force: scene.body_force.clone(),
            box_size: scene.box_size.clone(),
            periodic: scene.periodic.clone(),
            transport: scene.transport_velocity.as_ref().map(|tv| Transport {
                pressure: tv
                    .background_pressure
                    .unwrap_or(f.density * f.sound_speed * f.sound_speed),
                tau: tv.time_scale * scene.h() / f.sound_speed,
            }),
        }
    }

    /// Body-force acceleration at position `x`, written into `out` (zero when none acts).
    #[inline]
    pub fn body_force_at(&self, x: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|o| *o = 0.0);
        match &self.body_force {
            None => {}
            Some(BodyForce::Constant { acceleration }) => out.copy_from_slice(acceleration),
            Some(BodyForce::ReversePoiseuille { magnitude }) => {
                out[0] = if x[1] < 0.5 * self.box_size[1] {
                    *magnitude
                } else {
                    -*magnitude
                };
            }
        }
    }

    /// Kinematic viscosity `nu = eta / rho0`.
    pub fn kinematic_viscosity(&self) -> f64 {
        self.viscosity / self.eos.rho0
    }

    /// The time-step bound of seed eq. (17) for the current maximum speed and acceleration.
    pub fn time_step_bound(&self, max_speed: f64, max_accel: f64) -> TimeStepBound {
        let h = self.kernel.h;
        let acoustic = 0.25 * h / (self.sound_speed + max_speed);
        let force = if max_accel > 0.0 {
            0.25 * (h / max_accel).sqrt()
        } else {
            f64::INFINITY
        };
        let nu = self.kinematic_viscosity();
        let viscous = if nu > 0.0 {
            0.125 * h * h / nu
        } else {
            f64::INFINITY
        };
        TimeStepBound {
            acoustic,
            force,
            viscous,
        }
    }
}

/// The three terms of seed eq. (17) (with the dimensionally correct `sqrt(h/|a|)`, and the
/// acoustic term using `c0 + max|v|` as JAX-SPH does).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeStepBound {
    /// `0.25 h / (c0 + max|v|)`.
    pub acoustic: f64,
    /// `0.25 sqrt(h / max|a|)`.
    pub force: f64,
    /// `0.125 h^2 / nu`.
    pub viscous: f64,
}

impl TimeStepBound {
    /// The smallest of the three terms and its name.
    pub fn min(&self) -> (f64, &'static str) {
        let mut best = (self.acoustic, "acoustic (0.25 h/(c0+|v|max))");
        if self.force < best.0 {
            best = (self.force, "force (0.25 sqrt(h/|a|max))");
        }
        if self.viscous < best.0 {
            best = (self.viscous, "viscous (0.125 h^2/nu)");
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{EngineKind, Fluid, Output, Precision};

    fn rpf() -> Scene {
        Scene {
            name: "rpf".into(),
            box_size: vec![1.0, 2.0],
            periodic: vec![true, true],
            dx: 0.025,
            h_factor: 1.0,
            fluid: Fluid {
                density: 1.0,
                viscosity: 0.1,
                sound_speed: 10.0,
                gamma: 1.0,
                background_pressure: 5.0,
            },
            body_force: Some(BodyForce::ReversePoiseuille { magnitude: 1.0 }),
            initial_velocity: None,
            multi_resolution: None,
            transport_velocity: None,
            t_end: 1.0,
            dt: None,
            output: Output {
                every: 100,
                connectivity_radius: None,
            },
            precision: Precision::F64,
            engine: EngineKind::Fused,
            position_noise: 0.0,
            seed: 0,
            neighbor_skin: 0.3,
        }
    }

    #[test]
    fn eos_reference_values() {
        let p = Physics::from_scene(&rpf());
        assert_eq!(p.eos.p0, 100.0);
        assert_eq!(p.eos.pressure(1.0), 5.0);
        assert!((p.eos.pressure(1.01) - 6.0).abs() < 1e-12);
        // gamma = 7: p0 = rho0 c0^2/7, and the sound speed at rho0 is c0
        let mut s = rpf();
        s.fluid.gamma = 7.0;
        let p = Physics::from_scene(&s);
        let eps = 1e-7;
        let c2 = (p.eos.pressure(1.0 + eps) - p.eos.pressure(1.0 - eps)) / (2.0 * eps);
        assert!((c2 - 100.0).abs() < 1e-5, "{c2}");
    }

    #[test]
    fn rpf_time_step_bound_matches_jax_sph() {
        // REFERENCE.md: their CFL bound gives 5.7e-4 for RPF at dx = 0.025 (|v|max = 1).
        let p = Physics::from_scene(&rpf());
        let b = p.time_step_bound(1.0, 0.0);
        assert!((b.acoustic - 5.68e-4).abs() < 1e-6, "{b:?}");
        assert!((b.viscous - 7.8125e-4).abs() < 1e-9);
        assert_eq!(b.min().0, b.acoustic);
    }

    #[test]
    fn reverse_poiseuille_force_flips_at_mid_height() {
        let p = Physics::from_scene(&rpf());
        let mut f = [0.0; 2];
        p.body_force_at(&[0.3, 0.99], &mut f);
        assert_eq!(f, [1.0, 0.0]);
        p.body_force_at(&[0.3, 1.01], &mut f);
        assert_eq!(f, [-1.0, 0.0]);
    }
}
