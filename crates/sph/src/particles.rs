//! Host-side particle sets: initial lattices and snapshots of a running simulation.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use mrflow_graphs::BodyForce;

use crate::scene::{InitialVelocity, Scene};

/// Displaces every particle of a lattice by a uniform random offset in
/// `[-a, a] spacing(i)` per axis, `a = scene.position_noise`, seeded by `scene.seed`
/// (particle by particle, axis by axis), and wraps the result into the periodic box; a
/// site the offset would move into a body stays where it was. Both solvers start from it:
/// `spacing(i)` is `dx`, or `2 dx` for coarse particles.
pub fn jitter(scene: &Scene, positions: &mut [f64], spacing: impl Fn(usize) -> f64) {
    if scene.position_noise <= 0.0 {
        return;
    }
    let dim = scene.dim();
    let Ok(geometry) = scene.geometry() else {
        return;
    };
    let mut rng = ChaCha8Rng::seed_from_u64(scene.seed);
    let mut site = vec![0.0; dim];
    for (i, x) in positions.chunks_exact_mut(dim).enumerate() {
        site.copy_from_slice(x);
        let a = scene.position_noise * spacing(i);
        for c in x.iter_mut() {
            *c += rng.random_range(-a..=a);
        }
        geometry.wrap(x);
        if scene.is_solid(x) {
            x.copy_from_slice(&site);
        }
    }
}

/// Displaces every particle by Gaussian noise of standard deviation `std` per axis (length
/// units), seeded by `seed` (particle by particle, axis by axis, Box-Muller on ChaCha8),
/// and wraps the result into the periodic box: the random start of a relaxation
/// ([`crate::scene::Start::Relaxed`]).
pub fn gaussian_jitter(scene: &Scene, positions: &mut [f64], std: f64, seed: u64) {
    let dim = scene.dim();
    let Ok(geometry) = scene.geometry() else {
        return;
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for x in positions.chunks_exact_mut(dim) {
        for c in x.iter_mut() {
            // Box-Muller: u1 in (0, 1] keeps the logarithm finite
            let u1: f64 = 1.0 - rng.random::<f64>();
            let u2: f64 = rng.random();
            let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
            *c += std * z;
        }
        geometry.wrap(x);
    }
}

/// Sets the scene's initial velocity field (zero when it has none) and, where the field
/// comes with a pressure, the matching compression of the lattice. Both solvers start
/// from it.
///
/// The Taylor-Green vortex's pressure `p = -rho0 U^2/4 (cos 4 pi x + cos 4 pi y)` is set
/// by compressing the lattice: with summation density the pressure is a function of the
/// positions, and `rho/rho0 - 1 = p/(rho0 c0^2) = -div xi` for the displacement
/// `xi_k = L_k U^2/(16 pi c0^2) sin(4 pi x_k/L_k)`. Without it the run starts out of
/// equilibrium and sheds the difference as sound.
pub fn initial_velocity(scene: &Scene, positions: &mut [f64], velocities: &mut [f64]) {
    velocities.fill(0.0);
    let Some(InitialVelocity::TaylorGreen { amplitude }) = &scene.initial_velocity else {
        return;
    };
    let dim = scene.dim();
    let c0 = scene.fluid.sound_speed;
    let eps = amplitude * amplitude / (4.0 * c0 * c0);
    let tau = 2.0 * std::f64::consts::PI;
    for (x, v) in positions
        .chunks_exact_mut(dim)
        .zip(velocities.chunks_exact_mut(dim))
    {
        for (k, xk) in x.iter_mut().enumerate().take(2) {
            let l = scene.box_size[k];
            *xk += l * eps / (2.0 * tau) * (2.0 * tau * *xk / l).sin();
        }
        let u = crate::analytic::taylor_green_velocity(
            x[0] / scene.box_size[0],
            x[1] / scene.box_size[1],
            0.0,
            *amplitude,
            0.0,
        );
        v[..2].copy_from_slice(&u);
    }
}

/// Positions, velocities and masses of `n` particles in `dim` dimensions, row-major
/// (`positions[i * dim + k]` is coordinate `k` of particle `i`).
#[derive(Clone, Debug, PartialEq)]
pub struct Particles {
    /// Spatial dimension.
    pub dim: usize,
    /// `[n * dim]` positions.
    pub positions: Vec<f64>,
    /// `[n * dim]` velocities.
    pub velocities: Vec<f64>,
    /// `[n]` masses.
    pub mass: Vec<f64>,
}

impl Particles {
    /// Particles on the square (cubic) lattice of spacing `dx` filling the box (or the
    /// fluid's region), at cell centres `(i + 1/2) dx`, with mass `rho0 dx^dim` and the
    /// scene's initial velocity. A free surface under a constant body force `g` starts in
    /// hydrostatic balance instead: particle `i` has mass `rho(p_i) dx^dim`, the density the
    /// equation of state gives the pressure `p_i = rho0 g . (x_i - s)`, `s` the region's
    /// corner the force points away from (its top under gravity), so that summation finds
    /// the weight of the fluid above from the start.
    pub fn lattice(scene: &Scene) -> Self {
        let dim = scene.dim();
        let mut positions = scene.fluid_sites();
        let n = positions.len() / dim;
        jitter(scene, &mut positions, |_| scene.dx);
        let mut velocities = vec![0.0; n * dim];
        initial_velocity(scene, &mut positions, &mut velocities);
        let cell = scene.dx.powi(dim as i32);
        let mass = match (&scene.fluid.region, &scene.body_force) {
            (Some(region), Some(BodyForce::Constant { acceleration: g })) => {
                let eos = crate::physics::TaitEos::of(&scene.fluid);
                let rho0 = scene.fluid.density;
                positions
                    .chunks_exact(dim)
                    .map(|x| {
                        let p: f64 = (0..dim)
                            .map(|k| {
                                let s = if g[k] < 0.0 {
                                    region.hi[k]
                                } else {
                                    region.lo[k]
                                };
                                rho0 * g[k] * (x[k] - s)
                            })
                            .sum();
                        eos.density(p.max(0.0)) * cell
                    })
                    .collect()
            }
            _ => vec![scene.fluid.density * cell; n],
        };
        Self {
            dim,
            positions,
            velocities,
            mass,
        }
    }

    /// The lattice of [`Particles::lattice`] without its jitter and at rest: the sites
    /// `(i + 1/2) dx`.
    pub fn sites(scene: &Scene) -> Self {
        let mut bare = scene.clone();
        bare.position_noise = 0.0;
        bare.initial_velocity = None;
        Self::lattice(&bare)
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.mass.len()
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.mass.is_empty()
    }

    /// Total mass.
    pub fn total_mass(&self) -> f64 {
        self.mass.iter().sum()
    }

    /// Total momentum, one component per axis.
    pub fn momentum(&self) -> Vec<f64> {
        let mut p = vec![0.0; self.dim];
        for (i, m) in self.mass.iter().enumerate() {
            for (k, pk) in p.iter_mut().enumerate() {
                *pk += m * self.velocities[i * self.dim + k];
            }
        }
        p
    }

    /// Mass-weighted mean kinetic energy per unit mass, `sum m |v|^2 / (2 sum m)`.
    pub fn mean_kinetic_energy(&self) -> f64 {
        let e: f64 = self
            .mass
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let v = &self.velocities[i * self.dim..(i + 1) * self.dim];
                0.5 * m * v.iter().map(|x| x * x).sum::<f64>()
            })
            .sum();
        e / self.total_mass()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn rpf_lattice_has_3200_particles_inside_the_box() {
        let text = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/scenes/rpf2d.yaml"),
        )
        .unwrap();
        let s = Scene::from_yaml(&text, Path::new("rpf2d.yaml"), &[]).unwrap();
        let p = Particles::lattice(&s);
        assert_eq!(p.len(), 3200);
        assert!((p.total_mass() - 2.0).abs() < 1e-12);
        for i in 0..p.len() {
            assert!(p.positions[2 * i] > 0.0 && p.positions[2 * i] < 1.0);
            assert!(p.positions[2 * i + 1] > 0.0 && p.positions[2 * i + 1] < 2.0);
        }
        assert_eq!(p.mean_kinetic_energy(), 0.0);
    }

    #[test]
    fn gaussian_jitter_has_the_asked_spread_and_is_seeded() {
        let text = "name: n\nbox: [1.0, 1.0]\nperiodic: [true, true]\ndx: 0.02\n\
                    fluid: { density: 1.0, viscosity: 0.1, sound_speed: 10.0 }\n\
                    t_end: 1.0\noutput: { every: 1 }\n";
        let s = Scene::from_yaml(text, Path::new("n.yaml"), &[]).unwrap();
        let sites = Particles::sites(&s);
        let jittered = |seed| {
            let mut x = sites.positions.clone();
            gaussian_jitter(&s, &mut x, 0.005, seed);
            x
        };
        let (a, b, c) = (jittered(3), jittered(3), jittered(4));
        assert_eq!(a, b, "same seed, same noise");
        assert_ne!(a, c);
        // 5000 displacements (minimum image): mean 0 and std 0.005 within 4 standard errors
        let d: Vec<f64> = a
            .iter()
            .zip(&sites.positions)
            .map(|(x, x0)| {
                let d = x - x0;
                d - d.round()
            })
            .collect();
        let n = d.len() as f64;
        let mean = d.iter().sum::<f64>() / n;
        let std = (d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!(mean.abs() < 4.0 * 0.005 / n.sqrt(), "mean {mean}");
        assert!(
            (std / 0.005 - 1.0).abs() < 4.0 / (2.0 * n).sqrt(),
            "std {std}"
        );
        assert!(a.iter().all(|x| (0.0..1.0).contains(x)));
    }

    #[test]
    fn position_noise_is_bounded_seeded_and_stays_in_the_box() {
        let text = "name: n\nbox: [1.0, 1.0]\nperiodic: [true, true]\ndx: 0.1\n\
                    fluid: { density: 1.0, viscosity: 0.1, sound_speed: 10.0 }\n\
                    t_end: 1.0\noutput: { every: 1 }\nposition_noise: 0.3\nseed: 7\n";
        let s = Scene::from_yaml(text, Path::new("n.yaml"), &[]).unwrap();
        let mut plain = s.clone();
        plain.position_noise = 0.0;
        let (a, b, c) = (
            Particles::lattice(&s),
            Particles::lattice(&s),
            Particles::lattice(&plain),
        );
        assert_eq!(a, b, "same seed, same noise");
        let mut moved = 0;
        for (x, x0) in a.positions.iter().zip(&c.positions) {
            assert!((0.0..=1.0).contains(x));
            let mut d = (x - x0).abs();
            d = d.min(1.0 - d); // across the periodic face
            assert!(d <= 0.3 * 0.1 + 1e-12, "{x} vs {x0}");
            moved += (d > 0.0) as usize;
        }
        assert!(moved > a.positions.len() * 9 / 10);
        let mut other = s.clone();
        other.seed = 8;
        assert_ne!(Particles::lattice(&other).positions, a.positions);
    }
}
