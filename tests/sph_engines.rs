//! The fused CPU engine and the tensor engine compute the same equations: they agree to
//! round-off on a disordered state, step after step; and forces conserve momentum.

mod common;

use mrflow_sph::{EngineKind, Particles, Precision, Simulation};

/// The RPF lattice at dx = 0.05 with positions jittered by up to 0.3 dx and a random
/// velocity field, so every kernel branch and the pressure and viscous terms are exercised.
fn disordered(scene: &mrflow_sph::Scene) -> Particles {
    let mut p = Particles::lattice(scene);
    let mut state = 12345u64;
    let mut rnd = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    for x in p.positions.iter_mut() {
        *x += 0.6 * scene.dx * rnd();
    }
    for v in p.velocities.iter_mut() {
        *v = 0.5 * rnd();
    }
    // keep them in the box
    for i in 0..p.len() {
        for k in 0..2 {
            let l = scene.box_size[k];
            p.positions[2 * i + k] = p.positions[2 * i + k].rem_euclid(l);
        }
    }
    p
}

fn run(
    engine: EngineKind,
    precision: Precision,
    steps: usize,
    device: &burn::tensor::Device,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    run_at(0.05, &[], engine, precision, steps, device)
}

/// [`run`] at spacing `dx`, with scene `overrides`.
fn run_at(
    dx: f64,
    overrides: &[&str],
    engine: EngineKind,
    precision: Precision,
    steps: usize,
    device: &burn::tensor::Device,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let dx = format!("dx={dx}");
    let mut o = vec![dx.as_str(), "dt=0.0002"];
    o.extend_from_slice(overrides);
    let mut scene = common::scene("rpf2d", &o);
    scene.engine = engine;
    scene.precision = precision;
    let p = disordered(&scene);
    let mut sim = Simulation::from_particles(&scene, p, 0, 0.0, device).unwrap();
    let density = sim.evaluate().unwrap().density;
    for _ in 0..steps {
        sim.advance().unwrap();
    }
    let q = sim.particles().unwrap();
    (density, q.positions, q.velocities)
}

#[test]
fn fused_and_tensor_engines_agree_to_round_off_in_f64() {
    let dev = common::cpu();
    let (rho_f, x_f, v_f) = run(EngineKind::Fused, Precision::F64, 20, &dev);
    let (rho_t, x_t, v_t) = run(EngineKind::Tensor, Precision::F64, 20, &dev);
    let (e_rho, e_x, e_v) = (
        common::rel_max_diff(&rho_t, &rho_f),
        common::rel_max_diff(&x_t, &x_f),
        common::rel_max_diff(&v_t, &v_f),
    );
    eprintln!(
        "fused vs tensor f64 after 20 steps: density {e_rho:.2e}, positions {e_x:.2e}, velocities {e_v:.2e}"
    );
    // measured: 5e-16, 1e-17, 7e-16
    assert!(
        e_rho < 1e-14 && e_x < 1e-14 && e_v < 1e-13,
        "{e_rho} {e_x} {e_v}"
    );
}

#[test]
fn engines_agree_with_the_transport_velocity() {
    let dev = common::cpu();
    let tv = ["transport_velocity.time_scale=0.5"];
    let (rho_f, x_f, v_f) = run_at(0.05, &tv, EngineKind::Fused, Precision::F64, 20, &dev);
    let (rho_t, x_t, v_t) = run_at(0.05, &tv, EngineKind::Tensor, Precision::F64, 20, &dev);
    let (_, x_plain, _) = run(EngineKind::Fused, Precision::F64, 20, &dev);
    let (e_rho, e_x, e_v) = (
        common::rel_max_diff(&rho_t, &rho_f),
        common::rel_max_diff(&x_t, &x_f),
        common::rel_max_diff(&v_t, &v_f),
    );
    let moved = common::rel_max_diff(&x_f, &x_plain);
    eprintln!(
        "with transport velocity, fused vs tensor: density {e_rho:.2e}, positions {e_x:.2e}, \
         velocities {e_v:.2e}; shift moved positions by {moved:.2e} (relative)"
    );
    // measured: 5e-16, 1e-16, 3e-15
    assert!(
        e_rho < 1e-14 && e_x < 1e-14 && e_v < 1e-13,
        "{e_rho} {e_x} {e_v}"
    );
    // and the shift really acts on a disordered state
    assert!(moved > 1e-6, "{moved}");
}

/// A box with a sliding lid, a free-slip side, a body force, the transport velocity and a
/// disc inside; `WALLED_3D` the same in 3D, periodic along z, with a sphere.
const WALLED: &str = r#"
name: walled
box: [1.0, 1.0]
periodic: [false, false]
dx: 0.05
fluid: {density: 1.0, viscosity: 0.05, sound_speed: 10.0, background_pressure: 1.0}
body_force: {kind: constant, acceleration: [0.3, -1.0]}
transport_velocity: {time_scale: 0.5}
walls:
  - {kind: side, axis: 1, side: high, velocity: [1.0, 0.0]}
  - {kind: side, axis: 1, side: low}
  - {kind: side, axis: 0, side: low, slip: free_slip}
  - {kind: side, axis: 0, side: high}
  - {kind: disc, centre: [0.45, 0.5], radius: 0.2}
position_noise: 0.3
dt: 0.0002
t_end: 1.0
output: {every: 10}
"#;

/// A channel periodic along x with a disc, driven by a damping zone with a parabolic
/// target and a ramp (the Schaefer & Turek channel in small).
const DAMPED: &str = r#"
name: damped
box: [1.5, 0.5]
periodic: [true, false]
dx: 0.05
fluid: {density: 1.0, viscosity: 0.05, sound_speed: 10.0}
transport_velocity: {time_scale: 0.5}
walls:
  - {kind: side, axis: 1, side: low}
  - {kind: side, axis: 1, side: high}
  - {kind: disc, centre: [0.4, 0.24], radius: 0.1}
damping: {axis: 0, span: [0.9, 1.5], rate: 40.0, target: {kind: parabolic, mean_velocity: 1.0, across: 1}, ramp: 0.005}
position_noise: 0.3
dt: 0.0002
t_end: 1.0
output: {every: 10}
"#;

const WALLED_3D: &str = r#"
name: walled3d
box: [1.0, 1.0, 0.8]
periodic: [false, false, true]
dx: 0.1
fluid: {density: 1.0, viscosity: 0.05, sound_speed: 10.0, background_pressure: 1.0}
body_force: {kind: constant, acceleration: [0.3, -1.0, 0.2]}
transport_velocity: {time_scale: 0.5}
walls:
  - {kind: side, axis: 1, side: high, velocity: [0.8, 0.0, 0.5]}
  - {kind: side, axis: 1, side: low}
  - {kind: side, axis: 0, side: low, slip: free_slip}
  - {kind: side, axis: 0, side: high}
  - {kind: sphere, centre: [0.45, 0.5, 0.4], radius: 0.25}
position_noise: 0.3
dt: 0.0002
t_end: 1.0
output: {every: 10}
"#;

/// A free surface: a column of water (hydrostatic masses, gamma = 7) in a tank with a
/// disc, under gravity and Monaghan's artificial viscosity.
const FREE_SURFACE: &str = r#"
name: column
box: [1.0, 1.0]
periodic: [false, false]
dx: 0.05
fluid:
  density: 1.0
  viscosity: 0.01
  sound_speed: 10.0
  gamma: 7.0
  artificial_viscosity: 0.2
  region: {lo: [0.0, 0.0], hi: [0.6, 0.7]}
body_force: {kind: constant, acceleration: [0.0, -1.0]}
walls:
  - {kind: side, axis: 1, side: low}
  - {kind: side, axis: 0, side: low, slip: free_slip}
  - {kind: side, axis: 0, side: high}
  - {kind: disc, centre: [0.65, 0.3], radius: 0.15}
position_noise: 0.2
dt: 0.0002
t_end: 1.0
output: {every: 10}
"#;

/// What [`walled`] returns: the fluid's density and the wall forces at the start, the
/// positions and velocities after the steps.
type Walled = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>);

/// A disordered, moving fluid in the walled scene `text` on `engine` in `precision` on
/// `device` for `steps` steps.
fn walled(
    text: &str,
    engine: EngineKind,
    precision: Precision,
    steps: usize,
    device: &burn::tensor::Device,
) -> Walled {
    let mut scene =
        mrflow_sph::Scene::from_yaml(text, std::path::Path::new("walled.yaml"), &[]).unwrap();
    scene.engine = engine;
    scene.precision = precision;
    let mut p = Particles::lattice(&scene);
    for (k, v) in p.velocities.iter_mut().enumerate() {
        *v = 0.3 * (k as f64 * 0.37).sin();
    }
    let mut sim = Simulation::from_particles(&scene, p, 0, 0.0, device).unwrap();
    let e = sim.evaluate().unwrap();
    for _ in 0..steps {
        sim.advance().unwrap();
    }
    let q = sim.particles().unwrap();
    (e.density, e.wall_force, q.positions, q.velocities)
}

#[test]
fn engines_agree_with_walls_a_lid_and_a_body() {
    let dev = common::cpu();
    for text in [WALLED, WALLED_3D, FREE_SURFACE, DAMPED] {
        let (rho_f, w_f, x_f, v_f) = walled(text, EngineKind::Fused, Precision::F64, 20, &dev);
        let (rho_t, w_t, x_t, v_t) = walled(text, EngineKind::Tensor, Precision::F64, 20, &dev);
        assert_eq!(w_f.len(), w_t.len());
        let (e_rho, e_w, e_x, e_v) = (
            common::rel_max_diff(&rho_t, &rho_f),
            common::rel_max_diff(&w_t, &w_f),
            common::rel_max_diff(&x_t, &x_f),
            common::rel_max_diff(&v_t, &v_f),
        );
        eprintln!(
            "with walls ({} values), fused vs tensor f64 after 20 steps: density {e_rho:.2e}, \
             wall forces {e_w:.2e}, positions {e_x:.2e}, velocities {e_v:.2e}",
            x_f.len()
        );
        // measured: 2D 6.9e-16, 3.8e-15, 1.1e-16, 2.1e-15; 3D 5.5e-16, 4.4e-15, 1.1e-16, 7.4e-16;
        // free surface 3.7e-16, 2.6e-15, 2.0e-17, 1.2e-15; damped channel 5.2e-16, 3.0e-15,
        // 1.5e-16, 3.3e-15
        assert!(
            e_rho < 1e-14 && e_w < 1e-12 && e_x < 1e-14 && e_v < 1e-12,
            "{e_rho} {e_w} {e_x} {e_v}"
        );
    }
}

#[test]
fn f32_engines_track_f64_to_single_precision() {
    let dev = common::cpu();
    let (_, x64, v64) = run(EngineKind::Fused, Precision::F64, 10, &dev);
    for engine in [EngineKind::Fused, EngineKind::Tensor] {
        let (_, x32, v32) = run(engine, Precision::F32, 10, &dev);
        let (ex, ev) = (
            common::rel_max_diff(&x32, &x64),
            common::rel_max_diff(&v32, &v64),
        );
        eprintln!("{engine:?} f32 vs f64 after 10 steps: positions {ex:.2e}, velocities {ev:.2e}");
        assert!(ex < 1e-5 && ev < 1e-3, "{engine:?}: {ex} {ev}");
    }
}

#[test]
fn forces_conserve_momentum_without_a_body_force() {
    // Pairwise antisymmetric forces: sum_i m_i a_i = 0 to round-off in a periodic box.
    // Holds with and without the transport velocity: its shift and stress are
    // antisymmetric in each pair too.
    let dev = common::cpu();
    for (engine, tv) in [
        (EngineKind::Fused, "transport_velocity=null"),
        (EngineKind::Tensor, "transport_velocity=null"),
        (EngineKind::Fused, "transport_velocity={}"),
        (EngineKind::Tensor, "transport_velocity={}"),
    ] {
        let mut scene = common::scene("tgv2d", &["dx=0.05", "dt=0.0005", tv]);
        scene.engine = engine;
        let p = disordered(&scene);
        let m = p.mass.clone();
        let p0 = p.momentum();
        let mut sim = Simulation::from_particles(&scene, p, 0, 0.0, &dev).unwrap();
        let a = sim.evaluate().unwrap().acceleration;
        let mut f = [0.0; 2];
        let mut scale = 0.0f64;
        for i in 0..m.len() {
            for k in 0..2 {
                f[k] += m[i] * a[2 * i + k];
                scale = scale.max((m[i] * a[2 * i + k]).abs());
            }
        }
        assert!(
            f[0].abs() < 1e-12 * scale * m.len() as f64
                && f[1].abs() < 1e-12 * scale * m.len() as f64,
            "{engine:?} {tv}: net force {f:?}, scale {scale}"
        );
        for _ in 0..50 {
            sim.advance().unwrap();
        }
        let p1 = sim.particles().unwrap().momentum();
        for k in 0..2 {
            assert!(
                (p1[k] - p0[k]).abs() < 1e-12,
                "{engine:?} {tv}: momentum {p0:?} -> {p1:?}"
            );
        }
    }
}

#[test]
fn transport_velocity_is_zero_on_a_lattice_and_evens_out_a_jittered_one() {
    // The shift is a gradient of the particle density: zero on a perfect lattice, and at
    // rest it moves jittered particles towards an even distribution, so the spread of the
    // summation density falls.
    let dev = common::cpu();
    let spread = |rho: &[f64]| {
        let mean = rho.iter().sum::<f64>() / rho.len() as f64;
        (rho.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / rho.len() as f64).sqrt() / mean
    };
    let lattice = common::scene(
        "tgv2d",
        &["dx=0.05", "position_noise=0", "initial_velocity=null"],
    );
    let mut sim = Simulation::new(&lattice, &dev).unwrap();
    let shift = sim.evaluate().unwrap().shift;
    let largest = shift.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    assert!(largest < 1e-12, "{largest}");
    let jittered = common::scene(
        "tgv2d",
        &["dx=0.05", "initial_velocity=null", "fluid.viscosity=0.1"],
    );
    let mut sim = Simulation::new(&jittered, &dev).unwrap();
    let before = spread(&sim.evaluate().unwrap().density);
    for _ in 0..500 {
        sim.advance().unwrap();
    }
    let after = spread(&sim.evaluate().unwrap().density);
    eprintln!(
        "density spread of a jittered lattice at rest: {before:.2e} -> {after:.2e} after 500 steps"
    );
    assert!(after < 0.2 * before, "{before} -> {after}");
}

#[cfg(feature = "wgpu")]
#[test]
fn wgpu_tensor_engine_matches_the_cpu() {
    // Runs on whatever adapter wgpu finds: a GPU, or Mesa's software Vulkan driver in CI.
    let gpu = burn::tensor::Device::wgpu(burn::tensor::DeviceKind::DefaultDevice);
    eprintln!("wgpu device: {gpu:?}, adapter {:?}", gpu.identity());
    let cases: [(f64, &[&str]); 3] = [
        (0.05, &[]),
        (0.025, &[]),
        (0.05, &["transport_velocity={}"]),
    ];
    for (dx, overrides) in cases {
        for precision in [Precision::F32, Precision::F64] {
            if !gpu.supports_dtype(precision.dtype()) {
                eprintln!("the adapter has no {precision:?}: skipped");
                continue;
            }
            let cpu = common::cpu();
            let (rho_c, x_c, v_c) = run_at(dx, overrides, EngineKind::Tensor, precision, 3, &cpu);
            let (rho_g, x_g, v_g) = run_at(dx, overrides, EngineKind::Tensor, precision, 3, &gpu);
            let (er, ex, ev) = (
                common::rel_max_diff(&rho_g, &rho_c),
                common::rel_max_diff(&x_g, &x_c),
                common::rel_max_diff(&v_g, &v_c),
            );
            eprintln!(
                "wgpu vs flex, tensor {precision:?}, dx = {dx} {overrides:?}, 3 steps: \
                 density {er:.2e}, positions {ex:.2e}, velocities {ev:.2e}"
            );
            // f32 on a GPU may contract and reorder; f64 must agree to f64 round-off
            // (lavapipe: exactly, in both precisions)
            let (tol_rho, tol_x, tol_v) = match precision {
                Precision::F32 => (1e-5, 1e-5, 1e-3),
                Precision::F64 => (1e-13, 1e-13, 1e-11),
            };
            assert!(
                er < tol_rho && ex < tol_x && ev < tol_v,
                "{precision:?} dx {dx}: {er} {ex} {ev}"
            );
        }
    }
    // walls, a lid and a body; a free surface with artificial viscosity
    for (text, precision) in [
        (WALLED, Precision::F32),
        (WALLED, Precision::F64),
        (FREE_SURFACE, Precision::F64),
    ] {
        if !gpu.supports_dtype(precision.dtype()) {
            continue;
        }
        let cpu = common::cpu();
        let (rho_c, _, x_c, v_c) = walled(text, EngineKind::Tensor, precision, 3, &cpu);
        let (rho_g, _, x_g, v_g) = walled(text, EngineKind::Tensor, precision, 3, &gpu);
        let (er, ex, ev) = (
            common::rel_max_diff(&rho_g, &rho_c),
            common::rel_max_diff(&x_g, &x_c),
            common::rel_max_diff(&v_g, &v_c),
        );
        eprintln!(
            "wgpu vs flex with walls, tensor {precision:?}, 3 steps: density {er:.2e}, \
             positions {ex:.2e}, velocities {ev:.2e}"
        );
        let (tol_rho, tol_x, tol_v) = match precision {
            Precision::F32 => (1e-5, 1e-5, 1e-3),
            Precision::F64 => (1e-13, 1e-13, 1e-11),
        };
        assert!(
            er < tol_rho && ex < tol_x && ev < tol_v,
            "walls {precision:?}: {er} {ex} {ev}"
        );
    }
}

#[test]
fn pressure_force_is_minus_grad_p_over_rho() {
    // A density wave rho = rho0 (1 + eps sin 2 pi x) made by the particle masses on a
    // lattice; with gamma = 1 and no background pressure, a_x = -p0 eps 2 pi cos(2 pi x) / rho.
    let dev = common::cpu();
    for engine in [EngineKind::Fused, EngineKind::Tensor] {
        let mut scene = common::scene(
            "tgv2d",
            &[
                "dx=0.02",
                "initial_velocity=null",
                "fluid.viscosity=0",
                "fluid.background_pressure=0",
                "position_noise=0",
                "transport_velocity=null",
            ],
        );
        scene.engine = engine;
        let mut p = Particles::lattice(&scene);
        let eps = 0.01;
        let two_pi = 2.0 * std::f64::consts::PI;
        for i in 0..p.len() {
            p.mass[i] *= 1.0 + eps * (two_pi * p.positions[2 * i]).sin();
        }
        let x: Vec<f64> = p.positions.chunks(2).map(|c| c[0]).collect();
        let mut sim = Simulation::from_particles(&scene, p, 0, 0.0, &dev).unwrap();
        let eval = sim.evaluate().unwrap();
        let p0 = 100.0;
        let amplitude = p0 * eps * two_pi;
        let mut worst: f64 = 0.0;
        for (i, xi) in x.iter().enumerate() {
            let exact = -amplitude * (two_pi * xi).cos() / (1.0 + eps * (two_pi * xi).sin());
            worst = worst
                .max((eval.acceleration[2 * i] - exact).abs())
                .max(eval.acceleration[2 * i + 1].abs());
        }
        eprintln!(
            "{engine:?}: max |a - a_exact| = {:.3e} of amplitude {amplitude:.3}",
            worst
        );
        assert!(worst < 0.02 * amplitude, "{engine:?}: {worst}");
    }
}

#[cfg(feature = "wgpu")]
#[test]
fn wgpu_scatter_add_beyond_65535_rows_matches_the_cpu() {
    // Regression: burn 0.22.1's wgpu select_assign sums wrongly from 65,536 indices on;
    // scatter_add_rows chunks below that.
    use burn::tensor::{DType, Int, Tensor, TensorData};
    use mrflow_graphs::scatter_add_rows;
    let gpu = burn::tensor::Device::wgpu(burn::tensor::DeviceKind::DefaultDevice);
    let (e, n) = (200_000usize, 3_200usize);
    let go = |dev: &burn::tensor::Device| -> Vec<f64> {
        let idx: Vec<i64> = (0..e).map(|k| ((k * 7919) % n) as i64).collect();
        let vals: Vec<f64> = (0..2 * e).map(|k| (k % 13) as f64 * 0.5).collect();
        let i = Tensor::<1, Int>::from_data(TensorData::new(idx, [e]), dev);
        let v = Tensor::<2>::from_data(TensorData::new(vals, [e, 2]), (dev, DType::F32));
        let t = Tensor::<2>::zeros([n, 2], (dev, DType::F32));
        scatter_add_rows(t, i, v)
            .into_data()
            .convert::<f64>()
            .try_into_vec()
            .unwrap()
    };
    let (c, g) = (go(&common::cpu()), go(&gpu));
    assert_eq!(c, g, "chunked scatter-add differs between wgpu and flex");
}
