//! The dual-resolution solver: conservation across every split and merge pass, particle
//! accounting, capacity, and the extremes (all fine, all coarse, an empty fine region,
//! an interface on particle rows, a moving region).

mod common;

use mrflow_app::validate::rpf_profile;
use mrflow_multires::MultiresError;
use mrflow_sph::dual::DualSimulation;
use mrflow_sph::{Scene, Simulation, Solver, SphError};

/// Fine-particle equivalents: a coarse particle counts `2^dim`.
fn fine_equivalents(sim: &DualSimulation) -> usize {
    let s = sim.state();
    s.coarse.iter().map(|&c| if c { 4 } else { 1 }).sum()
}

fn total_mass(sim: &DualSimulation) -> f64 {
    sim.state().particles.mass.iter().sum()
}

/// Runs to `t`, checking after every step that the particle count is the last pass's,
/// that no slot appears twice, that mass and fine-equivalent count never change, and
/// that no coarse particle sits deeper than the hysteresis inside the fine region
/// after a pass unless the pass deferred work.
fn run_checked(sim: &mut DualSimulation, t: f64) {
    let m0 = total_mass(sim);
    let n0 = fine_equivalents(sim);
    let hysteresis = sim.scene().multi_resolution.as_ref().unwrap().hysteresis * sim.scene().dx;
    while sim.time < t - 1e-12 {
        sim.advance().unwrap_or_else(|e| panic!("{e}"));
        let s = sim.state();
        if let Some(r) = sim.last_pass {
            assert_eq!(s.coarse.len(), r.live_after, "step {}", sim.step);
            if r.split_overflow == 0 {
                for (i, &c) in s.coarse.iter().enumerate() {
                    let x = &s.particles.positions[2 * i..2 * i + 2];
                    assert!(
                        !c || sim.region().depth(x, sim.time) <= hysteresis,
                        "step {}: coarse particle {i} deep in the fine region after a pass",
                        sim.step
                    );
                }
            }
        }
        let mut slots = s.slot.clone();
        slots.dedup();
        assert_eq!(slots.len(), s.slot.len(), "a slot appears twice");
        assert_eq!(
            fine_equivalents(sim),
            n0,
            "step {}: a particle was lost or duplicated",
            sim.step
        );
        let m = total_mass(sim);
        assert!(
            (m - m0).abs() <= 1e-13 * m0,
            "step {}: mass {m0} -> {m}",
            sim.step
        );
    }
}

#[test]
fn crossing_interface_splits_and_merges_and_conserves_mass_and_momentum() {
    let scene = common::scene("rpf2d_cross", &["dx=0.025"]);
    let mut sim = DualSimulation::new(&scene, &common::cpu()).unwrap();
    run_checked(&mut sim, 1.5);
    let t = sim.totals;
    eprintln!(
        "crossing scene, dx = 0.025, t = 1.5: {} splits, {} merges in {} passes; worst pass: \
         mass {:.1e}, momentum {:.1e} (relative); kinetic energy removed by merges {:.3e}",
        t.splits, t.merges, t.passes, t.max_mass_error, t.max_momentum_error, t.kinetic_energy_lost
    );
    assert!(t.splits > 200 && t.merges > 200, "{t:?}");
    assert!(
        t.max_mass_error < 1e-14 && t.max_momentum_error < 1e-14,
        "{t:?}"
    );
    assert!(t.kinetic_energy_lost > 0.0);
}

#[test]
fn the_transport_velocity_keeps_the_crossing_flow_on_the_analytic_profile() {
    // particles that split and merge disorder the flow and it sags like a too-viscous
    // one; the transport velocity of the scene file keeps them ordered. Measured 3.14%
    // without and 1.97% with it (4.16% and 2.07% before the resets kept the fluid's
    // volume; 1.1% before the density followed compression: with the pressure blind to
    // it, this shear flow had no pressure noise)
    let dev = common::cpu();
    let mut errors = Vec::new();
    for tv in [
        "transport_velocity=null",
        "transport_velocity.time_scale=0.5",
    ] {
        let scene = common::scene("rpf2d_cross", &["dx=0.025", tv]);
        let mut sim = DualSimulation::new(&scene, &dev).unwrap();
        while sim.time < 2.0 {
            sim.advance().unwrap();
        }
        let prof = rpf_profile(&sim.state().particles, &scene, sim.time, 40).unwrap();
        eprintln!(
            "crossing scene, dx = 0.025, t = 2, {tv}: {:.2}%",
            100.0 * prof.rel_l2
        );
        errors.push(prof.rel_l2);
    }
    assert!(
        errors[1] < 0.7 * errors[0] && errors[1] < 0.025,
        "{errors:?}"
    );
}

#[test]
fn bands_along_the_flow_never_split_or_merge() {
    let scene = common::scene("rpf2d_mr", &["dx=0.025"]);
    let mut sim = DualSimulation::new(&scene, &common::cpu()).unwrap();
    assert_eq!(sim.len(), 40 * 40 + 20 * 20);
    run_checked(&mut sim, 1.0);
    assert_eq!((sim.totals.splits, sim.totals.merges), (0, 0));
    // and the flow is the analytic one in both halves
    let s = sim.state();
    for coarse in [false, true] {
        let mut p = s.particles.clone();
        let keep: Vec<usize> = (0..p.len()).filter(|&i| s.coarse[i] == coarse).collect();
        p.positions = keep
            .iter()
            .flat_map(|&i| s.particles.positions[2 * i..2 * i + 2].to_vec())
            .collect();
        p.velocities = keep
            .iter()
            .flat_map(|&i| s.particles.velocities[2 * i..2 * i + 2].to_vec())
            .collect();
        p.mass = keep.iter().map(|&i| s.particles.mass[i]).collect();
        let prof = rpf_profile(&p, &scene, sim.time, 40).unwrap();
        eprintln!(
            "dual RPF dx = 0.025, t = 1, {} particles: {:.2}%",
            if coarse { "coarse" } else { "fine" },
            100.0 * prof.rel_l2
        );
        assert!(prof.rel_l2 < 0.02, "{}", prof.rel_l2);
    }
}

#[test]
fn a_capacity_that_runs_out_fails_with_the_numbers() {
    let scene = common::scene(
        "rpf2d_cross",
        &["dx=0.025", "multi_resolution.capacity=1530"],
    );
    let mut sim = DualSimulation::new(&scene, &common::cpu()).unwrap();
    assert_eq!(sim.len(), 1520);
    let err = loop {
        match sim.advance() {
            Ok(_) => assert!(sim.time < 1.0, "capacity never ran out"),
            Err(e) => break e,
        }
    };
    let msg = err.to_string();
    eprintln!("{msg}");
    assert!(
        matches!(
            err,
            SphError::Multires(MultiresError::Capacity { capacity: 1530, .. })
        ),
        "{msg}"
    );
    assert!(msg.contains("1530") && msg.contains("more"), "{msg}");
    // an initial state that does not fit is refused up front
    let scene = common::scene(
        "rpf2d_cross",
        &["dx=0.025", "multi_resolution.capacity=100"],
    );
    let e = DualSimulation::new(&scene, &common::cpu())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("100") && e.contains("1520"), "{e}");
}

/// Mean |u_x| error of a dual run against a single-resolution run at the same time.
fn compare_single(dual_scene: &Scene, single_dx: f64, t: f64) -> (f64, usize, usize) {
    let dev = common::cpu();
    let mut dual = DualSimulation::new(dual_scene, &dev).unwrap();
    let dt = dual_scene.dt.unwrap();
    let mut single_scene =
        common::scene("rpf2d", &[&format!("dx={single_dx}"), &format!("dt={dt}")]);
    single_scene.t_end = t;
    let mut single = Simulation::new(&single_scene, &dev).unwrap();
    while dual.time < t - 1e-12 {
        dual.advance().unwrap();
        single.advance().unwrap();
    }
    let a = rpf_profile(&dual.state().particles, dual_scene, t, 20).unwrap();
    let b = rpf_profile(&single.particles().unwrap(), &single_scene, t, 20).unwrap();
    let diff = a
        .sph
        .iter()
        .zip(&b.sph)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    (diff, dual.len(), single.particles().unwrap().len())
}

#[test]
fn all_fine_and_all_coarse_match_single_resolution_runs() {
    // a fine region covering the box: the fine lattice; an empty one: the coarse lattice.
    // Density by eq. (11) instead of eq. (10) is the only difference.
    let all_fine = common::scene(
        "rpf2d_mr",
        &[
            "dx=0.025",
            "dt=0.0005",
            "multi_resolution.fine_region=[{kind: band, axis: 0, lo: 0.0, hi: 1.0}]",
        ],
    );
    let (diff, n_dual, n_single) = compare_single(&all_fine, 0.025, 0.5);
    eprintln!("all fine: {n_dual} vs {n_single} particles, profile differs by {diff:.2e}");
    assert_eq!(n_dual, n_single);
    assert!(diff < 2e-3, "{diff}");
    let all_coarse = common::scene(
        "rpf2d_mr",
        &[
            "dx=0.025",
            "dt=0.0005",
            "transport_velocity=null",
            "multi_resolution.fine_region=[]",
        ],
    );
    let (diff, n_dual, n_single) = compare_single(&all_coarse, 0.05, 0.5);
    eprintln!("all coarse: {n_dual} vs {n_single} particles, profile differs by {diff:.2e}");
    assert_eq!(n_dual, n_single);
    assert!(diff < 2e-3, "{diff}");
}

#[test]
fn odd_regions_run_or_fail_clearly() {
    let dev = common::cpu();
    // a fine region that contains no particle (a disc between coarse cell centres,
    // smaller than the hysteresis band): nothing splits
    let empty = common::scene(
        "rpf2d_mr",
        &[
            "dx=0.025",
            "multi_resolution.fine_region=[{kind: sphere, centre: [0.5, 0.5], radius: 0.01}]",
        ],
    );
    let mut sim = DualSimulation::new(&empty, &dev).unwrap();
    assert!(sim.state().coarse.iter().all(|&c| c));
    run_checked(&mut sim, 0.3);
    assert_eq!(sim.totals.splits, 0);
    // an interface exactly on a row of coarse particles (y = 0.525): depth 0 is coarse,
    // the flow runs along it, nothing crosses
    let rows = common::scene(
        "rpf2d_mr",
        &[
            "dx=0.025",
            "multi_resolution.fine_region=[{kind: band, axis: 1, lo: 0.525, hi: 1.525}]",
        ],
    );
    let mut sim = DualSimulation::new(&rows, &dev).unwrap();
    let s = sim.state();
    for (i, &c) in s.coarse.iter().enumerate() {
        let y = s.particles.positions[2 * i + 1];
        if (y - 0.525).abs() < 1e-12 || (y - 1.525).abs() < 1e-12 {
            assert!(c, "a particle on the interface row must be coarse");
        }
    }
    run_checked(&mut sim, 0.3);
    assert_eq!((sim.totals.splits, sim.totals.merges), (0, 0));
    // a region drifting across the flow: the interface sweeps over particles at rest
    // relative to it, so they split and merge
    let moving = common::scene(
        "rpf2d_mr",
        &[
            "dx=0.025",
            "multi_resolution.fine_region=[{kind: band, axis: 1, lo: 0.0, hi: 1.0, velocity: [0.0, 0.5]}]",
        ],
    );
    let mut sim = DualSimulation::new(&moving, &dev).unwrap();
    run_checked(&mut sim, 0.5);
    eprintln!("moving band: {:?}", sim.totals);
    assert!(
        sim.totals.splits > 50 && sim.totals.merges > 50,
        "{:?}",
        sim.totals
    );
    assert!(sim.totals.max_mass_error < 1e-14 && sim.totals.max_momentum_error < 1e-14);
}

#[test]
fn a_restored_snapshot_continues_bit_for_bit() {
    // automatic dt, a pass every step, splits and merges on both sides of the snapshot
    let scene = common::scene("rpf2d_cross", &["dx=0.025"]);
    let dev = common::cpu();
    let mut straight = DualSimulation::new(&scene, &dev).unwrap();
    let mut first = DualSimulation::new(&scene, &dev).unwrap();
    for _ in 0..900 {
        straight.advance().unwrap();
        first.advance().unwrap();
    }
    let snap = first.snapshot().unwrap();
    let mut second = DualSimulation::restore(&scene, &snap, &dev).unwrap();
    assert_eq!(second.state(), first.state());
    for _ in 0..900 {
        straight.advance().unwrap();
        second.advance().unwrap();
    }
    assert!(
        straight.totals.splits > snap.counters.totals.splits
            && straight.totals.merges > snap.counters.totals.merges
    );
    assert_eq!(second.state(), straight.state());
    assert_eq!((second.step, second.time), (straight.step, straight.time));
    assert_eq!(second.totals, straight.totals);
    // a snapshot of another capacity is refused
    let mut bad = snap.clone();
    bad.frame.kind.pop();
    assert!(DualSimulation::restore(&scene, &bad, &dev).is_err());
}

#[test]
fn three_dimensional_passes_split_into_eight_and_conserve() {
    // a periodic cube, fluid at rest under no force, and a fine sphere drifting through it:
    // the interface sweeps over particles, which split into eight and merge in eights
    let yaml = r#"
name: cube_mr
box: [0.6, 0.6, 0.6]
periodic: [true, true, true]
dx: 0.05
fluid: {density: 1.0, viscosity: 0.1, sound_speed: 10.0, background_pressure: 5.0}
multi_resolution:
  fine_region:
    - {kind: sphere, centre: [0.3, 0.3, 0.3], radius: 0.17, velocity: [1.0, 0.0, 0.0]}
t_end: 0.5
output: {every: 10}
"#;
    // 0.6 is too small for coarse particles (reach 6 h_f + skin = 0.315): a clear error
    let e = Scene::from_yaml(yaml, std::path::Path::new("cube_mr.yaml"), &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("cube_mr.yaml") && e.contains("reach"), "{e}");
    let big = ["box=[0.8, 0.8, 0.8]".to_string(), "multi_resolution.fine_region=[{kind: sphere, centre: [0.4, 0.4, 0.4], radius: 0.17, velocity: [1.0, 0.0, 0.0]}]".to_string()];
    let scene = Scene::from_yaml(yaml, std::path::Path::new("cube_mr.yaml"), &big).unwrap();
    let mut sim = DualSimulation::new(&scene, &common::cpu()).unwrap();
    let s = sim.state();
    let fine = s.coarse.iter().filter(|&&c| !c).count();
    assert!(fine > 0 && fine % 8 == 0, "{fine} fine particles");
    let m0 = total_mass(&sim);
    let count = |sim: &DualSimulation| -> usize {
        sim.state()
            .coarse
            .iter()
            .map(|&c| if c { 8 } else { 1 })
            .sum()
    };
    let n0 = count(&sim);
    while !sim.finished() {
        sim.advance().unwrap();
        assert_eq!(count(&sim), n0, "step {}", sim.step);
    }
    let t = sim.totals;
    eprintln!("3D drifting sphere: {t:?}");
    assert!(t.splits > 5 && t.merges > 10, "{t:?}");
    assert!(
        t.max_mass_error < 1e-14 && t.max_momentum_error < 1e-13,
        "{t:?}"
    );
    assert!((total_mass(&sim) - m0).abs() < 1e-13 * m0);
}

#[test]
fn the_single_resolution_solver_refuses_a_dual_scene() {
    let scene = common::scene("rpf2d_mr", &[]);
    let e = Simulation::new(&scene, &common::cpu()).err().unwrap();
    assert!(matches!(e, SphError::Resolution { .. }), "{e}");
    assert!(e.to_string().contains("DualSimulation"), "{e}");
    let single = common::scene("rpf2d", &[]);
    let e = DualSimulation::new(&single, &common::cpu()).err().unwrap();
    assert!(matches!(e, SphError::Resolution { .. }), "{e}");
    assert!(
        e.to_string().contains("multi_resolution") && e.to_string().contains("rpf2d"),
        "{e}"
    );
    // mrflow_sph::start picks the solver a scene needs
    let dev = common::cpu();
    assert!(
        mrflow_sph::start(&scene, &dev)
            .unwrap()
            .describe()
            .starts_with("dual")
    );
    assert!(
        mrflow_sph::start(&single, &dev)
            .unwrap()
            .describe()
            .starts_with("fused")
    );
}

#[test]
fn dual_resolution_scene_errors_name_the_key() {
    let path = common::root().join("configs/scenes/rpf2d_mr.yaml");
    for (ov, key) in [
        (
            "multi_resolution.hysteresis=0.5",
            "multi_resolution.hysteresis",
        ),
        ("multi_resolution.every=0", "multi_resolution.every"),
        ("dx=0.03", "dx"),
        ("engine=tensor", "multi_resolution"),
        (
            "multi_resolution.fine_region=[{kind: band, axis: 3, lo: 0, hi: 1}]",
            "axis",
        ),
        (
            "multi_resolution.fine_region=[{kind: disc, radius: 1}]",
            "fine_region",
        ),
        ("multi_resolution.capacity=0", "multi_resolution.capacity"),
        (
            "multi_resolution.density_reinit=0",
            "multi_resolution.density_reinit",
        ),
        (
            "multi_resolution.density_diffusion=2",
            "multi_resolution.density_diffusion",
        ),
        (
            "multi_resolution.density_diffusion=-0.1",
            "multi_resolution.density_diffusion",
        ),
        ("multi_resolution.density_reset=eq10", "density_reset"),
        ("multi_resolution.density=mixed", "density"),
    ] {
        let e = Scene::load(&path, &[ov.to_string()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("rpf2d_mr.yaml") && e.contains(key), "{ov}: {e}");
    }
}

/// The amplitude of the mode `sin(k x)` in the velocity along x, mass-weighted.
fn wave_amplitude(sim: &DualSimulation, k: f64) -> f64 {
    let s = sim.state();
    let (mut num, mut den) = (0.0, 0.0);
    for (i, &m) in s.particles.mass.iter().enumerate() {
        let w = (k * s.particles.positions[2 * i]).sin();
        num += m * w * s.particles.velocities[2 * i];
        den += m * w * w;
    }
    num / den
}

#[test]
fn a_sound_wave_crosses_the_interface_at_the_speed_of_sound() {
    // a standing wave u = U sin(k x) cos(c0 k t) along x, through the fine band and both
    // interfaces: the density must follow the compression for the pressure to push back.
    // Eq. (11) as the density of every step returns the previous field at any compression
    // and the wave does not turn (the defect this test pins). Measured: crossing at
    // 0.2564 T, amplitude -0.919 U at T/2; all coarse 0.253 T and -0.949 U, all fine
    // 0.250 T and -0.986 U (the viscous decay is 0.4%)
    let scene = common::scene(
        "rpf2d_cross",
        &[
            "dx=0.025",
            "body_force=null",
            "fluid.viscosity=0.002",
            "fluid.background_pressure=0.0",
        ],
    );
    let dev = common::cpu();
    let mut snap = DualSimulation::new(&scene, &dev)
        .unwrap()
        .snapshot()
        .unwrap();
    let (k, u) = (2.0 * std::f64::consts::PI, 0.01);
    let f = &mut snap.frame;
    for s in 0..f.kind.len() {
        f.velocities[2 * s] = u * (k * f.positions[2 * s]).sin();
    }
    let mut sim = DualSimulation::restore(&scene, &snap, &dev).unwrap();
    let c0 = scene.fluid.sound_speed;
    let period = 2.0 * std::f64::consts::PI / (c0 * k);
    let mut amplitude = vec![(0.0, wave_amplitude(&sim, k))];
    while sim.time < 0.75 * period {
        sim.advance().unwrap();
        amplitude.push((sim.time, wave_amplitude(&sim, k)));
    }
    // first zero crossing (interpolated) against T/4, and the amplitude at T/2
    let crossing = amplitude
        .windows(2)
        .find(|w| w[0].1 > 0.0 && w[1].1 <= 0.0)
        .map(|w| w[0].0 + (w[1].0 - w[0].0) * w[0].1 / (w[0].1 - w[1].1))
        .expect("the wave never turned");
    let half = amplitude
        .iter()
        .min_by(|a, b| {
            (a.0 - 0.5 * period)
                .abs()
                .total_cmp(&(b.0 - 0.5 * period).abs())
        })
        .unwrap()
        .1;
    eprintln!(
        "sound wave, dx = 0.025, fine band in x: zero crossing at {:.4} T (analytic 0.25), \
         amplitude at T/2 {:.4} U (analytic -1, viscous decay aside); {} splits, {} merges",
        crossing / period,
        half / u,
        sim.totals.splits,
        sim.totals.merges
    );
    assert!(
        (crossing / period - 0.25).abs() < 0.01,
        "{}",
        crossing / period
    );
    assert!((half / u + 1.0).abs() < 0.1, "{}", half / u);
}

/// A channel 0.4 x 1 between no-slip walls at y = 0 and 1, periodic in x, driven from rest
/// by `g = 0.8` (nu = 0.1), fine particles (dx = 0.025) in `fine_region` and coarse
/// (0.05) elsewhere.
fn dual_channel(fine_region: &str) -> Scene {
    let yaml = format!(
        r#"
name: dual_channel
box: [0.4, 1.0]
periodic: [true, false]
dx: 0.025
fluid: {{density: 1.0, viscosity: 0.1, sound_speed: 10.0}}
body_force: {{kind: constant, acceleration: [0.8, 0.0]}}
walls:
  - {{kind: side, axis: 1, side: low}}
  - {{kind: side, axis: 1, side: high}}
multi_resolution:
  fine_region: {fine_region}
t_end: 1.0
output: {{every: 100}}
"#
    );
    Scene::from_yaml(&yaml, std::path::Path::new("dual_channel.yaml"), &[])
        .unwrap_or_else(|e| panic!("{e}"))
}

/// RMS and largest `|u_x - exact(y)|` over the peak of `exact`, and the largest `|u_y|`
/// over the same, of the fluid particles.
fn channel_error(sim: &DualSimulation, exact: impl Fn(f64) -> f64) -> (f64, f64, f64) {
    let p = sim.state().particles;
    let (mut se, mut max, mut peak, mut cross) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (x, v) in p
        .positions
        .chunks_exact(2)
        .zip(p.velocities.chunks_exact(2))
    {
        let u = exact(x[1]);
        se += (v[0] - u).powi(2);
        max = max.max((v[0] - u).abs());
        peak = peak.max(u.abs());
        cross = cross.max(v[1].abs());
    }
    (
        (se / p.len() as f64).sqrt() / peak,
        max / peak,
        cross / peak,
    )
}

#[test]
fn poiseuille_flow_between_walls_holds_at_dual_resolution() {
    // the walls' layers reach a coarse particle's pairs (5 for h = dx); fine particles on
    // the lower half (the interface along the flow, coarse particles at the upper wall),
    // then a fine band across the flow, which particles cross near both walls
    use mrflow_sph::analytic::channel_poiseuille_ux;
    let dev = common::cpu();
    // measured: rms 2.3e-3, max 1.5e-2, cross 1.5e-4 of the peak along the flow (single
    // resolution at dx = 0.05: 3.3e-3, 5.9e-3); 1.3e-2, 3.2e-2, 2.5e-2 across it, where
    // splits and merges disorder the particles (no transport velocity here)
    for (label, region, tol) in [
        (
            "fine lower half",
            "[{kind: band, axis: 1, lo: 0.0, hi: 0.5}]",
            (0.005, 0.02, 1e-3),
        ),
        (
            "fine band across the flow",
            "[{kind: band, axis: 0, lo: 0.1, hi: 0.3}]",
            (0.02, 0.05, 0.05),
        ),
    ] {
        let scene = dual_channel(region);
        let mut sim = DualSimulation::new(&scene, &dev).unwrap();
        let m0 = total_mass(&sim);
        while sim.time < scene.t_end - 1e-12 {
            sim.advance().unwrap_or_else(|e| panic!("{label}: {e}"));
        }
        let (rms, max, cross) =
            channel_error(&sim, |y| channel_poiseuille_ux(y, sim.time, 0.8, 0.1, 1.0));
        let t = sim.totals;
        eprintln!(
            "dual channel, {label}, t = 1: rms {rms:.2e} max {max:.2e} cross {cross:.2e} of \
             the peak; {} splits, {} merges",
            t.splits, t.merges
        );
        assert!((total_mass(&sim) - m0).abs() < 1e-13 * m0);
        assert!(
            rms < tol.0 && max < tol.1 && cross < tol.2,
            "{label}: {rms} {max} {cross}"
        );
    }
}

/// A damping zone drives the channel of [`dual_channel`] without a body force (a ramped
/// parabolic target, the Schaefer & Turek scenes' set-up): the dual solver, fine on the
/// lower half, brings the same flow rate as the single-resolution solver all fine.
#[test]
fn a_damping_zone_drives_the_dual_channel_as_it_does_the_single_one() {
    let dev = common::cpu();
    use mrflow_sph::damping::{DampingZone, Target};
    let mut scene = dual_channel("[{kind: band, axis: 1, lo: 0.0, hi: 0.5}]");
    scene.body_force = None;
    scene.damping = Some(DampingZone {
        axis: 0,
        span: [0.25, 0.4],
        rate: 200.0,
        target: Target::Parabolic {
            mean_velocity: 1.0,
            across: 1,
        },
        ramp: 0.2,
    });
    scene.t_end = 0.5;
    scene.dt = Some(0.0005);
    scene
        .revalidate(std::path::Path::new("dual_zone.yaml"))
        .unwrap_or_else(|e| panic!("{e}"));
    let mut dual = DualSimulation::new(&scene, &dev).unwrap();
    let mut single_scene = scene.clone();
    single_scene.multi_resolution = None;
    let mut single = Simulation::new(&single_scene, &dev).unwrap();
    while !single.finished() {
        single.advance().unwrap();
        dual.advance().unwrap();
    }
    let (u_d, u_s) = (dual.mean_velocity(0), single.mean_velocity(0).unwrap());
    eprintln!(
        "a zone drives the channel to a mean u of {u_d:.4} (dual) and {u_s:.4} (single) at t = 0.5"
    );
    // measured: 0.9674 (dual) and 0.9709 (single), the target's mean 1 (the zone's lag
    // and the flow still spinning up near the walls)
    assert!(u_s > 0.5 && (u_d / u_s - 1.0).abs() < 0.01, "{u_d} {u_s}");
}

#[test]
fn the_cylinder_wake_runs_at_dual_resolution_and_restores_bit_for_bit() {
    // cylinder2d_dual.yaml at dx = 0.04 (coarse 0.08): walls, a disc in the fine box, the
    // flow controller; wake particles merge downstream and split upstream
    let scene = common::scene("cylinder2d_dual", &["dx=0.04", "dt=0.0005"]);
    let dev = common::cpu();
    let mut sim = DualSimulation::new(&scene, &dev).unwrap();
    let m0 = total_mass(&sim);
    let mut first = DualSimulation::new(&scene, &dev).unwrap();
    while sim.time < 0.5 - 1e-12 {
        sim.advance().unwrap();
        first.advance().unwrap();
    }
    let snap = first.snapshot().unwrap();
    let mut second = DualSimulation::restore(&scene, &snap, &dev).unwrap();
    while sim.time < 1.0 - 1e-12 {
        sim.advance().unwrap();
        second.advance().unwrap();
    }
    assert_eq!(second.state(), sim.state());
    assert_eq!(second.totals, sim.totals);
    let f = sim.wall_forces();
    let u = sim.mean_velocity(0);
    let drag = 2.0 * f[4] / (1.0 * 1.0 * 0.2);
    eprintln!(
        "dual cylinder, dx = 0.04, t = 1: mean u {u:.4}, disc C_D {drag:.3}, channel walls' \
         drag {:.3} {:.3}, {} splits, {} merges, {} particles",
        f[0],
        f[2],
        sim.totals.splits,
        sim.totals.merges,
        sim.len()
    );
    assert!((total_mass(&sim) - m0).abs() < 1e-13 * m0);
    assert!((u - 1.0).abs() < 0.05, "{u}");
    assert!(drag > 1.0 && drag < 10.0, "{drag}");
    assert!(f[0] > 0.0 && f[2] > 0.0, "{f:?}");
    assert!(sim.totals.splits > 0 && sim.totals.merges > 0);
    // a body that reaches out of the fine region is refused, naming the wall
    let path = common::root().join("configs/scenes/cylinder2d_dual.yaml");
    let e = Scene::load(
        &path,
        &["multi_resolution.fine_region=[{kind: box, lo: [0.55, 0.12], hi: [1.6, 0.68]}]".into()],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("walls[2]") && e.contains("fine region"), "{e}");
}

#[test]
fn the_taylor_green_vortex_decays_alike_on_both_solvers() {
    // all fine, the dual solver differs from the single-resolution one in its density
    // (the continuity equation reset by eq. 11, against summation): on the vortex, which
    // needs the pressure, both decay the kinetic energy near the analytic rate. Measured
    // at t = 0.5: +1.12% (summation keeps some particle noise's energy) and +0.37%
    // (continuity; -1.50% before the resets kept the fluid's volume, -1.85% without
    // resets)
    use mrflow_sph::analytic::taylor_green_kinetic_energy;
    let dev = common::cpu();
    let mut single_scene = common::scene("tgv2d", &["dx=0.025", "t_end=0.5"]);
    single_scene.t_end = 0.5;
    let dual_scene = common::scene(
        "tgv2d",
        &[
            "dx=0.025",
            "t_end=0.5",
            "multi_resolution={fine_region: [{kind: band, axis: 1, lo: 0.0, hi: 1.0}]}",
        ],
    );
    let energy = |p: &mrflow_sph::Particles| {
        let m: f64 = p.mass.iter().sum();
        let e: f64 = (p.mass.iter().zip(p.velocities.chunks_exact(2)))
            .map(|(m, v)| 0.5 * m * (v[0] * v[0] + v[1] * v[1]))
            .sum();
        e / m
    };
    let exact = taylor_green_kinetic_energy(0.5, 1.0, single_scene.kinematic_viscosity());
    let mut single = Simulation::new(&single_scene, &dev).unwrap();
    while !single.finished() {
        single.advance().unwrap();
    }
    let mut dual = DualSimulation::new(&dual_scene, &dev).unwrap();
    while dual.time < 0.5 - 1e-12 {
        dual.advance().unwrap();
    }
    let e_single = energy(&single.particles().unwrap()) / exact - 1.0;
    let e_dual = energy(&dual.state().particles) / exact - 1.0;
    eprintln!(
        "Taylor-Green, dx = 0.025, t = 0.5: kinetic energy {:+.3}% (summation) and {:+.3}% \
         (continuity, reset by eq. 11) off the analytic decay",
        100.0 * e_single,
        100.0 * e_dual
    );
    assert!(
        e_single.abs() < 0.03 && e_dual.abs() < 0.03,
        "{e_single} {e_dual}"
    );
}

#[test]
fn the_continuity_density_keeps_the_volume_of_a_confined_fluid() {
    // the Turek channel all fine at 2 dx: the wake's shear makes the continuity
    // equation's density drift above the particles' own (eq. 10, exact with one particle
    // size), and eq. (11), normalised, keeps the drift; the reset's volume correction
    // holds the fluid at the volume it fills (here with the resets by eq. 11 alone, the
    // `normalised` reset, which shows the drift). Measured at t = 1: mean rho - mean
    // summation +6.7e-3 without the correction (+2.6e-2 at t = 2, the shedding gone),
    // -4.5e-4 with it
    let run = |conserve: bool| {
        let scene = common::scene(
            "cylinder2d_turek_dual_allfine",
            &[
                "dx=0.0205",
                "dt=0.00025",
                "multi_resolution.density=continuity",
                "multi_resolution.density_reset=normalised",
                &format!("multi_resolution.conserve_volume={conserve}"),
            ],
        );
        let mut sim = DualSimulation::new(&scene, &common::cpu()).unwrap();
        while sim.time < 1.0 - 1e-12 {
            sim.advance().unwrap_or_else(|e| panic!("{e}"));
        }
        assert_eq!(sim.step % 20, 0, "t = 1 is a reset");
        let s = sim.state();
        let n = s.density.len() as f64;
        let sum = sim.summation_density();
        let mean = |r: &[f64]| r.iter().sum::<f64>() / n;
        let volume: f64 = s
            .particles
            .mass
            .iter()
            .zip(&s.density)
            .map(|(m, r)| m / r)
            .sum();
        let filled = s.particles.mass.iter().sum::<f64>() / scene.fluid.density;
        (mean(&s.density) - mean(&sum), volume / filled - 1.0)
    };
    let (drift_off, volume_off) = run(false);
    let (drift_on, volume_on) = run(true);
    eprintln!(
        "Turek channel all fine at 2 dx, t = 1: mean rho - mean summation {drift_off:+.2e} \
         (volume {volume_off:+.2e}) without the correction, {drift_on:+.2e} ({volume_on:+.2e}) \
         with it"
    );
    assert!(
        drift_off > 4e-3 && volume_off < -4e-3,
        "{drift_off} {volume_off}"
    );
    assert!(drift_on.abs() < 1.5e-3, "{drift_on}");
    assert!(volume_on.abs() < 1e-12, "{volume_on}");
}

#[test]
fn the_local_summation_reset_takes_the_particles_own_density() {
    // the Turek channel all fine at 2 dx: with every particle of one size the reset is
    // eq. (10), the particles' own density, so the continuity density's local errors
    // live for one reset period only; with eq. (11) they are smoothed and kept. Measured
    // at t = 1 - 1 step (19 steps after a reset), largest |rho / eq. (10) - 1| and its
    // rms over the fluid: 3.9e-2 / 6.0e-3 with eq. (11) resets, 2.3e-2 / 3.7e-3 with
    // local summation (what 19 steps of the continuity equation drift from the
    // particles' own density: the transport velocity moves them with v + tau b, the
    // density follows v); right after the reset rho / eq. (10) is one factor (the
    // volume's correction) to 6.9e-14
    let run = |reset: &str| {
        let scene = common::scene(
            "cylinder2d_turek_dual_allfine",
            &[
                "dx=0.0205",
                "dt=0.00025",
                "multi_resolution.density=continuity",
                &format!("multi_resolution.density_reset={reset}"),
            ],
        );
        let mut sim = DualSimulation::new(&scene, &common::cpu()).unwrap();
        while sim.time < 1.0 - 1.5 * 0.00025 {
            sim.advance().unwrap_or_else(|e| panic!("{e}"));
        }
        assert_eq!(sim.step % 20, 19, "the step before a reset");
        let ratio = |sim: &DualSimulation| -> Vec<f64> {
            let sum = sim.summation_density();
            sim.state()
                .density
                .iter()
                .zip(&sum)
                .map(|(r, s)| r / s)
                .collect()
        };
        let before = ratio(&sim);
        let worst = before.iter().map(|q| (q - 1.0).abs()).fold(0.0, f64::max);
        let rms =
            (before.iter().map(|q| (q - 1.0).powi(2)).sum::<f64>() / before.len() as f64).sqrt();
        sim.advance().unwrap();
        let after = ratio(&sim);
        let factor = after.iter().sum::<f64>() / after.len() as f64;
        let spread = after.iter().map(|q| (q - factor).abs()).fold(0.0, f64::max);
        (worst, rms, spread)
    };
    let (worst_eq11, rms_eq11, _) = run("normalised");
    let (worst_local, rms_local, spread) = run("local_summation");
    eprintln!(
        "Turek channel all fine at 2 dx, 19 steps after the reset at t = 0.995: largest \
         |rho / eq. (10) - 1| {worst_eq11:.2e} (rms {rms_eq11:.2e}) with eq. (11) resets, \
         {worst_local:.2e} ({rms_local:.2e}) with local summation; after the local reset \
         rho / eq. (10) is one factor to {spread:.1e}"
    );
    assert!(spread < 1e-12, "{spread}");
    assert!(
        rms_local < 0.75 * rms_eq11 && worst_local < 0.75 * worst_eq11,
        "{rms_local} {rms_eq11} {worst_local} {worst_eq11}"
    );
}

#[test]
fn the_hybrid_density_all_fine_is_the_summation_run() {
    // with every particle of one size (walls are fine) the hybrid density is eq. (10) at
    // every particle and every evaluation: the run is the summation run to the bit,
    // across three resets of the continuity density it carries beside (tested: exact)
    let run = |density: &str| {
        let scene = common::scene(
            "cylinder2d_turek_dual_allfine",
            &[
                "dx=0.0205",
                "dt=0.00025",
                &format!("multi_resolution.density={density}"),
            ],
        );
        let mut sim = DualSimulation::new(&scene, &common::cpu()).unwrap();
        for _ in 0..70 {
            sim.advance().unwrap_or_else(|e| panic!("{e}"));
        }
        let s = sim.state();
        (s.particles.positions, s.particles.velocities)
    };
    let (x_sum, v_sum) = run("summation");
    let (x_hyb, v_hyb) = run("hybrid");
    assert!(v_sum.iter().any(|&v| v != 0.0), "the flow did not start");
    assert_eq!(x_sum, x_hyb, "positions");
    assert_eq!(v_sum, v_hyb, "velocities");
}
