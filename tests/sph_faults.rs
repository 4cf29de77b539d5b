//! Bad states and interrupted runs: NaN stops with the step and the particle, coincident
//! particles give no NaN, an interrupted run resumes to the same result, files are whole.

mod common;

use std::time::Duration;

use mrflow_app::simulate::{Outcome, RunOptions, run_scene};
use mrflow_data::read_trajectory;
use mrflow_sph::{EngineKind, Particles, Simulation, SphError, checkpoint};

#[test]
fn nan_in_a_state_stops_the_run_naming_step_and_particle() {
    for engine in [EngineKind::Fused, EngineKind::Tensor] {
        let mut scene = common::scene("rpf2d", &["dx=0.05"]);
        scene.engine = engine;
        let mut p = Particles::lattice(&scene);
        p.velocities[2 * 17 + 1] = f64::NAN;
        let err = Simulation::from_particles(&scene, p.clone(), 40, 0.02, &common::cpu()).err();
        match err {
            Some(SphError::NonFinite {
                step: 40,
                particle: 17,
                quantity: "velocity",
                ..
            }) => {}
            e => panic!("{engine:?}: unexpected {e:?}"),
        }
        p.velocities[2 * 17 + 1] = 0.0;
        p.positions[2 * 3] = f64::INFINITY;
        let err = Simulation::from_particles(&scene, p, 40, 0.02, &common::cpu()).err();
        assert!(
            matches!(
                err,
                Some(SphError::NonFinite {
                    particle: 3,
                    quantity: "position",
                    ..
                })
            ),
            "{err:?}"
        );
    }
}

#[test]
fn a_state_that_does_not_fit_the_scene_is_an_error() {
    let scene = common::scene("rpf2d", &["dx=0.05"]);
    let mut p = Particles::lattice(&scene);
    p.velocities.pop();
    let err = Simulation::from_particles(&scene, p, 0, 0.0, &common::cpu()).err();
    assert!(matches!(err, Some(SphError::StateShape { .. })), "{err:?}");
    let mut p = Particles::lattice(&scene);
    p.dim = 3;
    let err = Simulation::from_particles(&scene, p, 0, 0.0, &common::cpu()).err();
    assert!(
        matches!(
            err,
            Some(SphError::StateShape {
                expected_dim: 2,
                dim: 3,
                ..
            })
        ),
        "{err:?}"
    );
}

#[test]
fn coincident_particles_give_no_nan() {
    for engine in [EngineKind::Fused, EngineKind::Tensor] {
        let mut scene = common::scene("rpf2d", &["dx=0.05"]);
        scene.engine = engine;
        let mut p = Particles::lattice(&scene);
        // particle 1 on top of particle 0
        p.positions[2] = p.positions[0];
        p.positions[3] = p.positions[1];
        let mut sim = Simulation::from_particles(&scene, p, 0, 0.0, &common::cpu()).unwrap();
        let eval = sim.evaluate().unwrap();
        assert!(
            eval.acceleration.iter().all(|a| a.is_finite()),
            "{engine:?}"
        );
        assert!(eval.density.iter().all(|r| r.is_finite() && *r > 0.0));
        for _ in 0..10 {
            sim.advance().unwrap();
        }
    }
}

#[test]
fn a_diverging_run_keeps_the_frames_written_so_far() {
    // A finished run of 50 steps (6 frames), then its checkpoint poisoned with an infinite
    // velocity and continued to twice the time: the run stops naming the step and the
    // particle, and the dataset still holds the 6 good frames.
    let dir = common::temp_dir("diverge");
    let scene = common::scene("rpf2d", &["dx=0.05", "t_end=0.025", "output.every=10"]);
    let dev = common::cpu();
    let opts = RunOptions {
        flush_interval: Duration::ZERO,
        ..RunOptions::new(&dir, &dev)
    };
    assert_eq!(run_scene(&scene, &opts).unwrap().outcome, Outcome::Complete);
    let ckpt_path = dir.join("checkpoint.npz");
    let (mut snap, frames) = checkpoint::read(&ckpt_path).unwrap();
    assert_eq!((snap.counters.step, frames), (50, 6));
    snap.frame.velocities[2 * 5] = f64::INFINITY;
    checkpoint::write(&ckpt_path, &snap, frames).unwrap();
    let mut longer = scene.clone();
    longer.t_end = 0.05;
    let meta_path = dir.join("metadata.json");
    let mut meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&meta_path).unwrap()).unwrap();
    meta["scene"]["t_end"] = 0.05.into();
    std::fs::write(&meta_path, serde_json::to_vec(&meta).unwrap()).unwrap();
    let err = run_scene(
        &longer,
        &RunOptions {
            resume: true,
            ..opts
        },
    )
    .unwrap_err();
    let msg = format!("{err:#}");
    assert!(
        msg.contains("non-finite velocity of particle 5 at step 50"),
        "{msg}"
    );
    let traj = read_trajectory(&dir.join("trajectory.npz")).unwrap();
    assert_eq!(traj.shape.0, 6, "the six good frames stay");
    assert!(traj.positions.iter().all(|x| x.is_finite()));
}

#[test]
fn interrupted_run_resumes_to_the_same_dataset() {
    // frames every 20 steps; the first invocation stops after 70 steps (between frames),
    // so the resumed one restarts from the checkpoint of step 60 and recomputes 60..70
    let scene = common::scene("rpf2d", &["dx=0.05", "t_end=0.1", "output.every=20"]);
    let dev = common::cpu();
    let opts = |dir, resume, max_steps| RunOptions {
        resume,
        flush_interval: Duration::ZERO,
        max_steps,
        ..RunOptions::new(dir, &dev)
    };
    let straight = common::temp_dir("straight");
    run_scene(&scene, &opts(&straight, false, None)).unwrap();
    let broken = common::temp_dir("broken");
    let first = run_scene(&scene, &opts(&broken, false, Some(70))).unwrap();
    assert_eq!(first.outcome, Outcome::Interrupted);
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(broken.join("metadata.json")).unwrap()).unwrap();
    assert_eq!(meta["complete"], false);
    assert_eq!(meta["n_frames"], 4);
    assert_eq!(
        checkpoint::read(&broken.join("checkpoint.npz"))
            .unwrap()
            .0
            .counters
            .step,
        60
    );
    for e in std::fs::read_dir(&broken).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().to_string();
        assert!(
            !name.ends_with(".tmp"),
            "temporary file left behind: {name}"
        );
    }
    // a different scene may not continue it
    let other = common::scene("rpf2d", &["dx=0.05", "t_end=0.2", "output.every=20"]);
    let err = run_scene(&other, &opts(&broken, true, None)).unwrap_err();
    assert!(format!("{err:#}").contains("different scene"), "{err:#}");
    let second = run_scene(&scene, &opts(&broken, true, None)).unwrap();
    assert_eq!(second.outcome, Outcome::Complete);
    let a = read_trajectory(&straight.join("trajectory.npz")).unwrap();
    let b = read_trajectory(&broken.join("trajectory.npz")).unwrap();
    assert_eq!(a.shape, b.shape);
    assert_eq!(a.times, b.times);
    // the resumed run continues from a bitwise copy of the state: identical results
    assert!(
        a.positions == b.positions && a.velocities == b.velocities,
        "resume changed the trajectory"
    );
}
