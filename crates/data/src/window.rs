//! Training windows, normalisation statistics and the GNS random-walk noise.
//!
//! A window is `input_frames` consecutive frames (LagrangeBench: 6, so 5 finite-difference
//! velocities) plus the next frame as the target. Velocities and accelerations are in
//! frame units (`x_t - x_{t-1}`, `x_{t+1} - 2 x_t + x_{t-1}`, minimum image along periodic
//! axes), the units the model predicts in (Sanchez-Gonzalez et al. 2020, sec. 3).

use rand::Rng;
use rayon::prelude::*;

use mrflow_graphs::{PeriodicBox, SPEED_SCALE_FLOOR};

use crate::dataset::{AxisStats, DatasetMeta, Normalisation, Split};
use crate::error::DataError;

/// One training sample: frames `start .. start + input_frames` of sequence `sequence` as
/// input, frame `start + input_frames` as the target.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    /// Index of the sequence in its split.
    pub sequence: usize,
    /// First input frame.
    pub start: usize,
}

/// Every window of a split, in order.
///
/// # Errors
/// When `input_frames < 2` (no velocity) or no sequence is long enough.
pub fn windows(split: &Split, input_frames: usize) -> Result<Vec<Window>, DataError> {
    if input_frames < 2 {
        return Err(DataError::unusable(
            "input_frames",
            format!("must be at least 2 (one velocity), got {input_frames}"),
        ));
    }
    let mut out = Vec::new();
    for (k, s) in split.sequences.iter().enumerate() {
        for start in 0..(s.n_frames.saturating_sub(input_frames)) {
            out.push(Window { sequence: k, start });
        }
    }
    if out.is_empty() {
        let longest = split
            .sequences
            .iter()
            .map(|s| s.n_frames)
            .max()
            .unwrap_or(0);
        return Err(DataError::unusable(
            "windows",
            format!(
                "no sequence is long enough for a window of {input_frames} input frames and \
                 a target: the longest has {longest} frames, {} are needed",
                input_frames + 1
            ),
        ));
    }
    Ok(out)
}

/// Running mean and second moment per axis (Chan et al.'s parallel update), f64.
#[derive(Clone, Debug)]
struct Moments {
    n: f64,
    mean: Vec<f64>,
    m2: Vec<f64>,
}

impl Moments {
    fn new(dim: usize) -> Self {
        Self {
            n: 0.0,
            mean: vec![0.0; dim],
            m2: vec![0.0; dim],
        }
    }

    fn push(&mut self, x: &[f64]) {
        self.n += 1.0;
        for (a, &v) in x.iter().enumerate() {
            let d = v - self.mean[a];
            self.mean[a] += d / self.n;
            self.m2[a] += d * (v - self.mean[a]);
        }
    }

    fn merge(mut self, o: Self) -> Self {
        if o.n == 0.0 {
            return self;
        }
        if self.n == 0.0 {
            return o;
        }
        let n = self.n + o.n;
        for a in 0..self.mean.len() {
            let d = o.mean[a] - self.mean[a];
            self.m2[a] += o.m2[a] + d * d * self.n * o.n / n;
            self.mean[a] += d * o.n / n;
        }
        self.n = n;
        self
    }

    fn stats(&self) -> AxisStats {
        AxisStats {
            mean: self.mean.clone(),
            std: self
                .m2
                .iter()
                .map(|m| (m / self.n.max(1.0)).sqrt())
                .collect(),
        }
    }
}

/// Velocity and acceleration statistics of a split (frame units, minimum image), over
/// every fluid particle (type 0: not the walls) and frame.
///
/// # Errors
/// When no sequence has three frames (no acceleration) or the box is invalid.
pub fn statistics(meta: &DatasetMeta, split: &Split) -> Result<Normalisation, DataError> {
    scaled_statistics(meta, split, None)
}

/// [`statistics`] of the velocities and accelerations in units of their frame's speed, as
/// a speed-scaled network reads them: the velocity into each frame and the acceleration
/// that follows it divided by `s = max(rms / reference, SPEED_SCALE_FLOOR)`, with `rms`
/// the root-mean-square speed of that velocity (the last input velocity of the window
/// ending at the frame). A flow that decays geometrically is stationary in these units.
///
/// # Errors
/// Those of [`statistics`], and a `reference` that is not finite and positive.
pub fn statistics_in_speed_units(
    meta: &DatasetMeta,
    split: &Split,
    reference: f64,
) -> Result<Normalisation, DataError> {
    if !(reference.is_finite() && reference > 0.0) {
        return Err(DataError::unusable(
            "speed scaling",
            format!("the training data's mean speed is {reference}: nothing moves to scale by"),
        ));
    }
    scaled_statistics(meta, split, Some(reference))
}

fn scaled_statistics(
    meta: &DatasetMeta,
    split: &Split,
    reference: Option<f64>,
) -> Result<Normalisation, DataError> {
    let bx = meta.periodic_box()?;
    let dim = meta.dim;
    let per_frame: Vec<(Moments, Moments)> = split
        .sequences
        .iter()
        .flat_map(|s| (1..s.n_frames.saturating_sub(1)).map(move |t| (s, t)))
        .collect::<Vec<_>>()
        .par_iter()
        .map(|&(s, t)| {
            let mut vel = Moments::new(dim);
            let mut acc = Moments::new(dim);
            let (p0, p1, p2) = (s.frame(t - 1, dim), s.frame(t, dim), s.frame(t + 1, dim));
            let mut a = vec![0.0; dim];
            let mut b = vec![0.0; dim];
            let mut v_in = vec![0.0; dim];
            let mut v_out = vec![0.0; dim];
            let scale = match reference {
                Some(c) => {
                    let rms = frame_rms_speed(&bx, p1, p0);
                    (rms / c).max(SPEED_SCALE_FLOOR)
                }
                None => 1.0,
            };
            // the fluid's motion: wall particles (LagrangeBench's types 1 and up) stay put
            for i in (0..s.n_particles).filter(|&i| s.particle_type[i] == 0) {
                let r = i * dim..(i + 1) * dim;
                displacement(
                    &bx,
                    &p1[r.clone()],
                    &p0[r.clone()],
                    &mut a,
                    &mut b,
                    &mut v_in,
                );
                displacement(&bx, &p2[r.clone()], &p1[r], &mut a, &mut b, &mut v_out);
                for v in v_in.iter_mut().chain(v_out.iter_mut()) {
                    *v /= scale;
                }
                if reference.is_some() {
                    // each velocity in its own frame's speed units, as the last input
                    // velocity is read (the last velocity of a sequence is left out)
                    vel.push(&v_in);
                } else {
                    if t == 1 {
                        vel.push(&v_in);
                    }
                    vel.push(&v_out);
                }
                let acc_i: Vec<f64> = v_out.iter().zip(&v_in).map(|(o, i)| o - i).collect();
                acc.push(&acc_i);
            }
            (vel, acc)
        })
        .collect();
    if per_frame.is_empty() {
        return Err(DataError::unusable(
            "statistics",
            "need a sequence with at least 3 frames",
        ));
    }
    let (vel, acc) = per_frame.into_iter().fold(
        (Moments::new(dim), Moments::new(dim)),
        |(v, a), (v2, a2)| (v.merge(v2), a.merge(a2)),
    );
    Ok(Normalisation {
        velocity: vel.stats(),
        acceleration: acc.stats(),
    })
}

/// The root-mean-square speed of the displacement from frame `from` to frame `to`
/// (`[n, dim]` positions, minimum image), over the particles and axes; 0 for no particles.
pub fn frame_rms_speed(bx: &PeriodicBox, to: &[f32], from: &[f32]) -> f64 {
    let dim = bx.dim();
    let (mut a, mut b, mut d) = (vec![0.0; dim], vec![0.0; dim], vec![0.0; dim]);
    let mut sum = 0.0;
    for (x1, x0) in to.chunks_exact(dim).zip(from.chunks_exact(dim)) {
        displacement(bx, x1, x0, &mut a, &mut b, &mut d);
        sum += d.iter().map(|v| v * v).sum::<f64>();
    }
    (sum / to.len().max(1) as f64).sqrt()
}

/// Per sequence of `split` and frame, [`frame_rms_speed`] of the velocity into the frame
/// (frame 0 takes frame 1's).
pub fn frame_speeds(split: &Split, bx: &PeriodicBox) -> Vec<Vec<f64>> {
    let dim = bx.dim();
    split
        .sequences
        .iter()
        .map(|seq| {
            let mut s: Vec<f64> = (1..seq.n_frames)
                .map(|f| frame_rms_speed(bx, seq.frame(f, dim), seq.frame(f - 1, dim)))
                .collect();
            if let Some(&first) = s.first() {
                s.insert(0, first);
            }
            s
        })
        .collect()
}

/// The mean of [`frame_speeds`] over every frame of `split` (0 when it has none): the
/// reference speed of the speed-following noise, the loss weights and speed scaling.
pub fn mean_frame_speed(split: &Split, bx: &PeriodicBox) -> f64 {
    mean_over_frames(&frame_speeds(split, bx))
}

/// The mean of per-frame values over every frame of every sequence (0 when there are none).
pub(crate) fn mean_over_frames(speeds: &[Vec<f64>]) -> f64 {
    let count: usize = speeds.iter().map(Vec::len).sum();
    speeds.iter().flatten().sum::<f64>() / count.max(1) as f64
}

/// The minimum-image displacement `to - from` of one particle's f32 positions, in f64
/// (`a`, `b` scratch of the dimension).
pub(crate) fn displacement(
    bx: &PeriodicBox,
    to: &[f32],
    from: &[f32],
    a: &mut [f64],
    b: &mut [f64],
    out: &mut [f64],
) {
    for (x, v) in a.iter_mut().zip(to) {
        *x = *v as f64;
    }
    for (x, v) in b.iter_mut().zip(from) {
        *x = *v as f64;
    }
    bx.displacement(a, b, out);
}

/// GNS random-walk noise on a window's positions `[t, n, dim]` (Sanchez-Gonzalez et al.
/// 2020, sec. 4.1 "Training noise", `get_random_walk_noise_for_position_sequence`;
/// LagrangeBench `noise_std`): the velocity noise is a random walk over the `t - 1`
/// velocities with steps of standard deviation `std / sqrt(t - 1)`, so the last velocity's
/// noise has standard deviation `std`; the position noise is its running sum, zero at the
/// oldest frame. Returns the position noise `[t, n, dim]`.
pub fn random_walk_noise<R: Rng>(
    rng: &mut R,
    t: usize,
    n: usize,
    dim: usize,
    std: f64,
) -> Vec<f32> {
    let len = n * dim;
    let mut noise = vec![0.0f32; t * len];
    if std <= 0.0 || t < 2 {
        return noise;
    }
    let step = std / ((t - 1) as f64).sqrt();
    let mut velocity = vec![0.0f64; len];
    let mut position = vec![0.0f64; len];
    for f in 1..t {
        for k in 0..len {
            velocity[k] += step * standard_normal(rng);
            position[k] += velocity[k];
            noise[f * len + k] = position[k] as f32;
        }
    }
    noise
}

/// One standard normal sample (Box-Muller).
pub fn standard_normal<R: Rng>(rng: &mut R) -> f64 {
    // 1 - u lies in (0, 1], so the logarithm is finite.
    let u: f64 = 1.0 - rng.random::<f64>();
    let v: f64 = rng.random::<f64>();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::Sequence;
    use rand::SeedableRng;

    fn meta(periodic: bool) -> DatasetMeta {
        DatasetMeta {
            dim: 2,
            bounds: vec![[0.0, 1.0], [0.0, 1.0]],
            periodic: vec![periodic, periodic],
            dt: 0.1,
            dx: 0.1,
            connectivity_radius: 0.15,
            external_force: None,
            bodies: vec![],
            stats: None,
        }
    }

    /// One particle moving with constant acceleration a per frame^2 from x0, v0.
    fn ballistic(x0: f32, v0: f32, a: f32, frames: usize) -> Sequence {
        along_x(frames, |t| {
            let t = t as f32;
            x0 + v0 * t + 0.5 * a * t * t
        })
    }

    /// One particle at `x(t)` along x (wrapped into the unit box), y = 0.5.
    fn along_x(frames: usize, x: impl Fn(usize) -> f32) -> Sequence {
        let positions = (0..frames)
            .flat_map(|t| [x(t).rem_euclid(1.0), 0.5])
            .collect();
        Sequence {
            positions,
            particle_type: vec![0],
            n_frames: frames,
            n_particles: 1,
            external_force: None,
        }
    }

    #[test]
    fn windows_need_input_plus_target() {
        let split = Split {
            sequences: vec![ballistic(0.1, 0.01, 0.0, 8), ballistic(0.1, 0.01, 0.0, 3)],
        };
        let w = windows(&split, 6).expect("windows");
        // 8 frames: starts 0 and 1 (frames 0..6 + target 6; 1..7 + target 7)
        assert_eq!(
            w,
            vec![
                Window {
                    sequence: 0,
                    start: 0
                },
                Window {
                    sequence: 0,
                    start: 1
                }
            ]
        );
        assert!(windows(&split, 8).is_err());
        assert!(windows(&split, 1).is_err());
    }

    #[test]
    fn statistics_of_a_ballistic_particle_cross_the_periodic_face() {
        // v_t = v0 + a (t - 1/2) ... x_t - x_{t-1} = v0 + a (t - 1/2), a constant acceleration
        let (v0, a) = (0.07f32, 0.004f32);
        let split = Split {
            sequences: vec![ballistic(0.8, v0, a, 21)],
        };
        let s = statistics(&meta(true), &split).expect("stats");
        // velocities v0 + a (t - 1/2), t = 1..20: mean v0 + 10 a, std a * sqrt((20^2 - 1) / 12)
        let mean = (v0 + 10.0 * a) as f64;
        let std = a as f64 * ((400.0 - 1.0) / 12.0f64).sqrt();
        assert!((s.velocity.mean[0] - mean).abs() < 1e-5, "{:?}", s.velocity);
        assert!((s.velocity.std[0] - std).abs() < 1e-5, "{:?}", s.velocity);
        assert!(s.velocity.mean[1].abs() < 1e-12);
        assert!(
            (s.acceleration.mean[0] - a as f64).abs() < 1e-5,
            "{:?}",
            s.acceleration
        );
        assert!(s.acceleration.std[0] < 1e-5);
    }

    /// One particle whose velocity decays by `r` per frame from `v0`: `x_t = x0 + v0 (1 - r^t) / (1 - r)`.
    fn decaying(x0: f32, v0: f64, r: f64, frames: usize) -> Sequence {
        along_x(frames, |t| {
            (f64::from(x0) + v0 * (1.0 - r.powi(t as i32)) / (1.0 - r)) as f32
        })
    }

    #[test]
    fn a_decaying_flow_is_stationary_in_speed_units() {
        // two particles' flows, one 3x the other's speed and crossing the periodic face,
        // both decaying by r per frame: in speed units every velocity is c sqrt(2) (one
        // particle moving along x: rms over the two axes |v| / sqrt(2)) and every
        // acceleration c sqrt(2) (r - 1), where the plain statistics spread over 10x
        let (r, c) = (0.9, 0.01);
        let split = Split {
            sequences: vec![decaying(0.3, 0.02, r, 21), decaying(0.7, 0.06, r, 21)],
        };
        let bx = meta(true).periodic_box().expect("box");
        // frame speeds: v0 r^(t-1) / sqrt(2), mean over both sequences
        let speeds = frame_speeds(&split, &bx);
        let want = 0.06 * r.powi(4) / 2f64.sqrt();
        assert!((speeds[1][5] / want - 1.0).abs() < 1e-3, "{}", speeds[1][5]);
        assert_eq!(speeds[0][0], speeds[0][1]);
        let s = statistics_in_speed_units(&meta(true), &split, c).expect("stats");
        let v = c * 2f64.sqrt();
        let rel = |x: f64, want: f64| (x / want - 1.0).abs();
        assert!(rel(s.velocity.mean[0], v) < 1e-3, "{:?}", s.velocity);
        assert!(s.velocity.std[0] < 1e-3 * v, "{:?}", s.velocity);
        assert!(
            rel(s.acceleration.mean[0], v * (r - 1.0)) < 2e-3,
            "{:?}",
            s.acceleration
        );
        assert!(
            s.acceleration.std[0] < 1e-2 * v * (1.0 - r),
            "{:?}",
            s.acceleration
        );
        assert!(s.velocity.mean[1].abs() < 1e-12 && s.velocity.std[1].abs() < 1e-12);
        let plain = statistics(&meta(true), &split).expect("stats");
        assert!(plain.velocity.std[0] > 0.01, "{:?}", plain.velocity);
        // a flow at rest has nothing to scale by
        let e = statistics_in_speed_units(&meta(true), &split, 0.0).expect_err("refused");
        assert!(e.to_string().contains("mean speed"), "{e}");
    }

    #[test]
    fn random_walk_noise_has_the_stated_last_step_std() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (t, n) = (6, 20_000);
        let noise = random_walk_noise(&mut rng, t, n, 1, 3e-4);
        assert!(noise[..n].iter().all(|&x| x == 0.0));
        // last velocity noise p_5 - p_4 = sum of 5 steps of sigma / sqrt(5): std sigma;
        // the first velocity's noise p_1 - p_0: one step, std sigma / sqrt(5)
        let lv: Vec<f64> = (0..n)
            .map(|i| (noise[5 * n + i] - noise[4 * n + i]) as f64)
            .collect();
        let fv: Vec<f64> = (0..n).map(|i| noise[n + i] as f64).collect();
        let sd = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
        assert!((sd(&lv) / 3e-4 - 1.0).abs() < 0.03, "{}", sd(&lv));
        assert!(
            (sd(&fv) / (3e-4 / 5f64.sqrt()) - 1.0).abs() < 0.03,
            "{}",
            sd(&fv)
        );
    }
}
