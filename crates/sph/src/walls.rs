//! Solid walls by the generalised wall boundary condition of Adami, Hu & Adams (2012, JCP
//! 231:7057): layers of wall particles on the fluid's lattice behind each wall, as many as
//! fill the kernel support, whose pressure is extrapolated from the fluid (with the body
//! force) and whose velocity is set so that the no-slip condition holds at the wall
//! surface; a free-slip wall exerts pressure only.
//!
//! The fluid fills `[0, L_k)` on every axis as before; a wall on the low (high) side of a
//! non-periodic axis `k` is the slab `[-t, 0)` (`[L_k, L_k + t)`) of thickness `t = n dx`,
//! `n = ceil(3h / dx)` layers, filled with particles at the lattice's cell centres, corners
//! where two walls meet included. The wall surface is the box face, half a spacing from the
//! first fluid and the first wall particles. Wall particles never move: a wall's velocity
//! (a lid) is tangential, so the wall slides along itself and only the boundary condition
//! sees it.
//!
//! The force loop ([`crate::forces::evaluate_with_walls`] with a
//! [`crate::forces::WallState`]) evaluates, for each wall particle `w` from its fluid
//! neighbours `f`,
//! `p_w = [sum_f p_f W_wf + sum_f rho_f (g_f - a_w) . (x_w - x_f) W_wf] / sum_f W_wf`
//! (`a_w = 0`: walls are at rest or slide at constant speed), its density from the
//! inverse equation of state, and the velocity the fluid's viscous term sees,
//! `v_w = 2 u_wall - sum_f v_f W_wf / sum_f W_wf`. Fluid densities (summation) include the
//! wall particles, so a particle at the wall has full support.

use crate::kernel::quintic::SUPPORT;
use crate::scene::{Scene, Side, Slip, Wall};

/// Wall particles behind a scene's walls (the tail of the solver's particle arrays).
#[derive(Clone, Debug, PartialEq)]
pub struct WallParticles {
    /// Spatial dimension.
    pub dim: usize,
    /// `[n * dim]` positions, outside the fluid's box `[0, L)` on a walled side.
    pub positions: Vec<f64>,
    /// `[n * dim]` the velocity of the wall each particle belongs to (what the boundary
    /// condition imposes; the particles themselves stay where they are).
    pub velocity: Vec<f64>,
    /// `[n]` whether the particle's wall is no-slip.
    pub no_slip: Vec<bool>,
    /// `[n]` the index in `scene.walls` of the particle's wall.
    pub wall: Vec<usize>,
    /// The mass of every wall particle, `rho0 dx^dim` as the fluid's.
    pub mass: f64,
}

impl WallParticles {
    /// Number of wall particles.
    pub fn len(&self) -> usize {
        self.no_slip.len()
    }

    /// True when the scene has no walls.
    pub fn is_empty(&self) -> bool {
        self.no_slip.is_empty()
    }

    /// The number of walls the particles belong to (one more than the largest index in
    /// [`WallParticles::wall`]; 0 without walls).
    pub fn walls(&self) -> usize {
        self.wall.iter().max().map_or(0, |&k| k + 1)
    }

    /// The largest wall speed (0 without walls), for the time-step bound.
    pub fn max_speed(&self) -> f64 {
        crate::forces::max_norm(&self.velocity, self.dim)
    }

    /// The wall particles of `scene` (none when it has no walls): every site of the
    /// lattice extended by [`layers`] cells behind each wall that lies outside the fluid's
    /// box. A site behind two walls (a corner) belongs to the one listed first.
    pub fn of(scene: &Scene) -> Self {
        let dim = scene.dim();
        let dx = scene.dx;
        let counts = scene.lattice_counts();
        let n = layers(scene) as i64;
        let (lo, hi) = index_range(scene, n);
        let mut out = Self {
            dim,
            positions: Vec::new(),
            velocity: Vec::new(),
            no_slip: Vec::new(),
            wall: Vec::new(),
            mass: scene.fluid.density * dx.powi(dim as i32),
        };
        if scene.walls.is_empty() {
            return out;
        }
        let thickness = n as f64 * dx;
        let mut index = lo.clone();
        let mut x = vec![0.0; dim];
        loop {
            for (xk, &i) in x.iter_mut().zip(&index) {
                *xk = (i as f64 + 0.5) * dx;
            }
            let holds = |w: &Wall| match w {
                Wall::Side { axis, side, .. } => match side {
                    Side::Low => index[*axis] < 0,
                    Side::High => index[*axis] >= counts[*axis] as i64,
                },
                // a body: the shell of the wall thickness under its surface
                body => body.depth(&x).is_some_and(|d| d <= thickness),
            };
            if let Some((k, wall)) = scene.walls.iter().enumerate().find(|(_, w)| holds(w)) {
                out.positions.extend_from_slice(&x);
                let v = wall.velocity(dim);
                out.velocity.extend_from_slice(&v);
                out.no_slip.push(wall.slip() == Slip::NoSlip);
                out.wall.push(k);
            }
            // odometer over the extended lattice, last axis fastest
            let mut k = dim;
            loop {
                if k == 0 {
                    return out;
                }
                k -= 1;
                index[k] += 1;
                if index[k] < hi[k] {
                    break;
                }
                index[k] = lo[k];
            }
        }
    }
}

/// Wall layers behind each wall: `ceil(3h / dx)`, so that a fluid particle at the wall
/// sees a full kernel support (3 for `h = dx`). In dual resolution the wall particles are
/// fine and a coarse particle meets them with the pair's `h_ij = 1.5 h`:
/// `ceil(4.5 h / dx)` (5 for `h = dx`).
pub fn layers(scene: &Scene) -> usize {
    let reach = if scene.multi_resolution.is_some() {
        1.5
    } else {
        1.0
    };
    // the small tolerance keeps 3h = 3 dx at three layers despite rounding
    ((reach * SUPPORT * scene.h() / scene.dx) - 1e-9)
        .ceil()
        .max(1.0) as usize
}

/// Lattice index range `[lo, hi)` per axis of the fluid box extended by `n` cells behind
/// each wall.
fn index_range(scene: &Scene, n: i64) -> (Vec<i64>, Vec<i64>) {
    let counts = scene.lattice_counts();
    let mut lo = vec![0i64; scene.dim()];
    let mut hi: Vec<i64> = counts.iter().map(|&c| c as i64).collect();
    for w in &scene.walls {
        if let Wall::Side { axis, side, .. } = w {
            match side {
                Side::Low => lo[*axis] = -n,
                Side::High => hi[*axis] = counts[*axis] as i64 + n,
            }
        }
    }
    (lo, hi)
}

/// The box the solver's neighbour search spans: the fluid's `[0, L)` extended by the
/// wall thickness behind each wall.
pub fn extended_bounds(scene: &Scene) -> (Vec<f64>, Vec<f64>) {
    let (lo, hi) = index_range(scene, layers(scene) as i64);
    let to = |v: Vec<i64>| v.into_iter().map(|i| i as f64 * scene.dx).collect();
    (to(lo), to(hi))
}

/// [`first_escaped`] as the run's error: [`SphError::Escaped`](crate::SphError::Escaped)
/// at `step` and `time` naming the first fluid particle through a wall, the wall and
/// where the particle is.
///
/// # Errors
/// When a fluid particle of `positions` lies inside a wall.
pub fn check_escaped(
    scene: &Scene,
    positions: &[f64],
    step: u64,
    time: f64,
) -> Result<(), crate::SphError> {
    let dim = scene.dim();
    match first_escaped(scene, positions) {
        None => Ok(()),
        Some((particle, wall)) => Err(crate::SphError::Escaped {
            step,
            time,
            particle,
            wall,
            position: positions[particle * dim..(particle + 1) * dim].to_vec(),
        }),
    }
}

/// The first fluid particle (of `positions`, `[n * dim]`) that has gone through a wall of
/// `scene`, and the index of that wall: more than [`ESCAPE_DEPTH`] spacings behind its
/// surface ([`Wall::penetration`]).
pub fn first_escaped(scene: &Scene, positions: &[f64]) -> Option<(usize, usize)> {
    let dim = scene.dim();
    let margin = ESCAPE_DEPTH * scene.dx;
    positions.chunks_exact(dim).enumerate().find_map(|(i, x)| {
        scene
            .walls
            .iter()
            .position(|w| {
                w.penetration(x, &scene.box_size)
                    .is_some_and(|d| d > margin)
            })
            .map(|k| (i, k))
    })
}

/// How far behind a wall's surface, in spacings, a fluid particle has gone through it:
/// half a spacing, where the first row of wall particles sits. A fluid particle's centre
/// rests half a spacing in front of the surface; one pressed against the wall (a jet on
/// the floor of a dam break) may cross the surface by a little and is pushed back, while
/// one at the wall particles' row has gone through the wall.
pub const ESCAPE_DEPTH: f64 = 0.5;

#[cfg(test)]
mod tests {
    use super::*;
    fn channel(extra: &str) -> Scene {
        Scene::from_yaml(
            &channel_text(extra),
            std::path::Path::new("channel.yaml"),
            &[],
        )
        .unwrap()
    }

    fn channel_text(extra: &str) -> String {
        format!(
            r#"
name: channel
box: [0.5, 1.0]
periodic: [true, false]
dx: 0.05
fluid: {{density: 1.0, viscosity: 0.1, sound_speed: 10.0}}
walls:
  - {{kind: side, axis: 1, side: low}}
  - {{kind: side, axis: 1, side: high, velocity: [1.0, 0.0]}}
t_end: 1.0
output: {{every: 10}}
{extra}"#
        )
    }

    #[test]
    fn a_channel_has_three_layers_on_each_wall_outside_the_fluid() {
        let s = channel("");
        assert_eq!(layers(&s), 3);
        let w = WallParticles::of(&s);
        assert_eq!(w.len(), 2 * 3 * 10);
        assert!((w.mass - 0.0025).abs() < 1e-15);
        let (mut low, mut high) = (0, 0);
        for (i, x) in w.positions.chunks_exact(2).enumerate() {
            assert!(x[0] > 0.0 && x[0] < 0.5, "{x:?}");
            // on the lattice: y = (j + 1/2) dx, behind a face
            let j = x[1] / 0.05 - 0.5;
            assert!((j - j.round()).abs() < 1e-9, "{x:?}");
            if x[1] < 0.0 {
                low += 1;
                assert!(x[1] > -0.15 && w.wall[i] == 0 && w.velocity[2 * i] == 0.0);
            } else {
                high += 1;
                assert!(x[1] > 1.0 && x[1] < 1.15 && w.wall[i] == 1);
                assert_eq!(&w.velocity[2 * i..2 * i + 2], &[1.0, 0.0]);
            }
            assert!(w.no_slip[i]);
        }
        assert_eq!((low, high), (30, 30));
        assert!((w.max_speed() - 1.0).abs() < 1e-15);
        let (lo, hi) = extended_bounds(&s);
        assert_eq!(lo, vec![0.0, -3.0 * 0.05]);
        assert!((hi[0] - 0.5).abs() < 1e-12 && (hi[1] - 1.15).abs() < 1e-12);
    }

    #[test]
    fn a_closed_box_fills_its_corners_and_gives_them_to_the_first_wall() {
        let s = Scene::from_yaml(
            r#"
name: cavity
box: [0.5, 0.5]
periodic: [false, false]
dx: 0.05
fluid: {density: 1.0, viscosity: 0.01, sound_speed: 10.0}
walls:
  - {kind: side, axis: 1, side: high, velocity: [1.0, 0.0]}
  - {kind: side, axis: 0, side: low}
  - {kind: side, axis: 0, side: high}
  - {kind: side, axis: 1, side: low}
t_end: 1.0
output: {every: 10}
"#,
            std::path::Path::new("cavity.yaml"),
            &[],
        )
        .unwrap();
        let w = WallParticles::of(&s);
        // the 16 x 16 extended lattice less the 10 x 10 fluid
        assert_eq!(w.len(), 16 * 16 - 10 * 10);
        let lid = w.wall.iter().filter(|&&k| k == 0).count();
        // the lid spans the top three rows, corners included
        assert_eq!(lid, 3 * 16);
        for (i, x) in w.positions.chunks_exact(2).enumerate() {
            let inside = |c: f64| (0.0..0.5).contains(&c);
            assert!(!(inside(x[0]) && inside(x[1])), "{x:?} is in the fluid");
            assert_eq!(w.wall[i] == 0, x[1] > 0.5, "{x:?}");
        }
    }

    #[test]
    fn bad_walls_are_refused_naming_the_key() {
        let text = channel_text("");
        for (ov, key, words) in [
            ("periodic=[true, true]", "walls[0].axis", "periodic"),
            (
                "walls=[{kind: side, axis: 2, side: low}]",
                "walls[0].axis",
                "axes",
            ),
            (
                "walls=[{kind: side, axis: 1, side: low}, {kind: side, axis: 1, side: low}]",
                "walls[1].side",
                "already",
            ),
            (
                "walls=[{kind: side, axis: 1, side: low, velocity: [0.0, 1.0]}]",
                "walls[0].velocity",
                "normal",
            ),
            (
                "walls=[{kind: side, axis: 1, side: high, velocity: [1.5, 0.0]}]",
                "walls[0].velocity",
                "sound_speed >= 15",
            ),
            (
                "walls=[{kind: side, axis: 1, side: low, velocity: [1.0]}]",
                "walls[0].velocity",
                "components",
            ),
            ("start={kind: relaxed}", "start.kind", "lattice"),
        ] {
            let e = Scene::from_yaml(&text, std::path::Path::new("c.yaml"), &[ov.to_string()])
                .unwrap_err();
            let msg = e.to_string();
            assert!(
                matches!(&e, crate::SphError::Config(mrflow_io::ConfigError::Value { key: k, .. }) if k == key),
                "{ov}: {msg}"
            );
            assert!(msg.contains(words) && msg.contains("c.yaml"), "{ov}: {msg}");
        }
    }

    #[test]
    fn a_particle_past_a_wall_surface_is_found() {
        let s = channel("");
        let mut x = vec![0.1, 0.5, 0.2, 0.01, 0.3, 0.99];
        assert_eq!(first_escaped(&s, &x), None);
        // behind the surface by less than half a spacing (dx = 0.05): pressed, not through
        x[3] = -0.024;
        assert_eq!(first_escaped(&s, &x), None);
        x[3] = -0.026;
        assert_eq!(first_escaped(&s, &x), Some((1, 0)));
        x[3] = 0.5;
        x[5] = 1.0 + 0.026;
        assert_eq!(first_escaped(&s, &x), Some((2, 1)));
    }

    /// Euclidean distance between two points.
    fn distance(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(p, q)| (p - q) * (p - q))
            .sum::<f64>()
            .sqrt()
    }

    /// A block's wall particles fill the shell of three spacings under its faces (all of a
    /// block up to six spacings thick), its other sites are neither wall nor fluid, and a
    /// block outside the box or thinner than 4 dx is refused naming the key.
    #[test]
    fn a_block_holds_the_sites_of_its_shell() {
        let text = |lo: &str, hi: &str| {
            format!(
                "name: block\nbox: [1.0, 1.0]\nperiodic: [true, true]\ndx: 0.05\n\
                 fluid: {{density: 1.0, viscosity: 0.1, sound_speed: 10.0}}\n\
                 walls: [{{kind: block, lo: {lo}, hi: {hi}}}]\nt_end: 1.0\n\
                 output: {{every: 10}}\n"
            )
        };
        let load = |lo: &str, hi: &str| {
            Scene::from_yaml(&text(lo, hi), std::path::Path::new("block.yaml"), &[])
        };
        // 0.2..0.8 x 0.3..0.7: 12 x 8 sites, of which the inner 6 x 2 lie deeper than 3 dx
        let s = load("[0.2, 0.3]", "[0.8, 0.7]").unwrap();
        let w = WallParticles::of(&s);
        assert_eq!(w.len(), 12 * 8 - 6 * 2);
        assert_eq!(s.fluid_sites().len() / 2, 400 - 12 * 8);
        let inside = |x: &[f64]| (0.2..0.8).contains(&x[0]) && (0.3..0.7).contains(&x[1]);
        assert!(w.positions.chunks_exact(2).all(inside));
        assert!(!s.fluid_sites().chunks_exact(2).any(inside));
        for (lo, hi, key) in [
            ("[0.2, 0.3]", "[0.3, 0.7]", "walls[0].hi"),
            ("[-0.1, 0.3]", "[0.8, 0.7]", "walls[0].lo"),
            ("[0.2, 0.3]", "[0.8]", "walls[0].hi"),
        ] {
            let e = load(lo, hi).unwrap_err();
            assert!(
                matches!(&e, crate::SphError::Config(mrflow_io::ConfigError::Value { key: k, .. }) if k == key),
                "{lo} {hi}: {e}"
            );
            assert!(e.to_string().contains("block.yaml"), "{e}");
        }
    }

    /// A periodic box with a disc of radius `radius` at (0.5, 0.45), dx = 0.05.
    fn disc(radius: f64, extra: &str) -> Result<Scene, crate::SphError> {
        let text = format!(
            r#"
name: disc
box: [1.0, 1.0]
periodic: [true, true]
dx: 0.05
fluid: {{density: 1.0, viscosity: 0.1, sound_speed: 10.0}}
walls:
  - {{kind: disc, centre: [0.5, 0.45], radius: {radius}}}
t_end: 1.0
output: {{every: 10}}
{extra}"#
        );
        Scene::from_yaml(&text, std::path::Path::new("disc.yaml"), &[])
    }

    /// The disc's wall particles are the lattice sites in the shell of three spacings under
    /// its surface, the fluid's are those outside it, and together with the disc's core
    /// they are the whole lattice once each; a disc thinner than the shell is solid.
    #[test]
    fn a_disc_holds_the_sites_of_its_shell_and_the_fluid_those_outside() {
        let s = disc(0.3, "").unwrap();
        let w = WallParticles::of(&s);
        let fluid = s.fluid_sites();
        let centre = [0.5, 0.45];
        let r = |x: &[f64]| distance(x, &centre);
        assert!(
            w.positions
                .chunks_exact(2)
                .all(|x| r(x) < 0.3 && r(x) >= 0.15 - 1e-12)
        );
        assert!(fluid.chunks_exact(2).all(|x| r(x) >= 0.3));
        let lattice: Vec<f64> = (0..400)
            .flat_map(|k| {
                [
                    (k / 20) as f64 * 0.05 + 0.025,
                    (k % 20) as f64 * 0.05 + 0.025,
                ]
            })
            .collect();
        let core = lattice.chunks_exact(2).filter(|x| r(x) < 0.15).count();
        assert_eq!(fluid.len() / 2 + w.len() + core, 400);
        // the count of sites inside the disc approximates its area
        let solid = 400 - fluid.len() / 2;
        let area = std::f64::consts::PI * 0.09 / 0.0025;
        assert!(
            (solid as f64 - area).abs() < 0.05 * area,
            "{solid} vs {area}"
        );
        assert!(w.no_slip.iter().all(|&b| b) && w.wall.iter().all(|&k| k == 0));
        assert!(w.velocity.iter().all(|&v| v == 0.0));
        // a small disc is solid: all its sites are wall particles
        let s = disc(0.12, "").unwrap();
        let w = WallParticles::of(&s);
        let inside = lattice.chunks_exact(2).filter(|x| r(x) < 0.12).count();
        assert_eq!(w.len(), inside);
        // the jitter never moves a fluid particle into the disc
        let s = disc(0.3, "position_noise: 0.45").unwrap();
        let p = crate::Particles::lattice(&s);
        assert_eq!(p.len(), fluid.len() / 2);
        assert_eq!(first_escaped(&s, &p.positions), None);
        let mut x = p.positions.clone();
        x[2 * 7..2 * 7 + 2].copy_from_slice(&[0.5, 0.2]);
        assert_eq!(first_escaped(&s, &x), Some((7, 0)));
    }

    #[test]
    fn a_disc_outside_the_box_or_too_small_is_refused_naming_the_key() {
        for (radius, extra, key, words) in [
            (0.5, "", "walls[0].centre", "inside the box"),
            (0.08, "", "walls[0].radius", "too few wall particles"),
            (-0.1, "", "walls[0].radius", "> 0"),
        ] {
            let e = disc(radius, extra).unwrap_err();
            let msg = e.to_string();
            assert!(
                matches!(&e, crate::SphError::Config(mrflow_io::ConfigError::Value { key: k, .. }) if k == key),
                "{radius}: {msg}"
            );
            assert!(
                msg.contains(words) && msg.contains("disc.yaml"),
                "{radius}: {msg}"
            );
        }
    }
}

#[cfg(test)]
mod flows {
    //! The boundary condition against analytic flows between plates.
    use super::*;
    use crate::analytic::{channel_poiseuille_ux, couette_ux};
    use crate::{Simulation, SphError};

    fn scene(text: &str, overrides: &[&str]) -> Scene {
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        Scene::from_yaml(text, std::path::Path::new("walls.yaml"), &o)
            .unwrap_or_else(|e| panic!("{e}"))
    }

    const CHANNEL: &str = r#"
name: channel
box: [0.4, 1.0]
periodic: [true, false]
dx: 0.05
fluid: {density: 1.0, viscosity: 0.1, sound_speed: 10.0}
body_force: {kind: constant, acceleration: [0.8, 0.0]}
walls:
  - {kind: side, axis: 1, side: low}
  - {kind: side, axis: 1, side: high}
t_end: 1.0
output: {every: 100}
"#;

    fn run(scene: &Scene) -> Simulation {
        let mut sim = Simulation::new(scene, &burn::tensor::Device::default()).unwrap();
        while !sim.finished() {
            sim.advance().unwrap();
        }
        sim
    }

    /// The RMS and largest difference of the particles' `u_x` from `exact(y)` over the
    /// largest `|exact|`, and the largest `|u_y|` over the same.
    fn profile_error(sim: &Simulation, exact: impl Fn(f64) -> f64) -> (f64, f64, f64) {
        let p = sim.particles().unwrap();
        let d = p.dim;
        let (mut se, mut max, mut peak, mut cross) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for (x, v) in p
            .positions
            .chunks_exact(d)
            .zip(p.velocities.chunks_exact(d))
        {
            let u = exact(x[1]);
            se += (v[0] - u).powi(2);
            max = max.max((v[0] - u).abs());
            peak = peak.max(u.abs());
            cross = cross.max(v[1].abs());
        }
        let rms = (se / p.len() as f64).sqrt();
        (rms / peak, max / peak, cross / peak)
    }

    #[test]
    fn a_fluid_at_rest_between_walls_feels_no_force() {
        let mut s = scene(CHANNEL, &[]);
        s.body_force = None;
        let mut sim = Simulation::new(&s, &burn::tensor::Device::default()).unwrap();
        let e = sim.evaluate().unwrap();
        // the walls complete every support: the lattice's density everywhere, no force
        let rho0 = e.density[0];
        for (i, r) in e.density.iter().enumerate() {
            assert!((r - rho0).abs() < 1e-12, "particle {i}: {r} against {rho0}");
        }
        let a = e.acceleration.iter().fold(0.0f64, |m, a| m.max(a.abs()));
        assert!(a < 1e-10, "{a}");
    }

    #[test]
    fn poiseuille_flow_between_no_slip_walls_follows_the_series() {
        let s = scene(CHANNEL, &[]);
        let sim = run(&s);
        let (rms, max, cross) =
            profile_error(&sim, |y| channel_poiseuille_ux(y, sim.time, 0.8, 0.1, 1.0));
        eprintln!(
            "poiseuille 2D dx 0.05 t {}: rms {rms:.2e} max {max:.2e} cross {cross:.2e}",
            sim.time
        );
        assert!(
            rms < 0.006 && max < 0.012 && cross < 1e-3,
            "{rms} {max} {cross}"
        );
    }

    /// A block across the whole channel floor is a wall: Poiseuille flow between its top
    /// face and the upper wall follows the series of a channel of height 0.8, as close as
    /// two side walls do (measured rms 4.9e-3, max 7.3e-3 of the peak; 3.3e-3 and 5.9e-3
    /// between side walls 1.0 apart).
    #[test]
    fn poiseuille_flow_over_a_block_follows_the_series() {
        let s = scene(
            CHANNEL,
            &[
                "walls=[{kind: side, axis: 1, side: high}, {kind: block, lo: [0.0, 0.0], hi: [0.4, 0.2]}]",
            ],
        );
        let sim = run(&s);
        let (rms, max, cross) = profile_error(&sim, |y| {
            channel_poiseuille_ux(y - 0.2, sim.time, 0.8, 0.1, 0.8)
        });
        eprintln!(
            "poiseuille over a block, dx 0.05 t {}: rms {rms:.2e} max {max:.2e} cross {cross:.2e}",
            sim.time
        );
        assert!(
            rms < 0.006 && max < 0.012 && cross < 1e-3,
            "{rms} {max} {cross}"
        );
    }

    #[test]
    fn poiseuille_flow_in_3d_follows_the_series() {
        let s = scene(
            CHANNEL,
            &[
                "box=[0.7, 1.0, 0.7]",
                "periodic=[true, false, true]",
                "dx=0.1",
                "body_force.acceleration=[0.8, 0.0, 0.0]",
            ],
        );
        let sim = run(&s);
        let (rms, max, cross) =
            profile_error(&sim, |y| channel_poiseuille_ux(y, sim.time, 0.8, 0.1, 1.0));
        eprintln!(
            "poiseuille 3D dx 0.1 t {}: rms {rms:.2e} max {max:.2e} cross {cross:.2e}",
            sim.time
        );
        assert!(
            rms < 0.02 && max < 0.04 && cross < 1e-3,
            "{rms} {max} {cross}"
        );
    }

    #[test]
    fn couette_flow_under_a_sliding_lid_follows_the_series() {
        let mut s = scene(CHANNEL, &[]);
        s.body_force = None;
        if let Wall::Side { velocity, .. } = &mut s.walls[1] {
            *velocity = Some(vec![1.0, 0.0]);
        }
        let sim = run(&s);
        let (rms, max, cross) = profile_error(&sim, |y| couette_ux(y, sim.time, 1.0, 0.1, 1.0));
        eprintln!(
            "couette dx 0.05 t {}: rms {rms:.2e} max {max:.2e} cross {cross:.2e}",
            sim.time
        );
        assert!(
            rms < 0.003 && max < 0.005 && cross < 1e-3,
            "{rms} {max} {cross}"
        );
    }

    #[test]
    fn between_free_slip_walls_the_body_force_accelerates_the_fluid_uniformly() {
        let mut s = scene(CHANNEL, &["t_end=0.5"]);
        for w in &mut s.walls {
            if let Wall::Side { slip, .. } = w {
                *slip = Slip::FreeSlip;
            }
        }
        let sim = run(&s);
        let (rms, max, cross) = profile_error(&sim, |_| 0.8 * sim.time);
        eprintln!(
            "free slip t {}: rms {rms:.2e} max {max:.2e} cross {cross:.2e}",
            sim.time
        );
        assert!(max < 1e-3 && cross < 1e-3, "{rms} {max} {cross}");
    }

    #[test]
    fn a_fluid_column_under_gravity_settles_to_the_hydrostatic_pressure() {
        // g = 1 down; the walls' pressure carries the body force, or the column sags. The
        // column starts uniform and rings at its acoustic period 2H/c0 = 0.2: the
        // viscosity is high enough to damp that by e^-10 before t = 3
        let s = scene(
            CHANNEL,
            &[
                "body_force.acceleration=[0.0, -1.0]",
                "t_end=3.0",
                "fluid.viscosity=0.5",
            ],
        );
        let mut sim = run(&s);
        let p = sim.particles().unwrap();
        let e = sim.evaluate().unwrap();
        let eos = crate::Physics::from_scene(&s).unwrap().eos;
        // least-squares slope of the pressure against height
        let n = p.len() as f64;
        let (mut sy, mut sp, mut syy, mut syp) = (0.0, 0.0, 0.0, 0.0);
        for (x, r) in p.positions.chunks_exact(2).zip(&e.density) {
            let (y, pr) = (x[1], eos.pressure(*r));
            sy += y;
            sp += pr;
            syy += y * y;
            syp += y * pr;
        }
        let slope = (n * syp - sy * sp) / (n * syy - sy * sy);
        let fit = |y: f64| (sp - slope * sy) / n + slope * y;
        // the rows next to the walls: their pressure off the fit, and how far they sank
        let (mut off, mut sink) = (0.0f64, 0.0f64);
        for (x, r) in p.positions.chunks_exact(2).zip(&e.density) {
            let y = x[1];
            if !(0.05..=0.95).contains(&y) {
                off = off.max((eos.pressure(*r) - fit(y)).abs());
                let rest = if y < 0.5 { 0.025 } else { 0.975 };
                sink = sink.max((y - rest).abs() / 0.05);
            }
        }
        let speed = crate::forces::max_norm(&p.velocities, 2);
        eprintln!(
            "hydrostatic t {}: dp/dy {slope:.4} (exact -1), wall rows {off:.2e} off the fit \
             and {sink:.2e} dx from their sites, max speed {speed:.2e}",
            sim.time
        );
        // without the body force in the wall pressure: slope -1.0087, the wall rows 2.9e-2
        // off the fit, speed 2.4e-4 (measured); with it: -0.9993, 1.8e-3, 1.7e-5
        assert!((slope + 1.0).abs() < 0.005, "{slope}");
        assert!(off < 0.006, "{off}");
        assert!(speed < 1e-4, "{speed}");
        // the walls carry the column's weight: the two walls' forces add up to M g, and
        // neither is pushed sideways
        let weight: f64 = p.mass.iter().sum();
        let f = &e.wall_force;
        eprintln!("hydrostatic wall forces {f:?}, weight {weight}");
        assert_eq!(f.len(), 4);
        assert!(
            ((f[1] + f[3]) / -weight - 1.0).abs() < 1e-3,
            "{f:?} vs {weight}"
        );
        assert!(
            f[0].abs() < 1e-6 * weight && f[2].abs() < 1e-6 * weight,
            "{f:?}"
        );
    }

    /// The wall forces are the walls' share of the fluid's momentum change, to round-off:
    /// `sum_i m_i (a_i - g) + sum_walls F_wall = 0` for any state (the fluid-fluid pair
    /// terms cancel), here a disordered, moving fluid between a lid and a wall with a disc
    /// between them and the transport velocity on.
    #[test]
    fn the_wall_forces_balance_the_fluid_momentum_change() {
        let text = r#"
name: balance
box: [1.0, 1.0]
periodic: [true, false]
dx: 0.05
fluid: {density: 1.0, viscosity: 0.1, sound_speed: 10.0, background_pressure: 1.0}
body_force: {kind: constant, acceleration: [0.3, -1.0]}
transport_velocity: {time_scale: 0.5}
walls:
  - {kind: side, axis: 1, side: low}
  - {kind: side, axis: 1, side: high, velocity: [1.0, 0.0]}
  - {kind: disc, centre: [0.4, 0.5], radius: 0.2}
position_noise: 0.3
t_end: 1.0
output: {every: 10}
"#;
        let s = Scene::from_yaml(text, std::path::Path::new("balance.yaml"), &[]).unwrap();
        let mut p = crate::Particles::lattice(&s);
        for (k, v) in p.velocities.iter_mut().enumerate() {
            *v = 0.3 * ((k as f64 * 0.37).sin());
        }
        let mut sim =
            Simulation::from_particles(&s, p.clone(), 0, 0.0, &burn::tensor::Device::default())
                .unwrap();
        let e = sim.evaluate().unwrap();
        let g = [0.3, -1.0];
        let mut total = [0.0f64; 2];
        for (a, m) in e.acceleration.chunks_exact(2).zip(&p.mass) {
            for k in 0..2 {
                total[k] += m * (a[k] - g[k]);
            }
        }
        let f = &e.wall_force;
        assert_eq!(f.len(), 6);
        let scale: f64 = f.iter().map(|x| x.abs()).sum();
        for k in 0..2 {
            let residual = total[k] + f[k] + f[2 + k] + f[4 + k];
            assert!(
                residual.abs() < 1e-10 * scale,
                "axis {k}: {residual} of {scale}"
            );
        }
        assert!(
            f[4..].iter().all(|x| x.abs() > 1e-6 * scale),
            "the disc feels the flow: {f:?}"
        );
    }

    #[test]
    fn a_flow_controller_holds_the_mean_velocity_at_the_poiseuille_force() {
        // channel of height H = 1, nu = 0.1, held at U = 0.5: the body force settles at
        // plane Poiseuille's 12 nu U / H^2 = 0.6 (from the scene's 0.8), and the walls
        // carry it (the force the fluid exerts on them, along +x). Measured at t = 3
        // (dx = 0.05): mean velocity 0.499987, force 0.5960 (-0.67%), wall drag / body
        // force 0.9998
        use crate::solver::Solver;
        let s = scene(
            CHANNEL,
            &[
                "flow_control={axis: 0, mean_velocity: 0.5, time_scale: 0.1}",
                "t_end=3.0",
            ],
        );
        let dev = burn::tensor::Device::default();
        let mut sim = Simulation::new(&s, &dev).unwrap();
        let mut resumed = None;
        while !sim.finished() {
            sim.advance().unwrap();
            if sim.step == 2000 {
                resumed = Some(Simulation::restore(&s, &sim.snapshot().unwrap(), &dev).unwrap());
            }
        }
        let u = sim.mean_velocity(0).unwrap();
        let g = sim.driving_acceleration();
        let e = sim.evaluate().unwrap();
        let mass: f64 = sim.particles().unwrap().mass.iter().sum();
        let drag = (e.wall_force[0] + e.wall_force[2]) / (mass * g);
        eprintln!(
            "flow control t = {}: mean u {u:.6}, g {g:.4} (exact 0.6), drag / body force {drag:.4}",
            sim.time
        );
        assert!((u - 0.5).abs() < 1e-3, "{u}");
        assert!((g / 0.6 - 1.0).abs() < 0.01, "{g}");
        assert!((drag - 1.0).abs() < 0.01, "{drag}");
        // a run restored from a snapshot continues bit for bit, controller included
        let mut r = resumed.unwrap();
        while !r.finished() {
            r.advance().unwrap();
        }
        assert_eq!(r.particles().unwrap(), sim.particles().unwrap());
        assert_eq!(r.driving_acceleration(), g);
        // and its keys are checked
        for (ov, key) in [
            (
                "flow_control={axis: 1, mean_velocity: 0.5, time_scale: 0.1}",
                "flow_control.axis",
            ),
            (
                "flow_control={axis: 0, mean_velocity: 0.5, time_scale: 0.0}",
                "flow_control.time_scale",
            ),
        ] {
            let e = Scene::from_yaml(CHANNEL, std::path::Path::new("c.yaml"), &[ov.to_string()])
                .unwrap_err();
            assert!(
                matches!(&e, SphError::Config(mrflow_io::ConfigError::Value { key: k, .. }) if k == key),
                "{ov}: {e}"
            );
        }
    }

    #[test]
    fn a_fluid_particle_behind_a_wall_is_refused_with_its_index() {
        let s = scene(CHANNEL, &[]);
        let mut p = crate::Particles::lattice(&s);
        p.positions[2 * 5 + 1] = -0.03;
        let e = Simulation::from_particles(&s, p, 0, 0.0, &burn::tensor::Device::default())
            .err()
            .unwrap();
        assert!(
            matches!(
                e,
                SphError::Escaped {
                    particle: 5,
                    wall: 0,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("particle 5"), "{e}");
    }
}
