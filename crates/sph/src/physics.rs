//! The weakly compressible model: equation of state, body force, time-step bound
//! (Bohaju et al. 2023, eqs. 13 and 17; `docs/equations.md`).

use mrflow_graphs::{BodyForce, PeriodicBox, Real};

use crate::SphError;
use crate::kernel::QuinticKernel;
use crate::scene::Scene;

/// Tait equation of state, eq. (13): `p = p0 [(rho/rho0)^gamma - 1] + chi`.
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
    /// The equation of state of `fluid`, `p0 = rho0 c0^2 / gamma`.
    pub fn of(fluid: &crate::scene::Fluid) -> Self {
        Self {
            rho0: fluid.density,
            p0: fluid.density * fluid.sound_speed * fluid.sound_speed / fluid.gamma,
            gamma: fluid.gamma,
            background: fluid.background_pressure,
        }
    }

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

    /// The density of pressure `p`, the inverse of [`TaitEos::pressure`]:
    /// `rho0 [(p - chi)/p0 + 1]^(1/gamma)`, the bracket kept above `1e-3` (a tension
    /// beyond `-p0` has no density; a wall particle extrapolated there gets `1e-3 rho0`
    /// raised to `1/gamma`).
    #[inline(always)]
    pub fn density(&self, p: f64) -> f64 {
        let base = ((p - self.background) / self.p0 + 1.0).max(1e-3);
        let pow = if self.gamma == 1.0 {
            base
        } else {
            base.powf(1.0 / self.gamma)
        };
        self.rho0 * pow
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
    /// The box `[0, L)` and its periodic axes.
    pub geometry: PeriodicBox,
    /// The span of the neighbour search: [`Physics::geometry`] extended behind each wall
    /// by the wall thickness ([`crate::walls::extended_bounds`]); the same box without
    /// walls.
    pub search_box: PeriodicBox,
    /// The transport-velocity shift, if the scene asks for it.
    pub transport: Option<Transport>,
    /// Whether the fluid has a free surface (`fluid.region`): its summation density is
    /// kept at or above `rho0`.
    pub free_surface: bool,
    /// Monaghan's artificial viscosity `alpha` (0: none).
    pub artificial_viscosity: f64,
    /// The damping zone at the current time, if the scene has one.
    pub damping: Option<crate::damping::Damping>,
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
    ///
    /// # Errors
    /// When the scene's box is invalid (a validated scene's never is).
    pub fn from_scene(scene: &Scene) -> Result<Self, SphError> {
        let f = &scene.fluid;
        Ok(Self {
            dim: scene.dim(),
            kernel: QuinticKernel::new(scene.dim(), scene.h()),
            eos: TaitEos::of(f),
            viscosity: f.viscosity,
            sound_speed: f.sound_speed,
            body_force: scene.body_force.clone(),
            geometry: scene.geometry()?,
            search_box: if scene.walls.is_empty() {
                scene.geometry()?
            } else {
                let (lo, hi) = crate::walls::extended_bounds(scene);
                PeriodicBox::new(lo, hi, scene.periodic.clone())?
            },
            transport: scene.transport_velocity.as_ref().map(|tv| Transport {
                pressure: tv
                    .background_pressure
                    .unwrap_or(f.density * f.sound_speed * f.sound_speed),
                tau: tv.time_scale * scene.h() / f.sound_speed,
            }),
            free_surface: f.region.is_some(),
            artificial_viscosity: f.artificial_viscosity,
            damping: scene
                .damping
                .as_ref()
                .map(|z| crate::damping::Damping::new(z, &scene.box_size)),
        })
    }

    /// Body-force acceleration at position `x`, written into `out` (zero when none acts).
    #[inline]
    pub fn body_force_at<T: Real>(&self, x: &[T], out: &mut [T]) {
        match &self.body_force {
            None => out.fill(T::zero()),
            Some(f) => f.at(x, &self.geometry, out),
        }
    }

    /// Adds the damping zone's acceleration at position `x` and velocity `v` to `a`
    /// (nothing without a zone).
    #[inline]
    pub fn add_damping<T: Real>(&self, x: &[T], v: &[T], a: &mut [T]) {
        if let Some(d) = &self.damping {
            d.add(x, v, a);
        }
    }

    /// Kinematic viscosity `nu = eta / rho0`.
    pub fn kinematic_viscosity(&self) -> f64 {
        self.viscosity / self.eos.rho0
    }

    /// The time-step bound of eq. (17) of Bohaju et al. 2023 for the current maximum speed and acceleration.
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
            damping: self
                .damping
                .as_ref()
                .map_or(f64::INFINITY, |d| 0.5 / d.rate()),
        }
    }
}

/// The three terms of eq. (17) (with the dimensionally correct `sqrt(h/|a|)`, and the
/// acoustic term using `c0 + max|v|` as JAX-SPH does).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeStepBound {
    /// `0.25 h / (c0 + max|v|)`.
    pub acoustic: f64,
    /// `0.25 sqrt(h / max|a|)`.
    pub force: f64,
    /// `0.125 h^2 / nu`.
    pub viscous: f64,
    /// `0.5 / sigma_max` of a damping zone (infinite without one): not eq. (17), the
    /// explicit step's bound on a relaxation.
    pub damping: f64,
}

/// The term of eq. (17) that limits the time step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Limiter {
    /// `0.25 h / (c0 + max|v|)`.
    Acoustic,
    /// `0.25 sqrt(h / max|a|)`.
    Force,
    /// `0.125 h^2 / nu`.
    Viscous,
    /// `0.5 / sigma_max` of a damping zone.
    Damping,
}

impl std::fmt::Display for Limiter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Acoustic => "acoustic (0.25 h/(c0+|v|max))",
            Self::Force => "force (0.25 sqrt(h/|a|max))",
            Self::Viscous => "viscous (0.125 h^2/nu)",
            Self::Damping => "damping (0.5/damping.rate)",
        })
    }
}

impl TimeStepBound {
    /// The smallest of the terms and which one it is (the first of equals, in the order
    /// acoustic, force, viscous, damping).
    pub fn min(&self) -> (f64, Limiter) {
        let mut best = (self.acoustic, Limiter::Acoustic);
        if self.force < best.0 {
            best = (self.force, Limiter::Force);
        }
        if self.viscous < best.0 {
            best = (self.viscous, Limiter::Viscous);
        }
        if self.damping < best.0 {
            best = (self.damping, Limiter::Damping);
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
                region: None,
                artificial_viscosity: 0.0,
            },
            body_force: Some(BodyForce::ReversePoiseuille { magnitude: 1.0 }),
            walls: Vec::new(),
            initial_velocity: None,
            multi_resolution: None,
            transport_velocity: None,
            flow_control: None,
            damping: None,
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
            start: None,
            neighbor_skin: 0.3,
        }
    }

    #[test]
    fn eos_reference_values() {
        let p = Physics::from_scene(&rpf()).unwrap();
        assert_eq!(p.eos.p0, 100.0);
        assert_eq!(p.eos.pressure(1.0), 5.0);
        assert!((p.eos.pressure(1.01) - 6.0).abs() < 1e-12);
        for rho in [0.9, 1.0, 1.013] {
            assert!((p.eos.density(p.eos.pressure(rho)) - rho).abs() < 1e-12);
        }
        // gamma = 7: p0 = rho0 c0^2/7, and the sound speed at rho0 is c0
        let mut s = rpf();
        s.fluid.gamma = 7.0;
        let p = Physics::from_scene(&s).unwrap();
        let eps = 1e-7;
        let c2 = (p.eos.pressure(1.0 + eps) - p.eos.pressure(1.0 - eps)) / (2.0 * eps);
        assert!((c2 - 100.0).abs() < 1e-5, "{c2}");
        for rho in [0.9, 1.0, 1.013] {
            assert!((p.eos.density(p.eos.pressure(rho)) - rho).abs() < 1e-12);
        }
    }

    #[test]
    fn rpf_time_step_bound_matches_jax_sph() {
        // JAX-SPH's CFL bound gives 5.7e-4 for RPF at dx = 0.025 (|v|max = 1), docs/equations.md
        let p = Physics::from_scene(&rpf()).unwrap();
        let b = p.time_step_bound(1.0, 0.0);
        assert!((b.acoustic - 5.68e-4).abs() < 1e-6, "{b:?}");
        assert!((b.viscous - 7.8125e-4).abs() < 1e-9);
        assert_eq!(b.min(), (b.acoustic, Limiter::Acoustic));
        let mut thick = rpf();
        thick.fluid.viscosity = 10.0;
        let viscous = Physics::from_scene(&thick)
            .unwrap()
            .time_step_bound(1.0, 0.0);
        assert_eq!(viscous.min(), (viscous.viscous, Limiter::Viscous));
        let force = p.time_step_bound(0.0, 1e6);
        assert_eq!(force.min(), (force.force, Limiter::Force));
    }

    #[test]
    fn reverse_poiseuille_force_flips_above_mid_height() {
        let p = Physics::from_scene(&rpf()).unwrap();
        let mut f = [0.0; 2];
        p.body_force_at(&[0.3, 0.99], &mut f);
        assert_eq!(f, [1.0, 0.0]);
        p.body_force_at(&[0.3, 1.0], &mut f);
        assert_eq!(
            f,
            [1.0, 0.0],
            "y = 1 belongs to the lower half (JAX-SPH's convention)"
        );
        p.body_force_at(&[0.3, 1.01], &mut f);
        assert_eq!(f, [-1.0, 0.0]);
    }
}
