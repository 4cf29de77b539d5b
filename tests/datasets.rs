//! The dataset a run writes: layout, metadata, frames, pictures.

mod common;

use std::time::Duration;

use mrflow_app::pictures::dataset_pictures;
use mrflow_app::simulate::{Outcome, RunOptions, run_scene};
use mrflow_data::trajectory::{METADATA, Metadata, TRAJECTORY, read_trajectory};
use mrflow_sph::{Particles, Simulation};

#[test]
fn a_run_writes_metadata_frames_and_pictures() {
    let dir = common::temp_dir("dataset");
    let scene = common::scene("rpf2d", &["dx=0.05", "t_end=0.05", "output.every=25"]);
    let dev = common::cpu();
    let opts = RunOptions {
        flush_interval: Duration::from_secs(3600),
        ..RunOptions::new(&dir, &dev)
    };
    let summary = run_scene(&scene, &opts).unwrap();
    assert_eq!(summary.outcome, Outcome::Complete);
    assert_eq!((summary.steps, summary.frames), (100, 5));

    let meta: Metadata =
        serde_json::from_slice(&std::fs::read(dir.join(METADATA)).unwrap()).unwrap();
    assert_eq!(meta.dim, 2);
    assert_eq!(meta.box_hi, vec![1.0, 2.0]);
    assert_eq!(meta.periodic, vec![true, true]);
    assert_eq!(meta.n_particles, 800);
    assert_eq!(meta.n_frames, 5);
    assert!(meta.complete);
    assert!((meta.dt_frame.unwrap() - 25.0 * 5e-4).abs() < 1e-15);
    assert_eq!(meta.connectivity_radius, 0.036);
    assert_eq!(meta.scene, serde_json::to_value(&scene).unwrap());
    assert_eq!(meta.body_force, scene.body_force);

    let traj = read_trajectory(&dir.join(TRAJECTORY)).unwrap();
    assert_eq!(traj.shape, (5, 800, 2));
    for (k, t) in traj.times.iter().enumerate() {
        assert!(
            (t - k as f64 * 0.0125).abs() < 1e-12,
            "frame {k} at t = {t}"
        );
    }
    // frame 0 is the initial lattice, the last frame the state a direct run reaches
    assert_eq!(
        traj.positions[..1600],
        Particles::lattice(&scene).positions[..]
    );
    let mut sim = Simulation::new(&scene, &common::cpu()).unwrap();
    while !sim.finished() {
        sim.advance().unwrap();
    }
    let last = sim.particles().unwrap();
    assert_eq!(traj.positions[4 * 1600..], last.positions[..]);
    assert_eq!(traj.velocities[4 * 1600..], last.velocities[..]);
    // mass is conserved trivially; momentum grows as the body force says (zero net force
    // in RPF: half the box pushed each way)
    let p = last.momentum();
    assert!(p[0].abs() < 1e-12 && p[1].abs() < 1e-12, "{p:?}");

    let pictures = dataset_pictures(&dir).unwrap();
    let names: Vec<String> = pictures
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().to_string())
        .collect();
    assert_eq!(
        names,
        ["snapshots.png", "kinetic_energy.png", "profile.png"]
    );
    for p in &pictures {
        assert!(common::is_png(p), "{}", p.display());
    }
}

#[test]
fn a_truncated_trajectory_is_an_error_naming_the_file() {
    let dir = common::temp_dir("truncated");
    let scene = common::scene("rpf2d", &["dx=0.05", "t_end=0.01", "output.every=10"]);
    let dev = common::cpu();
    let opts = RunOptions {
        flush_interval: Duration::ZERO,
        ..RunOptions::new(&dir, &dev)
    };
    run_scene(&scene, &opts).unwrap();
    let path = dir.join(TRAJECTORY);
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let err = format!("{:#}", read_trajectory(&path).unwrap_err());
    assert!(err.contains("trajectory.npz"), "{err}");
    let err = format!("{:#}", dataset_pictures(&dir).unwrap_err());
    assert!(err.contains("trajectory.npz"), "{err}");
}

#[test]
fn a_dual_resolution_run_writes_node_slots_with_per_frame_mass_and_type() {
    let dir = common::temp_dir("dual-dataset");
    let scene = common::scene(
        "rpf2d_cross",
        &["dx=0.025", "t_end=0.6", "output.every=100"],
    );
    let dev = common::cpu();
    let summary = run_scene(&scene, &RunOptions::new(&dir, &dev)).unwrap();
    assert_eq!(summary.outcome, Outcome::Complete);
    let meta: Metadata =
        serde_json::from_slice(&std::fs::read(dir.join(METADATA)).unwrap()).unwrap();
    assert!(meta.multi_resolution && meta.complete);
    let traj = read_trajectory(&dir.join(TRAJECTORY)).unwrap();
    let (t, n, d) = traj.shape;
    assert_eq!((n, d), (meta.n_particles, 2));
    assert_eq!(t, summary.frames);
    let (mass, kind) = traj.per_frame.clone().expect("per-frame mass and type");
    let m0: f64 = mass[..n].iter().sum();
    for f in 0..t {
        let p = traj.frame(f);
        let live = kind[f * n..(f + 1) * n].iter().filter(|&&k| k >= 0).count();
        assert_eq!(p.mass.len(), live);
        let m: f64 = p.mass.iter().sum();
        assert!((m - m0).abs() < 1e-12 * m0, "frame {f}: mass {m0} -> {m}");
        // empty slots are zeros, coarse particles weigh four fine ones
        for i in 0..n {
            match kind[f * n + i] {
                -1 => assert_eq!(mass[f * n + i], 0.0),
                0 => assert!((mass[f * n + i] - 0.025f64.powi(2)).abs() < 1e-15),
                4 => assert!((mass[f * n + i] - 0.05f64.powi(2)).abs() < 1e-15),
                k => panic!("type {k}"),
            }
        }
    }
    // particles split and merged between the first and the last frame
    assert_ne!(kind[..n], kind[(t - 1) * n..]);
    // with walls: the node slots (fine 0, coarse 4, empty -1), then the wall particles as
    // LagrangeBench types them (solid 1), at rest, in every frame
    let walled = common::scene(
        "cylinder2d_dual",
        &["dx=0.04", "t_end=0.05", "output.every=50", "dt=0.0005"],
    );
    let walled_dir = common::temp_dir("dual-walled-dataset");
    run_scene(&walled, &RunOptions::new(&walled_dir, &dev)).unwrap();
    let wm: Metadata =
        serde_json::from_slice(&std::fs::read(walled_dir.join(METADATA)).unwrap()).unwrap();
    let wt = read_trajectory(&walled_dir.join(TRAJECTORY)).unwrap();
    let (ft, fnn, _) = wt.shape;
    let (wmass, wkind) = wt.per_frame.clone().unwrap();
    let slots = fnn - wm.wall_particles;
    assert!(wm.wall_particles > 0 && ft >= 2);
    for f in 0..ft {
        let k = &wkind[f * fnn..(f + 1) * fnn];
        assert!(
            k[..slots].iter().all(|t| [-1, 0, 4].contains(t)),
            "frame {f}"
        );
        assert!(
            k[..slots].contains(&4) && k[..slots].contains(&0),
            "frame {f}"
        );
        assert!(k[slots..].iter().all(|&t| t == 1), "frame {f}");
        let v = &wt.velocities[f * fnn * 2..(f + 1) * fnn * 2];
        assert!(v[slots * 2..].iter().all(|&c| c == 0.0));
        let m: f64 = wmass[f * fnn..f * fnn + slots].iter().sum();
        let m0: f64 = wmass[..slots].iter().sum();
        assert!(
            (m - m0).abs() < 1e-12 * m0,
            "frame {f}: fluid mass {m0} -> {m}"
        );
    }
    let pictures = dataset_pictures(&dir).unwrap();
    assert!(pictures.iter().all(|p| common::is_png(p)), "{pictures:?}");
    // stopped after some steps and resumed (twice), the dataset is bit for bit the same
    let split = common::temp_dir("dual-dataset-resumed");
    let mut opts = RunOptions::new(&split, &dev);
    opts.max_steps = Some(350);
    assert_eq!(
        run_scene(&scene, &opts).unwrap().outcome,
        Outcome::Interrupted
    );
    opts.resume = true;
    assert_eq!(
        run_scene(&scene, &opts).unwrap().outcome,
        Outcome::Interrupted
    );
    opts.max_steps = None;
    assert_eq!(run_scene(&scene, &opts).unwrap().outcome, Outcome::Complete);
    let again = read_trajectory(&split.join(TRAJECTORY)).unwrap();
    assert_eq!(again.shape, traj.shape);
    assert_eq!(again.times, traj.times);
    assert_eq!(again.positions, traj.positions);
    assert_eq!(again.velocities, traj.velocities);
    assert_eq!(again.per_frame, traj.per_frame);
    // resuming it with the scene made single-resolution is refused, naming the file
    let mut single = scene.clone();
    single.multi_resolution = None;
    opts.max_steps = Some(1);
    let e = format!("{:#}", run_scene(&single, &opts).unwrap_err());
    assert!(
        e.contains("metadata.json") && e.contains("different scene"),
        "{e}"
    );
}
