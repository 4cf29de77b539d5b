#![cfg(feature = "hdf5")]
//! The LagrangeBench layout on two real datasets written by other tools
//! (`data/fixtures/`, copies of the team's shared data so a checkout is self-contained):
//! content, round trip, and the errors for broken inputs.

use std::path::{Path, PathBuf};

use mrflow_data::lagrangebench::{METADATA, read, read_meta, read_split, write, write_splits};
use mrflow_data::{LearnDataset, SplitName};
use mrflow_graphs::BodyForce as ExternalForce;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/fixtures");

fn rpf() -> PathBuf {
    Path::new(DATA).join("lagrangebench_2D_RPF_3200_smoke")
}

fn lj() -> PathBuf {
    Path::new(DATA).join("lagrangebench_3D_LJ_3_1214every1")
}

/// A fresh, empty directory under the system temp dir, unique to this process and test.
fn temp_dir(name: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let dir = std::env::temp_dir().join(format!(
        "mrflow-lagrangebench-{}-{name}-{nanos}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `src`'s metadata and split files copied into a fresh temp dir.
fn copy_dataset(src: &Path, name: &str) -> PathBuf {
    let dir = temp_dir(name);
    for f in [METADATA, "train.h5", "valid.h5", "test.h5"] {
        std::fs::copy(src.join(f), dir.join(f)).unwrap();
    }
    dir
}

/// `dir/metadata.json` edited by `edit`.
fn edit_metadata(dir: &Path, edit: impl FnOnce(&mut serde_json::Map<String, serde_json::Value>)) {
    let path = dir.join(METADATA);
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    edit(v.as_object_mut().unwrap());
    std::fs::write(&path, serde_json::to_vec(&v).unwrap()).unwrap();
}

fn all_inside_bounds(ds: &LearnDataset) -> bool {
    let m = &ds.meta;
    [&ds.train, &ds.valid, &ds.test].iter().all(|s| {
        s.sequences.iter().all(|q| {
            q.positions.chunks(m.dim).all(|p| {
                p.iter()
                    .zip(&m.bounds)
                    .all(|(&x, [lo, hi])| *lo <= x as f64 && x as f64 <= *hi)
            })
        })
    })
}

/// Positions compared bit for bit, everything else with `==`.
fn assert_identical(a: &LearnDataset, b: &LearnDataset) {
    assert_eq!(a.meta, b.meta);
    for split in [SplitName::Train, SplitName::Valid, SplitName::Test] {
        let (sa, sb) = (a.split(split), b.split(split));
        assert_eq!(sa.sequences.len(), sb.sequences.len(), "{split:?}");
        for (qa, qb) in sa.sequences.iter().zip(&sb.sequences) {
            assert_eq!((qa.n_frames, qa.n_particles), (qb.n_frames, qb.n_particles));
            assert_eq!(qa.particle_type, qb.particle_type);
            assert!(
                qa.positions
                    .iter()
                    .zip(&qb.positions)
                    .all(|(x, y)| x.to_bits() == y.to_bits())
                    && qa.positions.len() == qb.positions.len(),
                "{split:?} positions differ"
            );
        }
    }
    assert_eq!(a, b);
}

#[test]
fn rpf_2d_content() {
    let ds = read(&rpf()).unwrap();
    let m = &ds.meta;
    assert_eq!(m.dim, 2);
    assert_eq!(m.dt, 0.0005 * 100.0);
    assert!((m.dt - 0.05).abs() < 1e-15);
    assert_eq!(m.dx, 0.025);
    assert_eq!(m.bounds, vec![[0.0, 1.0], [0.0, 2.0]]);
    assert_eq!(m.periodic, vec![true, true]);
    assert_eq!(m.connectivity_radius, 0.036);
    assert_eq!(
        m.external_force,
        Some(ExternalForce::ReversePoiseuille { magnitude: 1.0 })
    );
    let stats = m.stats.as_ref().unwrap();
    assert_eq!(
        stats.velocity.mean,
        vec![0.00015476347471121699, -4.315979865165964e-11]
    );
    assert_eq!(
        stats.acceleration.std,
        vec![0.0005749717820435762, 0.00026418568450026214]
    );

    // metadata.json says sequence_length_train = 51 (steps); the file holds 52 frames.
    let frames: Vec<Vec<(usize, usize)>> = [&ds.train, &ds.valid, &ds.test]
        .iter()
        .map(|s| {
            s.sequences
                .iter()
                .map(|q| (q.n_frames, q.n_particles))
                .collect()
        })
        .collect();
    assert_eq!(
        frames,
        vec![vec![(52, 3200)], vec![(26, 3200)], vec![(26, 3200)]]
    );
    let train = &ds.train.sequences[0];
    assert_eq!(train.positions.len(), 52 * 3200 * 2);
    // particle_type is int64 in this file; all fluid.
    assert!(train.particle_type.iter().all(|&t| t == 0));
    assert!(all_inside_bounds(&ds));

    // python3 -c "import h5py, numpy as np; f = h5py.File('train.h5'); \
    //   p = f['00000/position']; print(p[0,0].tolist(), [hex(x) for x in p[0,0].view(np.uint32)], p[-1,-1].tolist())"
    // -> [0.014856027439236641, 0.004376034252345562] ['0x3c7366b2', '0x3b8f64d6']
    //    [0.9410495758056641, 0.0037933008279651403]
    assert_eq!(
        train.frame(0, 2)[..2]
            .iter()
            .map(|x| x.to_bits())
            .collect::<Vec<_>>(),
        vec![0x3c7366b2, 0x3b8f64d6]
    );
    assert_eq!(train.frame(0, 2)[0] as f64, 0.014856027439236641);
    let last = train.frame(51, 2);
    assert_eq!(
        [last[last.len() - 2] as f64, last[last.len() - 1] as f64],
        [0.9410495758056641, 0.0037933008279651403]
    );
}

#[test]
fn lj_3d_content() {
    let ds = read(&lj()).unwrap();
    let m = &ds.meta;
    assert_eq!(m.dim, 3);
    // No write_every key: frames are solver steps.
    assert_eq!(m.dt, 0.005);
    assert_eq!(m.bounds, vec![[0.0, 5.0]; 3]);
    assert_eq!(m.periodic, vec![true; 3]);
    assert_eq!(m.connectivity_radius, 3.0);
    assert_eq!(m.external_force, None);
    assert!(m.stats.is_some());
    let shapes: Vec<(usize, usize)> = [&ds.train, &ds.valid, &ds.test]
        .iter()
        .flat_map(|s| s.sequences.iter().map(|q| (q.n_frames, q.n_particles)))
        .collect();
    assert_eq!(shapes, vec![(1214, 3), (405, 3), (405, 3)]);
    // particle_type is int32 in this file.
    assert_eq!(ds.train.sequences[0].particle_type, vec![0, 0, 0]);
    assert!(all_inside_bounds(&ds));
    // h5py: f['00000/position'][0,0].tolist() -> [0.7008499503135681, 0.7021504640579224,
    // 0.6958580613136292]
    let first: Vec<f64> = ds.train.sequences[0].frame(0, 3)[..3]
        .iter()
        .map(|&x| x as f64)
        .collect();
    assert_eq!(
        first,
        vec![0.7008499503135681, 0.7021504640579224, 0.6958580613136292]
    );

    // One split alone gives the same trajectories.
    let valid = read_split(&lj(), SplitName::Valid, &read_meta(&lj()).unwrap()).unwrap();
    assert_eq!(valid, ds.valid);
}

#[test]
fn round_trip_is_identical_for_both_datasets() {
    for (name, src) in [("rpf", rpf()), ("lj", lj())] {
        let first = read(&src).unwrap();
        let dir = temp_dir(&format!("roundtrip-{name}"));
        let out = dir.join("written"); // write creates the directory
        write(&out, &first).unwrap();
        let second = read(&out).unwrap();
        assert_identical(&first, &second);

        // LagrangeBench's keys, with the frame time as dt.
        let meta: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join(METADATA)).unwrap()).unwrap();
        assert_eq!(meta["write_every"], 1);
        assert_eq!(meta["num_trajs_train"], 1);
        assert_eq!(
            meta["num_particles_max"],
            first.train.sequences[0].n_particles
        );
        assert_eq!(
            meta["periodic_boundary_conditions"],
            serde_json::json!([true, true, true])
        );
        assert_eq!(
            meta["sequence_length_train"],
            first.train.sequences[0].n_frames - 1
        );
        let is_rpf = first.meta.external_force.is_some();
        assert_eq!(meta["case"] == "RPF", is_rpf);
        assert_eq!(out.join("force.py").exists(), is_rpf);
        // No temporary files left behind.
        let mut names: Vec<String> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        let mut expected = vec!["metadata.json", "test.h5", "train.h5", "valid.h5"];
        if is_rpf {
            expected.insert(0, "force.py");
        }
        assert_eq!(names, expected);

        // Writing again over the same directory is fine, and stays identical.
        write(&out, &second).unwrap();
        assert_identical(&first, &read(&out).unwrap());
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn writing_one_split_leaves_no_empty_split_files() {
    // LagrangeBench's H5Dataset fails on a split file without trajectories (it reads
    // `00000/position`), so a rollout's predicted split is written alone
    let ds = read(&rpf()).unwrap();
    let dir = temp_dir("one-split");
    write(&dir, &ds).unwrap();
    let mut only_test = ds.clone();
    only_test.train = Default::default();
    only_test.valid = Default::default();
    write_splits(&dir, &only_test, &[SplitName::Test]).unwrap();
    assert!(!dir.join("train.h5").exists() && !dir.join("valid.h5").exists());
    let meta = read_meta(&dir).unwrap();
    assert_eq!(read_split(&dir, SplitName::Test, &meta).unwrap(), ds.test);
    let err = format!("{:#}", read(&dir).unwrap_err());
    assert!(err.contains("train.h5") && err.contains("missing"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn truncated_h5_fails_naming_the_file() {
    let dir = copy_dataset(&rpf(), "truncated");
    let path = dir.join("valid.h5");
    let len = std::fs::metadata(&path).unwrap().len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(&path)
        .unwrap()
        .set_len(len / 2)
        .unwrap();
    let err = format!("{:#}", read(&dir).unwrap_err());
    assert!(err.contains("valid.h5"), "{err}");
    assert!(err.contains("truncated or corrupt"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn missing_split_fails_naming_the_file() {
    let dir = copy_dataset(&lj(), "missing-split");
    std::fs::remove_file(dir.join("test.h5")).unwrap();
    let err = format!("{:#}", read(&dir).unwrap_err());
    assert!(err.contains("test.h5") && err.contains("missing"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn wrong_dim_fails_naming_the_mismatch() {
    let dir = copy_dataset(&rpf(), "wrong-dim");
    // dim 3 with only two bounds: the bounds are too short.
    edit_metadata(&dir, |m| {
        m.insert("dim".into(), 3.into());
    });
    let err = format!("{:#}", read(&dir).unwrap_err());
    assert!(err.contains(METADATA), "{err}");
    assert!(
        err.contains("key `bounds`") && err.contains("has 2 entries") && err.contains("dim = 3"),
        "{err}"
    );

    // dim 3 with three bounds (and no 2D statistics): the position arrays disagree.
    edit_metadata(&dir, |m| {
        m.insert(
            "bounds".into(),
            serde_json::json!([[0.0, 1.0], [0.0, 2.0], [0.0, 1.0]]),
        );
        for key in ["vel_mean", "vel_std", "acc_mean", "acc_std"] {
            m.remove(key);
        }
    });
    let err = format!("{:#}", read(&dir).unwrap_err());
    assert!(err.contains("train.h5"), "{err}");
    assert!(err.contains("group \"00000\""), "{err}");
    assert!(
        err.contains("position has 2 components per particle")
            && err.contains("[52, 3200, 2]")
            && err.contains("dim = 3"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn missing_metadata_key_fails_naming_the_key() {
    let dir = copy_dataset(&lj(), "missing-key");
    edit_metadata(&dir, |m| {
        m.remove("default_connectivity_radius");
    });
    let err = format!("{:#}", read(&dir).unwrap_err());
    assert!(err.contains(METADATA), "{err}");
    assert!(
        err.contains("missing field `default_connectivity_radius`"),
        "{err}"
    );

    std::fs::write(dir.join(METADATA), b"{\"dim\": 3,").unwrap();
    let err = format!("{:#}", read(&dir).unwrap_err());
    assert!(
        err.contains(METADATA) && err.contains("EOF while parsing"),
        "{err}"
    );

    std::fs::remove_file(dir.join(METADATA)).unwrap();
    let err = format!("{:#}", read(&dir).unwrap_err());
    assert!(err.contains(METADATA), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A dataset made by our solver, written in the LagrangeBench layout (with the training
/// statistics), reads back identically.
#[test]
fn a_dataset_mrflow_writes_reads_back_identically() {
    let src = temp_dir("ours-src");
    let mut scene = mrflow_sph::Scene::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/scenes/rpf2d.yaml"),
        &[
            "dx=0.1".into(),
            "t_end=0.6".into(),
            "output.connectivity_radius=0.145".into(),
        ],
    )
    .unwrap();
    scene.seed = 3;
    let device = burn::tensor::Device::flex();
    mrflow_app::simulate::run_scene(
        &scene,
        &mrflow_app::simulate::RunOptions::new(&src, &device),
    )
    .unwrap();
    let mut ours = mrflow_data::mrflow::read(&src, [0.5, 0.25], 3).unwrap();
    ours.meta.stats = Some(mrflow_data::window::statistics(&ours.meta, &ours.train).unwrap());
    assert_eq!(ours.train.sequences[0].n_particles, 200);
    assert_eq!(
        ours.meta.external_force,
        Some(ExternalForce::ReversePoiseuille { magnitude: 1.0 })
    );
    let out = temp_dir("ours-lb");
    write(&out, &ours).unwrap();
    let back = read(&out).unwrap();
    assert_eq!(back, ours);
}

/// Trains `cfg` into `run` on `device` from scratch, silently.
fn train_quietly(
    cfg: &mrflow_learn::RunConfig,
    run: &Path,
    device: &burn::tensor::Device,
) -> mrflow_learn::TrainSummary {
    mrflow_learn::train_gns(
        cfg,
        &mrflow_learn::TrainOptions {
            run,
            resume: false,
            device,
            interrupt: std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false)),
            max_steps: None,
            engine: mrflow_learn::Engine::Auto,
        },
        &mut mrflow_learn::Silent,
    )
    .unwrap()
}

/// Training runs on LagrangeBench's data: our statistics of its training split match
/// numpy's, and a few steps on the JAX-SPH RPF-2D run in `data/fixtures` give a finite loss
/// and validation MSE.
#[test]
fn training_reads_the_lagrangebench_rpf_dataset() {
    let ds = read(&rpf()).unwrap();
    let ours = mrflow_data::window::statistics(&ds.meta, &ds.train).unwrap();
    // p = h5py.File('train.h5')['00000']['position'][:].astype(np.float64)
    // v = np.diff(p, axis=0); v -= [1, 2] * np.round(v / [1, 2]); v.reshape(-1, 2).std(0)
    //   -> [0.03014506, 0.00045671]; np.diff(v, axis=0).reshape(-1, 2).std(0)
    //   -> [0.00086576, 0.0001789]
    // (the statistics shipped in metadata.json, vel_std [0.0364, 0.000605], are not those of
    // this cut: LagrangeBench computed them on the run before it was shortened)
    for (got, want) in [
        (ours.velocity.std[0], 0.03014506),
        (ours.velocity.std[1], 0.00045671),
        (ours.acceleration.std[0], 0.00086576),
        (ours.acceleration.std[1], 0.0001789),
    ] {
        assert!((got / want - 1.0).abs() < 1e-4, "{got} vs numpy {want}");
    }
    let cfg = mrflow_learn::RunConfig::from_yaml(
        &format!(
            "data:\n  source: {{format: lagrangebench, path: {}}}\nmodel: {{latent: 16, hidden_layers: 1, processor: {{kind: shared, steps: 1}}}}\nschedule: {{steps: 3, checkpoint_every: 3, log_every: 1, validate_every: 3, validation_steps: 2}}\n",
            rpf().display()
        ),
        Path::new("inline.yaml"),
        &[],
    )
    .unwrap();
    let run = temp_dir("lb-train");
    let device = burn::tensor::Device::flex();
    let s = train_quietly(&cfg, &run, &device);
    assert_eq!(s.step, 3);
    assert!(s.last_loss.is_finite());
    let lines = mrflow_learn::RunDir::new(&run).metrics().unwrap();
    // the default validation rolls out 4 evenly spaced windows of 6 + 2 frames (fewer only
    // when the split has fewer)
    assert!(lines.iter().any(|l| matches!(
        l,
        mrflow_learn::MetricLine::Valid { mse5, windows, steps: 2, .. }
            if mse5.is_finite() && (1..=4).contains(windows)
    )));
}

/// Runs `configs/scenes/{scene}` with `overrides` into a fresh directory named `name`.
fn simulate(name: &str, scene: &str, overrides: &[&str]) -> (mrflow_sph::Scene, PathBuf) {
    let src = temp_dir(name);
    let overrides: Vec<String> = overrides.iter().map(|o| o.to_string()).collect();
    let scene = mrflow_sph::Scene::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("configs/scenes")
            .join(scene),
        &overrides,
    )
    .unwrap();
    let device = burn::tensor::Device::flex();
    mrflow_app::simulate::run_scene(
        &scene,
        &mrflow_app::simulate::RunOptions::new(&src, &device),
    )
    .unwrap();
    (scene, src)
}

/// A walled scene's dataset carries its wall particles after the fluid's, typed as
/// LagrangeBench types them (1 at rest, 2 the lid), fixed in place; reading it for
/// learning keeps the types, the statistics are the fluid's, and the LagrangeBench layout
/// reads back identically. A model trains on it and its rollouts keep the walls where
/// they are.
#[test]
fn a_walled_dataset_types_its_wall_particles_as_lagrangebench() {
    use mrflow_data::trajectory::{FLUID, MOVING_WALL, SOLID_WALL};
    let (scene, src) = simulate(
        "walled-src",
        "ldc2d.yaml",
        &["dx=0.1", "t_end=0.8", "output.every=100"],
    );
    let device = burn::tensor::Device::flex();
    let meta = mrflow_data::trajectory::Metadata::read(&src).unwrap();
    let walls = mrflow_sph::walls::WallParticles::of(&scene);
    // 10 x 10 fluid, 3 layers of wall particles around, the corners included
    assert_eq!(walls.len(), 16 * 16 - 100);
    assert_eq!((meta.n_particles, meta.wall_particles), (256, 156));
    let traj =
        mrflow_data::read_trajectory(&src.join(mrflow_data::trajectory::TRAJECTORY)).unwrap();
    assert_eq!(traj.shape, (21, 256, 2));
    let types = &traj.particle_type;
    assert!(types[..100].iter().all(|&t| t == FLUID));
    // the lid (listed first) owns the top corners: 3 rows of 16
    let lid = types.iter().filter(|&&t| t == MOVING_WALL).count();
    assert_eq!(lid, 48);
    assert_eq!(
        types[100..].iter().filter(|&&t| t == SOLID_WALL).count(),
        156 - 48
    );
    for t in 0..21 {
        let f = &traj.positions[t * 512..(t + 1) * 512];
        assert_eq!(&f[200..], &walls.positions[..], "frame {t}: walls moved");
        assert_eq!(
            traj.frame(t).positions.len(),
            200,
            "frame {t}: the fluid only"
        );
    }
    for (k, v) in traj.velocities[200..512].chunks_exact(2).enumerate() {
        let expected = if types[100 + k] == MOVING_WALL {
            [1.0, 0.0]
        } else {
            [0.0, 0.0]
        };
        assert_eq!(v, expected, "wall particle {k}");
    }
    let mut ours = mrflow_data::mrflow::read(&src, [0.5, 0.25], 3).unwrap();
    assert_eq!(ours.train.sequences[0].particle_type, traj.particle_type);
    let stats = mrflow_data::window::statistics(&ours.meta, &ours.train).unwrap();
    // the walls do not dilute the fluid's statistics: the same as over the fluid alone
    let mut fluid_only = ours.train.clone();
    for s in &mut fluid_only.sequences {
        let keep: Vec<usize> = (0..s.n_particles)
            .filter(|&i| s.particle_type[i] == FLUID)
            .collect();
        s.positions = (0..s.n_frames)
            .flat_map(|t| {
                let frame = &s.positions[t * s.n_particles * 2..(t + 1) * s.n_particles * 2];
                keep.iter()
                    .flat_map(|&i| frame[2 * i..2 * i + 2].to_vec())
                    .collect::<Vec<f32>>()
            })
            .collect();
        s.particle_type = vec![FLUID; keep.len()];
        s.n_particles = keep.len();
    }
    assert_eq!(
        stats,
        mrflow_data::window::statistics(&ours.meta, &fluid_only).unwrap()
    );
    ours.meta.stats = Some(stats);
    let out = temp_dir("walled-lb");
    write(&out, &ours).unwrap();
    let back = read(&out).unwrap();
    assert_eq!(back, ours);
    assert_eq!(back.train.sequences[0].particle_type, traj.particle_type);

    // a few training steps on it, then a rollout: the walls stay, the fluid moves
    let cfg = mrflow_learn::RunConfig::from_yaml(
        &format!(
            "data:\n  source: {{format: mrflow, path: {}, split: [0.5, 0.25]}}\nmodel: {{latent: 16, hidden_layers: 1, processor: {{kind: shared, steps: 1}}}}\nschedule: {{steps: 3, checkpoint_every: 3, log_every: 1, validate_every: 0}}\n",
            src.display()
        ),
        Path::new("inline.yaml"),
        &[],
    )
    .unwrap();
    let run = temp_dir("walled-train");
    let s = train_quietly(&cfg, &run, &device);
    assert!(s.last_loss.is_finite(), "{}", s.last_loss);
    let sim = mrflow_learn::LearnedSimulator::load(
        &run,
        &mrflow_learn::RunDir::new(&run).weights(3),
        &device,
    )
    .unwrap();
    let seq = &ours.train.sequences[0];
    let t = sim.input_frames();
    let len = seq.n_particles * 2;
    let pred = sim
        .rollout(
            &seq.positions[..t * len],
            &seq.particle_type,
            3,
            &device,
            |_| (),
        )
        .unwrap();
    let last = &seq.positions[(t - 1) * len..t * len];
    for k in 0..3 {
        let frame = &pred[k * len..(k + 1) * len];
        assert_eq!(
            &frame[200..],
            &last[200..],
            "step {k}: a wall particle moved"
        );
        assert!(
            frame[..200] != last[..200],
            "step {k}: the fluid did not move"
        );
    }
}

/// A scene's solid body (the cylinder) reaches the dataset's metadata in both layouts and
/// the learned simulator's features, as the geometry the solver built its wall particles
/// from: every wall particle of the disc lies inside it, within the wall's thickness of
/// its surface, and every fluid particle outside it.
#[test]
fn a_body_in_the_scene_is_in_the_dataset_and_the_features() {
    use mrflow_data::trajectory::FLUID;
    use mrflow_graphs::SolidBody;
    let (scene, src) = simulate(
        "body-src",
        "cylinder2d.yaml",
        &["dx=0.05", "t_end=0.05", "output.every=10"],
    );
    let device = burn::tensor::Device::flex();
    let disc = SolidBody::Disc {
        centre: vec![0.6, 0.4],
        radius: 0.1,
    };
    let mut ours = mrflow_data::mrflow::read(&src, [0.5, 0.25], 3).unwrap();
    assert_eq!(ours.meta.bodies, vec![disc.clone()]);
    // the geometry the solver used: fluid outside, the disc's wall particles inside it
    let bx = ours.meta.periodic_box().unwrap();
    let seq = &ours.train.sequences[0];
    let thickness = 3.0 * scene.h_factor * scene.dx;
    let (mut fluid, mut in_disc) = (0, 0);
    for (i, &t) in seq.particle_type.iter().enumerate() {
        let x = [seq.positions[2 * i] as f64, seq.positions[2 * i + 1] as f64];
        let d = disc.surface(&x, &bx).distance;
        if t == FLUID {
            assert!(
                d > 0.0,
                "fluid particle {i} at {x:?} is {d} inside the disc"
            );
            fluid += 1;
        } else if x[1] > 0.0 && x[1] < 0.8 {
            // not behind the channel's sides: the disc's
            assert!(
                d < 0.0 && d > -thickness - 1e-6,
                "wall particle {i} at {x:?}: {d} from the disc's surface"
            );
            in_disc += 1;
        }
    }
    assert!(
        fluid > 0 && in_disc > 0,
        "{fluid} fluid, {in_disc} disc wall particles"
    );
    // the LagrangeBench layout carries it
    ours.meta.stats = Some(mrflow_data::window::statistics(&ours.meta, &ours.train).unwrap());
    let out = temp_dir("body-lb");
    write(&out, &ours).unwrap();
    let text = std::fs::read_to_string(out.join(METADATA)).unwrap();
    assert!(text.contains("\"mrflow_bodies\""), "{text}");
    assert_eq!(read(&out).unwrap(), ours);
    // and the features of a model trained on it: three more node features for the disc
    let cfg = mrflow_learn::RunConfig::from_yaml(
        &format!(
            "data:\n  source: {{format: mrflow, path: {}, split: [0.5, 0.25]}}\nmodel: {{latent: 16, hidden_layers: 1, processor: {{kind: shared, steps: 1}}}}\nschedule: {{steps: 2, checkpoint_every: 2, log_every: 1, validate_every: 0}}\n",
            src.display()
        ),
        Path::new("inline.yaml"),
        &[],
    )
    .unwrap();
    let run = temp_dir("body-train");
    let s = train_quietly(&cfg, &run, &device);
    assert!(s.last_loss.is_finite(), "{}", s.last_loss);
    let spec = mrflow_learn::ModelSpec::read(&run).unwrap();
    assert_eq!(spec.features.bodies, vec![disc]);
    let without = mrflow_layers::featurize::Features {
        bodies: vec![],
        ..spec.features.clone()
    };
    assert_eq!(spec.features.node_width(), without.node_width() + 3);
    // rollouts with them: the fused CPU engine and Burn's operations alike
    let mut sim = mrflow_learn::LearnedSimulator::load(
        &run,
        &mrflow_learn::RunDir::new(&run).weights(2),
        &device,
    )
    .unwrap();
    let seq = &ours.train.sequences[0];
    let t = sim.input_frames();
    let len = seq.n_particles * 2;
    let mut roll = |engine| {
        sim.engine = engine;
        sim.rollout(
            &seq.positions[..t * len],
            &seq.particle_type,
            3,
            &device,
            |_| (),
        )
        .unwrap()
    };
    let (burn, fused) = (
        roll(mrflow_learn::Engine::Burn),
        roll(mrflow_learn::Engine::Fused),
    );
    let worst = burn
        .iter()
        .zip(&fused)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "engines differ by {worst}");
}
