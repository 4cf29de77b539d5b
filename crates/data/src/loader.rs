//! Padded training batches, made on a worker thread so the device never waits on the host.
//!
//! Batch `s` of a run depends only on the seed and `s`: epoch `s / batches_per_epoch` shuffles
//! the windows with its own seeded stream, and the noise of batch `s` comes from stream `s`.
//! An interrupted run that resumes at step `s` therefore sees exactly the batches it would
//! have seen.

use std::ops::Range;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use mrflow_graphs::{
    BodyForce, Capacity, GraphSample, HostGraph, PeriodicBox, Radius, SPEED_SCALE_FLOOR,
    SearchMethod, search,
};

use crate::dataset::{DatasetMeta, LearnDataset, Split};
use crate::error::DataError;
use crate::window::{
    Window, frame_speeds, mean_over_frames, random_walk_noise, standard_normal, windows,
};

/// Stream offset of the epoch shuffles (the noise uses streams `0..steps`).
const SHUFFLE_STREAM: u64 = 1 << 62;
/// Stream offset of the pushforward draws.
const PUSHFORWARD_STREAM: u64 = 1 << 61;
/// Stream offset of the noise level draws ([`BatchSource::with_noise_levels`]).
const NOISE_LEVEL_STREAM: u64 = 1 << 60;

/// The body force `force` at each position, `[n, dim]`, or `None` without one
/// ([`mrflow_graphs::BodyForce::at`], the solver's definition).
pub fn force_field(
    force: Option<&BodyForce>,
    bx: &PeriodicBox,
    positions: &[f32],
) -> Option<Vec<f32>> {
    let f = force?;
    let dim = bx.dim();
    let mut out = vec![0.0f32; positions.len()];
    for (p, o) in positions.chunks_exact(dim).zip(out.chunks_exact_mut(dim)) {
        f.at(p, bx, o);
    }
    Some(out)
}

/// Per training sequence and frame, the root-mean-square speed of the frame (the
/// minimum-image displacement from the frame before, over the particles and axes; frame 0
/// takes frame 1's) over the mean of all frames' speeds; all ones when that mean is 0.
fn frame_speed_scale(dataset: &LearnDataset, bx: &PeriodicBox) -> Vec<Vec<f64>> {
    let speeds = frame_speeds(&dataset.train, bx);
    let mean = mean_over_frames(&speeds);
    speeds
        .into_iter()
        .map(|s| {
            s.into_iter()
                .map(|v| if mean > 0.0 { v / mean } else { 1.0 })
                .collect()
        })
        .collect()
}

/// The graph of one state for a rollout step: positions `[t, n, dim]` (oldest first), no
/// target, the body force `force` (a trajectory's, [`crate::Sequence::force`]).
///
/// # Errors
/// Capacity and input errors of [`HostGraph::build`].
pub fn rollout_graph(
    meta: &DatasetMeta,
    bx: &PeriodicBox,
    positions: &[f32],
    n_frames: usize,
    particle_type: &[i32],
    force: Option<&BodyForce>,
    capacity: Capacity,
) -> Result<HostGraph, DataError> {
    let n = particle_type.len();
    let current = &positions[(n_frames - 1) * n * meta.dim..];
    let force = force_field(force, bx, current);
    let sample = GraphSample {
        positions,
        n_frames,
        particle_type,
        mass: None,
        is_coarse: None,
        target: None,
        force: force.as_deref(),
    };
    Ok(HostGraph::build(
        &[sample],
        bx,
        meta.connectivity_radius,
        capacity,
    )?)
}

/// The largest edge count of any graph in `split`, sampled at up to `max_frames` evenly
/// spaced frames, times `batch_size`, with `headroom` (>= 1), and the node capacity of a
/// batch (plus one padding node).
///
/// # Errors
/// Neighbour-search errors (non-finite positions, a radius too large for the box).
pub fn estimate_capacity(
    meta: &DatasetMeta,
    split: &Split,
    batch_size: usize,
    headroom: f64,
    max_frames: usize,
) -> Result<Capacity, DataError> {
    let bx = meta.periodic_box()?;
    let total: usize = split.sequences.iter().map(|s| s.n_frames).sum();
    let stride = total.div_ceil(max_frames.max(1)).max(1);
    let (mut max_edges, mut max_nodes) = (0usize, 0usize);
    let mut k = 0usize;
    for (si, s) in split.sequences.iter().enumerate() {
        max_nodes = max_nodes.max(s.n_particles);
        for t in 0..s.n_frames {
            if k.is_multiple_of(stride) {
                let p: Vec<f64> = s.frame(t, meta.dim).iter().map(|&x| x as f64).collect();
                let list = search(
                    &p,
                    Radius::Uniform(meta.connectivity_radius),
                    &bx,
                    SearchMethod::CellList,
                    false,
                )
                .map_err(|e| {
                    DataError::unusable(format!("sequence {si}, frame {t}"), e.to_string())
                })?;
                max_edges = max_edges.max(list.n_edges());
            }
            k += 1;
        }
    }
    Ok(Capacity {
        nodes: batch_size * max_nodes + 1,
        edges: ((batch_size * max_edges) as f64 * headroom.max(1.0)).ceil() as usize,
    })
}

/// The training windows of `frames` input frames (and a target), for batches of
/// `batch_size`.
fn training_windows(
    dataset: &LearnDataset,
    frames: usize,
    batch_size: usize,
) -> Result<Vec<Window>, DataError> {
    let windows = windows(&dataset.train, frames).map_err(|e| match e {
        DataError::Unusable { reason, .. } => DataError::unusable("the training split", reason),
        other => other,
    })?;
    if batch_size == 0 || batch_size > windows.len() {
        return Err(DataError::unusable(
            "batch_size",
            format!(
                "must be between 1 and the {} training windows, got {batch_size}",
                windows.len()
            ),
        ));
    }
    Ok(windows)
}

/// What makes the batches of a run.
#[derive(Clone, Debug)]
pub struct BatchSource {
    dataset: Arc<LearnDataset>,
    windows: Vec<Window>,
    bx: PeriodicBox,
    input_frames: usize,
    batch_size: usize,
    noise_std: f64,
    /// The share of the last input frame's position noise the target does not move with.
    position_correction: f64,
    /// Standard deviation of a static position offset per particle, the same in every
    /// input frame (box units).
    position_jitter: f64,
    /// Per training sequence and frame, the root-mean-square speed of the frame (its
    /// displacement from the one before) over the mean of all frames: the random walk's
    /// scale per window when the noise follows the speed.
    speed_scale: Option<Arc<Vec<Vec<f64>>>>,
    /// The range of the factor drawn per window on the random walk's standard deviation
    /// ([`BatchSource::with_noise_levels`]).
    noise_levels: Option<(f64, f64)>,
    /// The power of the loss weights ([`BatchSource::with_loss_speed_power`]).
    loss_speed_power: Option<f64>,
    /// Per training sequence and frame, the loss weight of a window whose model input ends
    /// at that frame (mean 1 over the training windows).
    loss_weight: Option<Arc<Vec<Vec<f64>>>>,
    seed: u64,
    capacity: Capacity,
    pushforward: Option<Pushforward>,
}

/// LagrangeBench's pushforward schedule (Brandstetter et al. 2022): from training step
/// `steps[i]` on, `unrolls[i]` unroll steps become possible, and each batch draws one of
/// the possible counts with weights `probs`. With `k` unrolls the network first rolls the
/// noisy input `k` steps out (no gradient) and is trained on its own prediction as input,
/// against the true frame `k + 1` steps after the input.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pushforward {
    /// First training step of each option, ascending, the first 0.
    pub steps: Vec<u64>,
    /// Unroll steps of each option.
    pub unrolls: Vec<usize>,
    /// Relative weight of each option.
    pub probs: Vec<f64>,
}

impl Pushforward {
    /// The most unroll steps any batch may take.
    pub fn max_unroll(&self) -> usize {
        self.unrolls.iter().copied().max().unwrap_or(0)
    }

    /// The unroll count of training step `step` for the uniform number `u` in `[0, 1)`.
    pub fn draw(&self, step: u64, u: f64) -> usize {
        let open: Vec<usize> = (0..self.steps.len())
            .filter(|&i| self.steps[i] <= step)
            .collect();
        let total: f64 = open.iter().map(|&i| self.probs[i]).sum();
        let mut acc = 0.0;
        for &i in &open {
            acc += self.probs[i] / total;
            if u < acc {
                return self.unrolls[i];
            }
        }
        open.last().map_or(0, |&i| self.unrolls[i])
    }

    /// Checks the lists; keys are relative to the section.
    ///
    /// # Errors
    /// Lists of different lengths, empty, not ascending from 0, or a weight that is not
    /// positive and finite.
    pub fn validate(&self) -> Result<(), mrflow_io::Invalid> {
        use mrflow_io::Invalid;
        let n = self.steps.len();
        Invalid::check(n >= 1, "steps", "[]", "needs at least one option")?;
        Invalid::check(
            self.unrolls.len() == n && self.probs.len() == n,
            "unrolls",
            format!("{:?}", self.unrolls),
            format!("steps, unrolls and probs need one entry each per option ({n})"),
        )?;
        Invalid::check(
            self.steps[0] == 0 && self.steps.windows(2).all(|w| w[0] <= w[1]),
            "steps",
            format!("{:?}", self.steps),
            "must ascend from 0",
        )?;
        Invalid::check(
            self.probs.iter().all(|p| p.is_finite() && *p > 0.0),
            "probs",
            format!("{:?}", self.probs),
            "must be finite and > 0",
        )
    }
}

/// One training sample to unroll before its loss: the noisy input, the true frame the
/// last unroll step is trained against, and how many steps to unroll.
#[derive(Clone, Debug, PartialEq)]
pub struct UnrollWindow {
    /// `[input_frames, n, dim]`, noise added.
    pub history: Vec<f32>,
    /// `[n, dim]`, the true frame `unroll + 1` steps after the input.
    pub target: Vec<f32>,
    /// `[n]`.
    pub particle_type: Vec<i32>,
    /// The trajectory's body force.
    pub force: Option<BodyForce>,
    /// Unroll steps (at least 1).
    pub unroll: usize,
    /// The window's weight in the loss, `None` for 1 (see
    /// [`BatchSource::with_loss_speed_power`]).
    pub loss_weight: Option<f32>,
}

/// What the loader hands the training loop.
#[derive(Clone, Debug)]
pub enum TrainBatch {
    /// A graph ready for the loss.
    Graph(Box<HostGraph>),
    /// Windows to unroll first (pushforward), then batch.
    Unroll(Vec<UnrollWindow>),
}

impl BatchSource {
    /// Batches of `batch_size` training windows of `input_frames` frames, with random-walk
    /// noise of standard deviation `noise_std` (frame units) on the input velocities.
    ///
    /// # Errors
    /// When the training split has no window or `batch_size` exceeds the windows.
    pub fn new(
        dataset: Arc<LearnDataset>,
        input_frames: usize,
        batch_size: usize,
        noise_std: f64,
        seed: u64,
        capacity: Capacity,
    ) -> Result<Self, DataError> {
        let windows = training_windows(&dataset, input_frames, batch_size)?;
        let bx = dataset.meta.periodic_box()?;
        Ok(Self {
            dataset,
            windows,
            bx,
            input_frames,
            batch_size,
            noise_std,
            position_correction: 0.0,
            position_jitter: 0.0,
            speed_scale: None,
            noise_levels: None,
            loss_speed_power: None,
            loss_weight: None,
            seed,
            capacity,
            pushforward: None,
        })
    }

    /// The same source with a target that moves with only `1 - beta` of the last input
    /// frame's position noise: `beta = 0` is GNS's target (the model learns to correct the
    /// noisy velocity and keeps the noisy position), `beta = 1` asks it to return to the
    /// true next position, correcting the position noise too, and values between ask for
    /// that share of it per step, a learned counterpart of particle shifting. Values are
    /// clamped to `[0, 1]` (the config checks them).
    pub fn with_position_correction(mut self, beta: f64) -> Self {
        self.position_correction = beta.clamp(0.0, 1.0);
        self
    }

    /// The same source with static position jitter on the inputs: each particle is offset
    /// by a normal draw of standard deviation `std` (box units), the same in every input
    /// frame, so the velocities stay clean and only the particle arrangement is disturbed;
    /// the target moves with the jitter as with the rest of the last frame's noise (less
    /// the position correction's share). Non-positive or non-finite values mean none.
    pub fn with_position_jitter(mut self, std: f64) -> Self {
        self.position_jitter = if std.is_finite() { std.max(0.0) } else { 0.0 };
        self
    }

    /// The same source with a random walk whose standard deviation follows the speed of
    /// each window: `noise_std` times the root-mean-square speed of the window's last input
    /// frame over the mean of that speed over all training frames. A decaying flow then
    /// sees the same noise relative to its velocities early and late (with one standard
    /// deviation for all windows, the late frames of a decaying vortex are mostly noise),
    /// and the average noise stays `noise_std`. The static jitter keeps its absolute size:
    /// it disturbs the arrangement, not the velocities. Training data at rest throughout
    /// leaves the noise as it is.
    pub fn with_noise_following_speed(mut self, on: bool) -> Self {
        self.speed_scale = on.then(|| Arc::new(frame_speed_scale(&self.dataset, &self.bx)));
        self
    }

    /// The same source with a noise level drawn per window: the random walk's standard
    /// deviation of each window (after the speed's scale, when the noise follows the
    /// speed) is multiplied by a factor drawn uniformly from `[lo, hi]`, from a stream of
    /// its own (so the windows, the walk's draws and the pushforward draws are those of the
    /// source without levels, only scaled). With `lo = 0` the network also sees inputs as
    /// clean as a good rollout's, and learns how much noise to take out of an input from the
    /// input itself, as a blind denoiser does, instead of taking out the training noise
    /// from every input. `[0, sqrt(3)]` keeps the mean noise variance of `noise_std`.
    /// `None`, or `lo = hi = 1`: one level. The range is clamped to `0 <= lo <= hi` (the
    /// config checks it).
    pub fn with_noise_levels(mut self, range: Option<[f64; 2]>) -> Self {
        self.noise_levels = range
            .map(|[lo, hi]| (lo.max(0.0), hi.max(lo.max(0.0))))
            .filter(|&(lo, hi)| !(lo == 1.0 && hi == 1.0));
        self
    }

    /// The noise level factors of the `batch_size` windows of step `step`, in batch order
    /// (all 1 without levels).
    fn levels(&self, step: u64) -> Vec<f64> {
        let Some((lo, hi)) = self.noise_levels else {
            return vec![1.0; self.batch_size];
        };
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(NOISE_LEVEL_STREAM + step);
        (0..self.batch_size)
            .map(|_| lo + (hi - lo) * rand::Rng::random::<f64>(&mut rng))
            .collect()
    }

    /// The same source with each window's loss weighted by the speed of its model input's
    /// last frame to the power `-p`: `(max(s, SPEED_SCALE_FLOOR))^-p` (0.01) for the frame's root-mean-square
    /// speed `s` over the training frames' mean speed (the floor keeps a frame at rest
    /// finite), scaled so the weights average 1 over the training windows. With `p = 2`
    /// the loss is the acceleration's error relative to the flow's speed: the late frames
    /// of a decaying vortex, whose accelerations are a few hundredths of the early ones',
    /// weigh as much as the early frames instead of 1e-3 of them. For a pushforward window
    /// the input ends after its unroll steps. `None` or 0: no weights (every window 1).
    pub fn with_loss_speed_power(mut self, p: Option<f64>) -> Self {
        self.loss_speed_power = p.filter(|&p| p != 0.0);
        self.refresh_loss_weights();
        self
    }

    /// Recomputes the loss weights for the current windows.
    fn refresh_loss_weights(&mut self) {
        let Some(p) = self.loss_speed_power else {
            self.loss_weight = None;
            return;
        };
        let raw: Vec<Vec<f64>> = frame_speed_scale(&self.dataset, &self.bx)
            .into_iter()
            .map(|s| {
                s.into_iter()
                    .map(|v| v.max(SPEED_SCALE_FLOOR).powf(-p))
                    .collect()
            })
            .collect();
        // the mean over the windows' last input frames (a pushforward window's input can
        // end up to max_unroll frames later; the mean is over the frames without unroll)
        let mean = self.at_window_ends(&raw).sum::<f64>() / self.windows.len().max(1) as f64;
        self.loss_weight = Some(Arc::new(
            raw.into_iter()
                .map(|s| s.into_iter().map(|v| v / mean).collect())
                .collect(),
        ));
    }

    /// The smallest and the largest loss weight of the training windows (without unroll),
    /// or `None` without loss weights.
    pub fn loss_weight_range(&self) -> Option<(f64, f64)> {
        let w = self.loss_weight.as_ref()?;
        Some(
            self.at_window_ends(w)
                .fold((f64::INFINITY, 0.0), |(lo, hi), v| (lo.min(v), hi.max(v))),
        )
    }

    /// The value of a per-sequence, per-frame `table` at each training window's last
    /// input frame (without unroll).
    fn at_window_ends<'a>(&'a self, table: &'a [Vec<f64>]) -> impl Iterator<Item = f64> + 'a {
        let t = self.input_frames;
        self.windows
            .iter()
            .map(move |w| table[w.sequence][w.start + t - 1])
    }

    /// The loss weight of a window whose model input ends at `frame` of training sequence
    /// `sequence`, or `None` without loss weights.
    fn loss_weight(&self, sequence: usize, frame: usize) -> Option<f32> {
        let w = self.loss_weight.as_ref()?;
        Some(w.get(sequence)?.get(frame).copied().unwrap_or(1.0) as f32)
    }

    /// The factor on the random walk of the window whose last input frame is `frame` of
    /// training sequence `sequence` (1 unless the noise follows the speed).
    fn noise_scale(&self, sequence: usize, frame: usize) -> f64 {
        self.speed_scale
            .as_ref()
            .and_then(|s| s.get(sequence)?.get(frame).copied())
            .unwrap_or(1.0)
    }

    /// The position noise of one input window `[t, n, dim]` of particles typed
    /// `particle_type`: GNS's random walk (its standard deviation `scale` times
    /// `noise_std`), plus the static jitter when there is one (drawn after the walk, so a
    /// source without jitter draws what it always drew). Wall particles (types other than
    /// 0) get none, as in LagrangeBench: they do not move (their draws are still made, so
    /// the fluid's noise does not depend on the walls).
    fn input_noise(
        &self,
        rng: &mut ChaCha8Rng,
        (t, n, dim): (usize, usize, usize),
        scale: f64,
        particle_type: &[i32],
    ) -> Vec<f32> {
        let mut noise = random_walk_noise(rng, t, n, dim, scale * self.noise_std);
        if self.position_jitter > 0.0 {
            let len = n * dim;
            for k in 0..len {
                let z = (self.position_jitter * standard_normal(rng)) as f32;
                for f in 0..t {
                    noise[f * len + k] += z;
                }
            }
        }
        for i in (0..n).filter(|&i| particle_type[i] != 0) {
            for f in 0..t {
                noise[f * n * dim + i * dim..f * n * dim + (i + 1) * dim].fill(0.0);
            }
        }
        noise
    }

    /// The same source with a pushforward schedule: windows keep room for the most unroll
    /// steps, and [`BatchSource::sample`] hands out windows to unroll.
    ///
    /// # Errors
    /// As [`BatchSource::new`], with the unroll steps added to the window length.
    pub fn with_pushforward(mut self, pushforward: Option<Pushforward>) -> Result<Self, DataError> {
        let extra = pushforward.as_ref().map_or(0, Pushforward::max_unroll);
        self.windows = training_windows(&self.dataset, self.input_frames + extra, self.batch_size)?;
        self.pushforward = pushforward;
        self.refresh_loss_weights();
        Ok(self)
    }
    /// What training step `step` trains on: a graph, or (pushforward, when the step draws
    /// unroll steps) the windows to unroll. The draw uses its own seeded stream, so the
    /// windows and the noise are those of [`BatchSource::batch`].
    ///
    /// # Errors
    /// As [`BatchSource::batch`].
    pub fn sample(
        &self,
        step: u64,
        cache: &mut Option<(u64, Vec<usize>)>,
    ) -> Result<TrainBatch, DataError> {
        let unroll = self.pushforward.as_ref().map_or(0, |p| {
            let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
            rng.set_stream(PUSHFORWARD_STREAM + step);
            p.draw(step, rand::Rng::random::<f64>(&mut rng))
        });
        if unroll == 0 {
            return Ok(TrainBatch::Graph(Box::new(self.batch(step, cache)?)));
        }
        let (order, first) = self.order(step, cache);
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(step);
        let (meta, t) = (&self.dataset.meta, self.input_frames);
        let dim = meta.dim;
        let levels = self.levels(step);
        Ok(TrainBatch::Unroll(
            order[first..first + self.batch_size]
                .iter()
                .zip(&levels)
                .map(|(&w, &level)| {
                    let Window { sequence, start } = self.windows[w];
                    let seq = &self.dataset.train.sequences[sequence];
                    let len = seq.n_particles * dim;
                    let mut history = seq.positions[start * len..(start + t) * len].to_vec();
                    let scale = level * self.noise_scale(sequence, start + t - 1);
                    let shape = (t, seq.n_particles, dim);
                    let noise = self.input_noise(&mut rng, shape, scale, &seq.particle_type);
                    for (p, z) in history.iter_mut().zip(&noise) {
                        *p += z;
                    }
                    UnrollWindow {
                        history,
                        target: seq.frame(start + t + unroll, dim).to_vec(),
                        particle_type: seq.particle_type.clone(),
                        force: seq.force(meta).cloned(),
                        unroll,
                        loss_weight: self.loss_weight(sequence, start + t - 1 + unroll),
                    }
                })
                .collect(),
        ))
    }

    /// The current epoch's window order and the first window of `step`'s batch.
    fn order<'c>(
        &self,
        step: u64,
        cache: &'c mut Option<(u64, Vec<usize>)>,
    ) -> (&'c [usize], usize) {
        let per_epoch = self.batches_per_epoch();
        let epoch = step / per_epoch;
        if cache.as_ref().is_none_or(|(e, _)| *e != epoch) {
            *cache = Some((epoch, self.epoch_order(epoch)));
        }
        let order: &[usize] = match cache {
            Some((_, order)) => order,
            None => unreachable!("the cache was filled above"),
        };
        (order, ((step % per_epoch) as usize) * self.batch_size)
    }

    /// Training windows.
    pub fn n_windows(&self) -> usize {
        self.windows.len()
    }

    /// Batches per epoch (the remainder of the windows is left for the next epoch's shuffle).
    pub fn batches_per_epoch(&self) -> u64 {
        (self.windows.len() / self.batch_size) as u64
    }

    /// The capacity the batches are padded to.
    pub fn capacity(&self) -> Capacity {
        self.capacity
    }

    fn epoch_order(&self, epoch: u64) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.windows.len()).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(SHUFFLE_STREAM + epoch);
        order.shuffle(&mut rng);
        order
    }

    /// Batch number `step`, built on the host; `cache` keeps the current epoch's order.
    ///
    /// # Errors
    /// When the batch does not fit the capacity (with the numbers).
    pub fn batch(
        &self,
        step: u64,
        cache: &mut Option<(u64, Vec<usize>)>,
    ) -> Result<HostGraph, DataError> {
        let (order, first) = self.order(step, cache);
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(step);
        let meta = &self.dataset.meta;
        let dim = meta.dim;
        let t = self.input_frames;
        let mut inputs = Vec::with_capacity(self.batch_size);
        let mut weights = Vec::with_capacity(self.batch_size);
        let levels = self.levels(step);
        for (&w, &level) in order[first..first + self.batch_size].iter().zip(&levels) {
            let Window { sequence, start } = self.windows[w];
            weights.extend(self.loss_weight(sequence, start + t - 1));
            let seq = &self.dataset.train.sequences[sequence];
            let len = seq.n_particles * dim;
            let mut positions = seq.positions[start * len..(start + t) * len].to_vec();
            let mut target = seq.frame(start + t, dim).to_vec();
            let scale = level * self.noise_scale(sequence, start + t - 1);
            let shape = (t, seq.n_particles, dim);
            let noise = self.input_noise(&mut rng, shape, scale, &seq.particle_type);
            for (p, z) in positions.iter_mut().zip(&noise) {
                *p += z;
            }
            // the target moves with the last input frame's noise, so the model learns to
            // correct the noisy velocity rather than to reproduce it (GNS); with a position
            // correction beta, with 1 - beta of it, so it also undoes beta of the position
            // noise
            let keep = (1.0 - self.position_correction) as f32;
            for (x, z) in target.iter_mut().zip(&noise[(t - 1) * len..]) {
                *x += keep * z;
            }
            let force = force_field(seq.force(meta), &self.bx, &positions[(t - 1) * len..]);
            inputs.push((positions, target, force, &seq.particle_type));
        }
        let samples: Vec<GraphSample<'_>> = inputs
            .iter()
            .map(|(p, x, f, ty)| GraphSample {
                positions: p,
                n_frames: t,
                particle_type: ty,
                mass: None,
                is_coarse: None,
                target: Some(x),
                force: f.as_deref(),
            })
            .collect();
        let unusable = |e: mrflow_graphs::GraphsError| {
            DataError::unusable(format!("batch {step}"), e.to_string())
        };
        let mut g = HostGraph::build(&samples, &self.bx, meta.connectivity_radius, self.capacity)
            .map_err(unusable)?;
        if !weights.is_empty() {
            g.set_loss_weights(&weights).map_err(unusable)?;
        }
        Ok(g)
    }
}

/// A batch and its step, or why it could not be made.
pub type Batch = Result<(u64, TrainBatch), DataError>;

/// Makes batches `steps` in order on a worker thread, `prefetch` ahead.
pub struct Loader {
    rx: Option<Receiver<Batch>>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl Loader {
    /// Starts the worker.
    pub fn spawn(source: Arc<BatchSource>, steps: Range<u64>, prefetch: usize) -> Self {
        let (tx, rx): (SyncSender<Batch>, _) = sync_channel(prefetch.max(1));
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::Builder::new()
            .name("mrflow-loader".into())
            .spawn(move || {
                let mut cache = None;
                for step in steps {
                    if flag.load(Ordering::Relaxed) {
                        break;
                    }
                    let b = source.sample(step, &mut cache).map(|g| (step, g));
                    let failed = b.is_err();
                    if tx.send(b).is_err() || failed {
                        break;
                    }
                }
            })
            .ok();
        Self {
            rx: Some(rx),
            stop,
            handle,
        }
    }

    /// The next batch, `None` when the range is done.
    pub fn next_batch(&mut self) -> Option<Batch> {
        match self.rx.as_ref()?.recv() {
            Ok(b) => Some(b),
            Err(_) if self.handle.is_none() => Some(Err(DataError::unusable(
                "the loader",
                "its thread could not be started",
            ))),
            Err(_) => None,
        }
    }
}

impl Drop for Loader {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // dropping the receiver unblocks a worker waiting to send
        self.rx = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::Sequence;
    use mrflow_graphs::BodyForce;

    fn lattice_dataset(frames: usize) -> LearnDataset {
        // 8 x 8 particles drifting with a small shear in a periodic unit box
        let n_side = 8;
        let dx = 1.0 / n_side as f32;
        let mut positions = Vec::new();
        for t in 0..frames {
            for i in 0..n_side {
                for j in 0..n_side {
                    let y = (j as f32 + 0.5) * dx;
                    let x = ((i as f32 + 0.5) * dx + 0.003 * t as f32 * (y - 0.5)).rem_euclid(1.0);
                    positions.extend([x, y]);
                }
            }
        }
        let seq = Sequence {
            positions,
            particle_type: vec![0; n_side * n_side],
            n_frames: frames,
            n_particles: n_side * n_side,
            external_force: None,
        };
        LearnDataset {
            meta: DatasetMeta {
                dim: 2,
                bounds: vec![[0.0, 1.0], [0.0, 1.0]],
                periodic: vec![true, true],
                dt: 0.05,
                dx: dx as f64,
                connectivity_radius: 1.5 * dx as f64,
                external_force: Some(BodyForce::ReversePoiseuille { magnitude: 1.0 }),
                bodies: vec![],
                stats: None,
            },
            train: Split {
                sequences: vec![seq.clone()],
            },
            valid: Split {
                sequences: vec![seq.clone()],
            },
            test: Split {
                sequences: vec![seq],
            },
        }
    }

    #[test]
    fn a_trajectory_with_its_own_force_feeds_it_to_its_graphs() {
        let mut ds = lattice_dataset(8);
        ds.train.sequences[0].external_force =
            Some(BodyForce::ReversePoiseuille { magnitude: 2.5 });
        let ds = Arc::new(ds);
        let cap = estimate_capacity(&ds.meta, &ds.train, 1, 1.2, 10).expect("capacity");
        let src = BatchSource::new(ds.clone(), 6, 1, 0.0, 1, cap).expect("source");
        let g = src.batch(0, &mut None).expect("batch");
        let force = g.force.expect("the dataset has a body force");
        // +2.5 along x below mid-height, -2.5 above; nothing across; padding zero
        let t = g.n_frames - 1;
        for i in 0..g.n_node {
            let y = g.position_history[(t * g.capacity.nodes + i) * 2 + 1];
            let want = if y <= 0.5 { 2.5 } else { -2.5 };
            assert_eq!(
                (force[2 * i], force[2 * i + 1]),
                (want, 0.0),
                "node {i} at y = {y}"
            );
        }
        // the other splits keep the dataset's magnitude
        assert_eq!(
            ds.valid.sequences[0].force(&ds.meta),
            Some(&BodyForce::ReversePoiseuille { magnitude: 1.0 })
        );
    }

    #[test]
    fn the_pushforward_schedule_opens_options_by_step_and_weighs_them() {
        let p = Pushforward {
            steps: vec![0, 100],
            unrolls: vec![0, 2],
            probs: vec![3.0, 1.0],
        };
        assert!(p.validate().is_ok());
        assert_eq!(p.max_unroll(), 2);
        assert!(
            (0..10).all(|k| p.draw(50, k as f64 / 10.0) == 0),
            "only 0 before step 100"
        );
        assert_eq!(p.draw(200, 0.74), 0);
        assert_eq!(p.draw(200, 0.76), 2);
        let bad = |steps: Vec<u64>, unrolls: Vec<usize>, probs: Vec<f64>| {
            Pushforward {
                steps,
                unrolls,
                probs,
            }
            .validate()
            .unwrap_err()
            .key
        };
        assert_eq!(bad(vec![5], vec![1], vec![1.0]), "steps");
        assert_eq!(bad(vec![0, 10], vec![1], vec![1.0, 1.0]), "unrolls");
        assert_eq!(bad(vec![0, 10, 5], vec![0, 1, 2], vec![1.0; 3]), "steps");
        assert_eq!(bad(vec![0], vec![1], vec![0.0]), "probs");
    }

    #[test]
    fn a_pushforward_sample_is_the_batch_input_and_the_frame_after_its_unroll() {
        let ds = Arc::new(lattice_dataset(20));
        let cap = estimate_capacity(&ds.meta, &ds.train, 1, 1.2, 10).expect("capacity");
        let always = Pushforward {
            steps: vec![0],
            unrolls: vec![2],
            probs: vec![1.0],
        };
        let src = BatchSource::new(ds.clone(), 6, 1, 3e-4, 5, cap)
            .and_then(|s| s.with_pushforward(Some(always)))
            .expect("source");
        // windows keep room for 2 unroll steps: 20 - 6 - 2 = 12
        assert_eq!(src.n_windows(), 12);
        let mut cache = None;
        for step in [0, 3, 11] {
            let plain = src.batch(step, &mut cache).expect("batch");
            let TrainBatch::Unroll(w) = src.sample(step, &mut cache).expect("sample") else {
                panic!("every step unrolls");
            };
            assert_eq!((w.len(), w[0].unroll), (1, 2));
            // the same window and noise as the plain batch (its real nodes)
            let (n, cap_n) = (64, plain.capacity.nodes);
            for f in 0..6 {
                let got = &w[0].history[f * n * 2..(f + 1) * n * 2];
                let want = &plain.position_history[f * cap_n * 2..f * cap_n * 2 + n * 2];
                assert_eq!(got, want, "step {step}, frame {f}");
            }
            // the random walk starts at zero, so the oldest input frame is a true frame:
            // it names the window, and the target is the true frame 2 + 1 steps after the
            // input (no noise)
            let seq = &ds.train.sequences[0];
            let start = (0..seq.n_frames)
                .find(|&s| seq.frame(s, 2) == &w[0].history[..n * 2])
                .expect("the oldest frame is noise-free");
            assert_eq!(w[0].target, seq.frame(start + 8, 2), "step {step}");
        }
    }

    #[test]
    fn batches_are_a_function_of_seed_and_step() {
        let ds = Arc::new(lattice_dataset(20));
        let cap = estimate_capacity(&ds.meta, &ds.train, 2, 1.2, 100).expect("capacity");
        // 64 particles with 8 neighbours each (1.5 dx covers the 3x3 block): 512 per graph
        assert_eq!(cap.nodes, 129);
        assert_eq!(cap.edges, (2.0f64 * 512.0 * 1.2).ceil() as usize);
        let src = Arc::new(BatchSource::new(ds, 6, 2, 3e-4, 11, cap).expect("source"));
        assert_eq!(src.n_windows(), 14);
        assert_eq!(src.batches_per_epoch(), 7);
        let mut cache = None;
        let direct: Vec<HostGraph> = (0..10)
            .map(|s| src.batch(s, &mut cache).expect("batch"))
            .collect();
        // a loader started at step 4 (a resumed run) sees the same batches 4..10
        let mut loader = Loader::spawn(src.clone(), 4..10, 2);
        for want in &direct[4..] {
            let (_, got) = loader.next_batch().expect("batch").expect("ok");
            match got {
                TrainBatch::Graph(g) => assert_eq!(&*g, want),
                TrainBatch::Unroll(_) => panic!("no pushforward was asked for"),
            }
        }
        assert!(loader.next_batch().is_none());
        // different steps differ (order and noise)
        assert_ne!(direct[0].position_history, direct[1].position_history);
        // the force field follows the current positions: +1 below y = 0.5, -1 above
        let f = direct[0].force.as_ref().expect("force");
        let (hist, cap_n) = (&direct[0].position_history, cap.nodes);
        for i in 0..direct[0].n_node {
            let y = hist[(5 * cap_n + i) * 2 + 1];
            assert_eq!(f[i * 2], if y <= 0.5 { 1.0 } else { -1.0 });
        }
    }

    #[test]
    fn noise_moves_the_target_with_the_last_frame() {
        let ds = Arc::new(lattice_dataset(8));
        let cap = estimate_capacity(&ds.meta, &ds.train, 1, 1.5, 100).expect("capacity");
        let noisy = BatchSource::new(ds.clone(), 6, 1, 1e-3, 3, cap).expect("noisy");
        let clean = BatchSource::new(ds, 6, 1, 0.0, 3, cap).expect("clean");
        let (a, b) = (
            noisy.batch(0, &mut None).expect("a"),
            clean.batch(0, &mut None).expect("b"),
        );
        let (ta, tb) = (
            a.target_acceleration.expect("ta"),
            b.target_acceleration.expect("tb"),
        );
        // the clean target: x_{t+1} - 2 x_t + x_{t-1} of the shear drift = 0 exactly
        assert!(tb.iter().all(|x| x.abs() < 1e-6));
        // with noise: target position shifted by the last noise n_5, so the target
        // acceleration is -(n_5 - n_4) = minus the last velocity noise, std 1e-3
        let rms = (ta.iter().map(|x| (x * x) as f64).sum::<f64>() / (64.0 * 2.0)).sqrt();
        assert!(rms > 5e-4 && rms < 2e-3, "{rms}");
        let dv: Vec<f32> = (0..128)
            .map(|k| {
                a.velocity_history[4 * cap.nodes * 2 + k]
                    - b.velocity_history[4 * cap.nodes * 2 + k]
            })
            .collect();
        for k in 0..128 {
            assert!((ta[k] + dv[k]).abs() < 1e-6, "{k}: {} vs {}", ta[k], dv[k]);
        }
    }

    #[test]
    fn wall_particles_get_no_noise_and_the_fluid_the_same_noise_as_without_walls() {
        let fluid = Arc::new(lattice_dataset(8));
        let mut walled = (*fluid).clone();
        // the first row of particles typed as a wall (LagrangeBench's SOLID_WALL)
        for s in [&mut walled.train, &mut walled.valid, &mut walled.test] {
            s.sequences[0].particle_type[..8].fill(1);
        }
        let walled = Arc::new(walled);
        let cap = estimate_capacity(&fluid.meta, &fluid.train, 1, 1.5, 100).expect("capacity");
        let batch = |ds: &Arc<LearnDataset>, noise: f64| {
            let src = BatchSource::new(ds.clone(), 6, 1, noise, 3, cap)
                .expect("source")
                .with_position_jitter(noise);
            src.batch(0, &mut None).expect("batch")
        };
        let (a, b) = (batch(&fluid, 1e-3), batch(&walled, 1e-3));
        let clean = batch(&walled, 0.0).position_history;
        for f in 0..6 {
            for i in 0..64 {
                for k in 0..2 {
                    let at = (f * cap.nodes + i) * 2 + k;
                    let (x, y) = (a.position_history[at], b.position_history[at]);
                    if i < 8 {
                        assert_eq!(y, clean[at], "wall {i} moved in frame {f}");
                        assert_ne!(x, y, "the fluid-only batch has noise there");
                    } else {
                        assert_eq!(x, y, "fluid particle {i}, frame {f}");
                    }
                }
            }
        }
    }

    #[test]
    fn position_correction_takes_its_share_of_the_last_position_noise_off_the_target() {
        let ds = Arc::new(lattice_dataset(8));
        let cap = estimate_capacity(&ds.meta, &ds.train, 1, 1.5, 100).expect("capacity");
        let batch = |beta: f64, noise: f64| {
            BatchSource::new(ds.clone(), 6, 1, noise, 3, cap)
                .expect("source")
                .with_position_correction(beta)
                .batch(0, &mut None)
                .expect("batch")
        };
        let target = |beta: f64| batch(beta, 1e-3).target_acceleration.expect("target");
        let (t0, t1, th) = (target(0.0), target(1.0), target(0.5));
        // the last input frame's position noise n_5: the noisy minus the clean positions
        let (noisy, clean) = (batch(0.0, 1e-3), batch(0.0, 0.0));
        let last = 5 * cap.nodes * 2;
        let n5: Vec<f32> = (0..128)
            .map(|k| noisy.position_history[last + k] - clean.position_history[last + k])
            .collect();
        let rms = (n5.iter().map(|x| (x * x) as f64).sum::<f64>() / 128.0).sqrt();
        assert!(rms > 5e-4, "the position noise is there: {rms}");
        // the target (frame units) is x_target - 2 x_5 + x_4: taking beta n_5 off x_target
        // takes beta n_5 off the target acceleration, nothing else changes
        for k in 0..128 {
            assert!((t1[k] - t0[k] + n5[k]).abs() < 1e-6, "{k}: beta 1");
            assert!((th[k] - t0[k] + 0.5 * n5[k]).abs() < 1e-6, "{k}: beta 0.5");
        }
        // the inputs are those of beta = 0; out-of-range values are clamped
        assert_eq!(batch(1.0, 1e-3).velocity_history, noisy.velocity_history);
        assert_eq!(target(3.0), t1);
        assert_eq!(target(-1.0), t0);
    }

    #[test]
    fn position_jitter_is_static_and_the_correction_takes_it_off_the_target() {
        let ds = Arc::new(lattice_dataset(8));
        let cap = estimate_capacity(&ds.meta, &ds.train, 1, 1.5, 100).expect("capacity");
        let batch = |jitter: f64, beta: f64| {
            BatchSource::new(ds.clone(), 6, 1, 0.0, 3, cap)
                .expect("source")
                .with_position_jitter(jitter)
                .with_position_correction(beta)
                .batch(0, &mut None)
                .expect("batch")
        };
        let (clean, jittered) = (batch(0.0, 0.0), batch(2e-3, 0.0));
        // the velocities stay clean (to the rounding of positions near 1 in f32)
        for (a, b) in jittered
            .velocity_history
            .iter()
            .zip(&clean.velocity_history)
        {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
        // every input frame is offset by the same draw, of the stated size
        let (nodes, frame) = (cap.nodes * 2, 128);
        let offset = |f: usize| -> Vec<f32> {
            (0..frame)
                .map(|k| {
                    jittered.position_history[f * nodes + k] - clean.position_history[f * nodes + k]
                })
                .collect()
        };
        let first = offset(0);
        for f in 1..6 {
            for (a, b) in offset(f).iter().zip(&first) {
                assert!((a - b).abs() < 1e-6, "frame {f}: {a} vs {b}");
            }
        }
        let rms = (first.iter().map(|x| (x * x) as f64).sum::<f64>() / frame as f64).sqrt();
        assert!(rms > 1.4e-3 && rms < 2.6e-3, "{rms}");
        // the target moves with the jitter: the acceleration is that of the clean window
        let (tc, tj) = (
            clean.target_acceleration.expect("clean"),
            jittered.target_acceleration.expect("jittered"),
        );
        for (a, b) in tj.iter().zip(&tc) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
        // with full correction the target asks for the jitter back: -offset
        let tf = batch(2e-3, 1.0).target_acceleration.expect("corrected");
        for k in 0..frame {
            assert!((tf[k] - tc[k] + first[k]).abs() < 1e-6, "{k}");
        }
        // no jitter draws nothing: the random-walk noise is what it was
        let walk = |jitter: f64| {
            BatchSource::new(ds.clone(), 6, 1, 1e-3, 3, cap)
                .expect("source")
                .with_position_jitter(jitter)
                .batch(0, &mut None)
                .expect("batch")
                .position_history
        };
        assert_eq!(walk(0.0), walk(-1.0));
        assert_eq!(
            walk(0.0),
            BatchSource::new(ds.clone(), 6, 1, 1e-3, 3, cap)
                .expect("source")
                .batch(0, &mut None)
                .expect("batch")
                .position_history
        );
    }

    #[test]
    fn noise_following_speed_scales_each_window_by_its_last_frame_speed() {
        // one window (7 frames, 6 input frames): every particle drifts by c f^2 along x, so
        // frame f moves by c (2f - 1): speeds 1, 3, 5, 7, 9, 11 (times c) for frames 1..6,
        // frame 0 taking frame 1's; the window's last input frame is 5
        let drifting = |accelerate: bool| {
            let mut ds = lattice_dataset(7);
            let seq = &mut ds.train.sequences[0];
            let len = seq.n_particles * 2;
            let first = seq.positions[..len].to_vec();
            for f in 0..7 {
                let shift = 2e-3 * if accelerate { (f * f) as f32 } else { f as f32 };
                for (k, x) in seq.positions[f * len..(f + 1) * len].iter_mut().enumerate() {
                    *x = if k % 2 == 0 {
                        (first[k] + shift).rem_euclid(1.0)
                    } else {
                        first[k]
                    };
                }
            }
            Arc::new(ds)
        };
        let noise = |ds: &Arc<LearnDataset>, follow: bool| {
            let cap = estimate_capacity(&ds.meta, &ds.train, 1, 1.5, 100).expect("capacity");
            let batch = |std: f64| {
                BatchSource::new(ds.clone(), 6, 1, std, 3, cap)
                    .expect("source")
                    .with_noise_following_speed(follow)
                    .batch(0, &mut None)
                    .expect("batch")
                    .position_history
            };
            let (noisy, clean) = (batch(1e-3), batch(0.0));
            noisy
                .iter()
                .zip(&clean)
                .map(|(a, b)| f64::from(a - b))
                .collect::<Vec<_>>()
        };
        let ds = drifting(true);
        let (plain, follow) = (noise(&ds, false), noise(&ds, true));
        // the same draws, scaled by 9 / mean(1, 1, 3, 5, 7, 9, 11) = 63 / 37
        let expected = 63.0 / 37.0;
        let mut checked = 0;
        for (a, b) in follow.iter().zip(&plain) {
            if b.abs() > 1e-4 {
                assert!(
                    (a / b - expected).abs() < 2e-3,
                    "{a} / {b} against {expected}"
                );
                checked += 1;
            }
        }
        assert!(checked > 300, "the noise is there: {checked} entries");
        // a steady drift has every frame at the mean speed: the noise is what it was
        let steady = drifting(false);
        for (a, b) in noise(&steady, true).iter().zip(&noise(&steady, false)) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }

    #[test]
    fn noise_levels_scale_each_window_by_its_own_draw_from_the_range() {
        let ds = Arc::new(lattice_dataset(20));
        let cap = estimate_capacity(&ds.meta, &ds.train, 2, 1.5, 100).expect("capacity");
        let n = 64;
        // the input noise of each of the two windows of `step`: noisy minus clean history
        let noise = |levels: Option<[f64; 2]>, step: u64| {
            let batch = |std: f64| {
                BatchSource::new(ds.clone(), 6, 2, std, 3, cap)
                    .expect("source")
                    .with_noise_levels(levels)
                    .batch(step, &mut None)
                    .expect("batch")
                    .position_history
            };
            let (noisy, clean) = (batch(1e-3), batch(0.0));
            let cap_n = noisy.len() / (6 * 2);
            (0..2)
                .map(|g| {
                    (0..6)
                        .flat_map(|f| {
                            let at = f * cap_n * 2 + g * n * 2;
                            (at..at + n * 2).map(|k| f64::from(noisy[k] - clean[k]))
                        })
                        .collect::<Vec<_>>()
                })
                .collect::<Vec<_>>()
        };
        let mut factors = Vec::new();
        for step in 0..6 {
            let (plain, scaled) = (noise(None, step), noise(Some([0.0, 2.0]), step));
            for (p, s) in plain.iter().zip(&scaled) {
                // one factor per window: the least-squares ratio, and every entry on it
                let factor = s.iter().zip(p).map(|(a, b)| a * b).sum::<f64>()
                    / p.iter().map(|b| b * b).sum::<f64>();
                assert!((0.0..=2.0).contains(&factor), "{factor}");
                for (a, b) in s.iter().zip(p) {
                    assert!((a - factor * b).abs() < 1e-6, "{a} vs {factor} x {b}");
                }
                factors.push(factor);
            }
            // the same draws again, and one level is no level
            assert_eq!(scaled, noise(Some([0.0, 2.0]), step), "step {step}");
            assert_eq!(plain, noise(Some([1.0, 1.0]), step), "step {step}");
        }
        // the two windows of a step and the steps draw their own levels, across the range
        factors.sort_by(f64::total_cmp);
        assert!(
            factors.windows(2).all(|w| w[1] - w[0] > 1e-6),
            "{factors:?}"
        );
        assert!(factors[0] < 0.7 && factors[11] > 1.3, "{factors:?}");
        // a fixed level [a, a] is that factor exactly
        for (p, s) in noise(None, 2).iter().zip(&noise(Some([0.5, 0.5]), 2)) {
            for (a, b) in s.iter().zip(p) {
                assert!((a - 0.5 * b).abs() < 1e-6, "{a} vs 0.5 x {b}");
            }
        }
        // a pushforward window carries its batch's level
        let always = Pushforward {
            steps: vec![0],
            unrolls: vec![1],
            probs: vec![1.0],
        };
        let src = BatchSource::new(ds.clone(), 6, 2, 1e-3, 3, cap)
            .and_then(|s| s.with_pushforward(Some(always)))
            .expect("source")
            .with_noise_levels(Some([0.0, 2.0]));
        let plain = src.batch(4, &mut None).expect("batch");
        let TrainBatch::Unroll(w) = src.sample(4, &mut None).expect("sample") else {
            panic!("every step unrolls");
        };
        let cap_n = plain.capacity.nodes;
        for (g, window) in w.iter().enumerate() {
            for f in 0..6 {
                let at = f * cap_n * 2 + g * n * 2;
                assert_eq!(
                    &window.history[f * n * 2..(f + 1) * n * 2],
                    &plain.position_history[at..at + n * 2],
                    "window {g}, frame {f}"
                );
            }
        }
    }

    #[test]
    fn loss_weights_follow_the_inverse_speed_power_with_mean_one() {
        // 9 frames, every particle drifting by c f^2 along x: frame f moves by c (2f - 1),
        // speeds 1, 1, 3, 5, ..., 15 (times c) for frames 0..8 (frame 0 takes frame 1's);
        // 6 input frames give 3 windows whose inputs end at frames 5, 6, 7 (speeds 9, 11, 13)
        let mut ds = lattice_dataset(9);
        let seq = &mut ds.train.sequences[0];
        let len = seq.n_particles * 2;
        let first = seq.positions[..len].to_vec();
        for f in 0..9 {
            let shift = 1e-3 * (f * f) as f32;
            for (k, x) in seq.positions[f * len..(f + 1) * len].iter_mut().enumerate() {
                *x = if k % 2 == 0 {
                    (first[k] + shift).rem_euclid(1.0)
                } else {
                    first[k]
                };
            }
        }
        let ds = Arc::new(ds);
        let cap = estimate_capacity(&ds.meta, &ds.train, 1, 1.5, 100).expect("capacity");
        let source = |p: Option<f64>| {
            BatchSource::new(ds.clone(), 6, 1, 1e-4, 3, cap)
                .expect("source")
                .with_loss_speed_power(p)
        };
        let weights = |src: &BatchSource| -> Vec<f64> {
            let mut cache = None;
            let mut w: Vec<f64> = (0..src.batches_per_epoch())
                .map(|step| {
                    let g = src.batch(step, &mut cache).expect("batch");
                    let w = g.loss_weight.expect("weighted");
                    // one weight on every real node, none on the padding
                    assert!(w[..g.n_node].iter().all(|&x| x == w[0]));
                    assert!(w[g.n_node..].iter().all(|&x| x == 0.0));
                    f64::from(w[0])
                })
                .collect();
            w.sort_by(f64::total_cmp);
            w
        };
        assert_eq!(
            source(None).batch(0, &mut None).expect("batch").loss_weight,
            None
        );
        assert_eq!(source(None).loss_weight_range(), None);
        assert_eq!(
            source(Some(0.0))
                .batch(0, &mut None)
                .expect("batch")
                .loss_weight,
            None
        );
        for p in [1.0, 2.0] {
            let w = weights(&source(Some(p)));
            let raw: Vec<f64> = [13.0f64, 11.0, 9.0].iter().map(|s| s.powf(-p)).collect();
            let mean = raw.iter().sum::<f64>() / 3.0;
            for (got, want) in w.iter().zip(&raw) {
                assert!(
                    (got - want / mean).abs() < 1e-5 * want / mean,
                    "p {p}: {got} vs {}",
                    want / mean
                );
            }
            assert!((w.iter().sum::<f64>() / 3.0 - 1.0).abs() < 1e-6);
            let (lo, hi) = source(Some(p)).loss_weight_range().expect("weighted");
            assert!(
                (lo - w[0]).abs() < 1e-6 && (hi - w[2]).abs() < 1e-6,
                "{lo} {hi} {w:?}"
            );
        }
        // a pushforward window's input ends after its unroll steps: with 1 unroll the
        // 2 windows of 8 frames end at frames 6 and 7 after it, the weights' mean taken
        // over the frames 5 and 6 their inputs end at before it
        let pf = source(Some(2.0))
            .with_pushforward(Some(Pushforward {
                steps: vec![0],
                unrolls: vec![1],
                probs: vec![1.0],
            }))
            .expect("pushforward");
        let mean = (9.0f64.powi(-2) + 11.0f64.powi(-2)) / 2.0;
        let mut got: Vec<f64> = (0..2)
            .map(|step| match pf.sample(step, &mut None).expect("sample") {
                TrainBatch::Unroll(w) => f64::from(w[0].loss_weight.expect("weighted")),
                TrainBatch::Graph(_) => panic!("every step unrolls"),
            })
            .collect();
        got.sort_by(f64::total_cmp);
        for (g, s) in got.iter().zip([13.0f64, 11.0]) {
            let want = s.powi(-2) / mean;
            assert!((g - want).abs() < 1e-5 * want, "{g} vs {want}");
        }
    }
}
