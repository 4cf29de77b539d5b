//! Stability at the extremes: tiny time steps in f32, very low and high Reynolds numbers.

mod common;

use mrflow_sph::simulation::MAX_LOST_DISPLACEMENT;
use mrflow_sph::{EngineKind, Precision, Simulation, SphError};

#[test]
fn tiny_time_step_freezes_f32_positions_and_says_so() {
    // dt = 1e-7 as in the runs of Bohaju et al. 2023, with |v| <= 0.1: |dt v| <= 1e-8 is below half an f32 ulp
    // of most coordinates (3e-8 for x in [0.5, 1), 1.5e-8 in [0.25, 0.5)).
    for engine in [EngineKind::Fused, EngineKind::Tensor] {
        let mut scene = common::scene(
            "tgv2d",
            &[
                "dx=0.05",
                "dt=1e-7",
                "initial_velocity.amplitude=0.1",
                "position_noise=0",
                "transport_velocity=null",
            ],
        );
        scene.engine = engine;
        scene.precision = Precision::F32;
        let mut sim = Simulation::new(&scene, &common::cpu()).unwrap();
        let x0 = sim.particles().unwrap().positions;
        let stall = loop {
            match sim.advance() {
                Ok(_) => assert!(sim.step < 5000, "{engine:?}: no stall reported"),
                Err(e) => break e,
            }
        };
        match stall {
            SphError::PrecisionStall {
                lost,
                precision,
                step,
                ..
            } => {
                eprintln!("{engine:?} f32, dt = 1e-7: stall reported at step {step}");
                assert_eq!(precision, "f32");
                eprintln!("{engine:?} f32, dt = 1e-7: {lost:.1}% of the displacement lost");
                assert!(lost > 50.0, "{engine:?}: lost {lost}%");
            }
            other => panic!("{engine:?}: expected a precision stall, got {other}"),
        }
        // the effect itself: positions did not move (bitwise) although v != 0
        let x1 = sim.particles().unwrap().positions;
        // (compare with the initial lattice as the f32 engine holds it)
        let moved = x0
            .iter()
            .zip(&x1)
            .filter(|(a, b)| (**a as f32) as f64 != **b)
            .count();
        eprintln!(
            "{engine:?} f32, dt = 1e-7: {moved} of {} coordinates moved",
            x0.len()
        );
        assert!(
            moved < x0.len() / 2,
            "{engine:?}: {moved} of {} coordinates moved",
            x0.len()
        );
        // f64 integrates the same steps faithfully
        scene.precision = Precision::F64;
        let mut sim = Simulation::new(&scene, &common::cpu()).unwrap();
        let x0 = sim.particles().unwrap().positions;
        let v0 = sim.particles().unwrap().velocities;
        for _ in 0..10 {
            sim.advance().unwrap();
        }
        assert!(
            sim.lost_displacement_fraction() < 1e-6,
            "{}",
            sim.lost_displacement_fraction()
        );
        let x1 = sim.particles().unwrap().positions;
        let max_err = x0
            .iter()
            .zip(&x1)
            .zip(&v0)
            .map(|((a, b), v)| ((b - a) - 10.0 * 1e-7 * v).abs())
            .fold(0.0f64, f64::max);
        assert!(
            max_err < 1e-9,
            "{engine:?}: f64 displacement error {max_err}"
        );
    }
}

#[test]
fn healthy_f32_run_loses_almost_no_displacement() {
    let mut scene = common::scene("tgv2d", &["dx=0.05"]);
    scene.precision = Precision::F32;
    let mut sim = Simulation::new(&scene, &common::cpu()).unwrap();
    for _ in 0..20 {
        sim.advance().unwrap();
    }
    assert!(
        sim.lost_displacement_fraction() < 1e-3,
        "{}",
        sim.lost_displacement_fraction()
    );
    // a flow starting from rest at a fine spacing: the first steps' dt^2 a is below an
    // f32 ulp, which is honest rounding and must not stop the run
    let mut scene = common::scene("rpf2d", &["dx=0.0125", "dt=1.7e-4", "precision=f32"]);
    scene.t_end = 50.0 * 1.7e-4;
    let mut sim = Simulation::new(&scene, &common::cpu()).unwrap();
    while !sim.finished() {
        sim.advance().unwrap();
    }
    eprintln!(
        "RPF f32 from rest, 50 steps: {:.2e} of the displacement lost",
        sim.lost_displacement_fraction()
    );
    assert!(sim.lost_displacement_fraction() < MAX_LOST_DISPLACEMENT);
}

#[test]
fn very_low_reynolds_number_names_the_viscous_bound_or_runs_with_auto_dt() {
    // The Re = 0.015 of Bohaju et al. 2023's RPF run: with U = 1 and H = 1, nu = 1/0.015 = 66.7.
    let scene = common::scene("rpf2d", &["dx=0.05", "fluid.viscosity=66.7"]);
    let mut sim = Simulation::new(&scene, &common::cpu()).unwrap();
    match sim.advance() {
        Err(SphError::TimeStep { limiter, bound, .. }) => {
            assert_eq!(limiter, mrflow_sph::Limiter::Viscous, "{limiter}");
            assert!((bound - 0.125 * 0.05 * 0.05 / 66.7).abs() < 1e-12);
        }
        other => panic!("expected a time-step error, got {other:?}"),
    }
    // with dt chosen by the solver it runs, stays finite, and follows the viscous bound
    let mut auto = scene.clone();
    auto.dt = None;
    let mut sim = Simulation::new(&auto, &common::cpu()).unwrap();
    let dt = sim.next_dt().unwrap();
    assert!((dt - 0.125 * 0.05 * 0.05 / 66.7).abs() < 1e-12, "{dt}");
    for _ in 0..200 {
        sim.advance().unwrap();
    }
    let p = sim.particles().unwrap();
    assert!(p.velocities.iter().all(|v| v.is_finite() && v.abs() < 1e-2));
}

#[test]
fn high_reynolds_number_fails_on_the_acoustic_bound_instead_of_blowing_up() {
    // nu = 1e-4 and g = 10: the flow accelerates freely (u ~ g t) until |v| breaks the
    // acoustic bound of the fixed dt = 5e-4 (|v| > 0.25 h / dt - c0 = 15 at dx = 0.05).
    let scene = common::scene(
        "rpf2d",
        &[
            "dx=0.05",
            "fluid.viscosity=1e-4",
            "body_force.magnitude=10",
            "t_end=2",
        ],
    );
    let mut sim = Simulation::new(&scene, &common::cpu()).unwrap();
    let err = loop {
        match sim.advance() {
            Ok(_) => assert!(sim.step < 4000, "never hit the bound"),
            Err(e) => break e,
        }
    };
    match err {
        SphError::TimeStep { limiter, step, .. } => {
            assert_eq!(limiter, mrflow_sph::Limiter::Acoustic, "{limiter}");
            assert!(step > 10, "{step}");
            let msg = err.to_string();
            assert!(msg.contains("dt = 5e-4"), "{msg}");
        }
        e => panic!("expected a time-step error, got {e}"),
    }
    assert!(sim.last.max_speed.is_finite());
}
