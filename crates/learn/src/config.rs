//! Run configurations (`configs/train/*.yaml`): the dataset, the network, the optimiser
//! and the schedule of a training run, with `--set key=value` overrides and errors that
//! name the file, the key and the value (through `mrflow-io`).

use std::path::{Path, PathBuf};

use mrflow_data::LearnDataset;
use mrflow_io::{Format, Invalid, Validate};
use mrflow_layers::GnsConfig;
use serde::{Deserialize, Serialize};

use crate::error::LearnError;

/// Where the trajectories come from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "format", rename_all = "snake_case", deny_unknown_fields)]
pub enum DataSource {
    /// An mrflow dataset directory: one trajectory (`sph`), split in time, or a family of
    /// trajectories (`family`), split by trajectory.
    Mrflow {
        /// The directory `sph` or `family` wrote.
        path: PathBuf,
        /// Fractions of the frames of a single trajectory for training and validation; the
        /// rest is the test part (default: `[0.5, 0.25]`, LagrangeBench's 2:1:1). A family
        /// is split by trajectory and does not use it.
        #[serde(default = "default_split")]
        split: [f64; 2],
    },
    /// A LagrangeBench directory (`metadata.json`, `{train,valid,test}.h5`); needs the
    /// `hdf5` cargo feature.
    Lagrangebench {
        /// The directory.
        path: PathBuf,
    },
}

impl DataSource {
    /// `path (format)`, for messages.
    pub fn describe(&self) -> String {
        match self {
            DataSource::Mrflow { path, .. } => format!("{} (mrflow)", path.display()),
            DataSource::Lagrangebench { path } => format!("{} (LagrangeBench)", path.display()),
        }
    }
}

/// The default training and validation fractions of a single trajectory (LagrangeBench's
/// 2:1:1 split in time).
pub fn default_split() -> [f64; 2] {
    [0.5, 0.25]
}

/// The data section of a run configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// The dataset.
    pub source: DataSource,
    /// Input frames per sample (default: `6`, i.e. 5 velocities).
    #[serde(default = "default_input_frames")]
    pub input_frames: usize,
    /// The latest accelerations of the input history (`v_k - v_(k-1)`, normalised like
    /// the target) as extra node features, at most `input_frames - 2` (default: `0`,
    /// LagrangeBench's features).
    #[serde(default)]
    pub input_accelerations: usize,
    /// Graphs per batch (default: `1`, LagrangeBench RPF-2D).
    #[serde(default = "default_batch")]
    pub batch_size: usize,
    /// Random-walk noise on the input velocities, frame units (default: `3e-4`,
    /// LagrangeBench RPF-2D, unless `noise_relative` is given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_std: Option<f64>,
    /// The same noise relative to the training data's velocities: `noise_relative` times
    /// their root-mean-square standard deviation over the axes (frame units), so one value
    /// carries over between datasets of different speeds. Not with `noise_std`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_relative: Option<f64>,
    /// Scale the random walk of each window by the speed of its last input frame over the
    /// training data's mean speed (default: `false`, one noise for every window), so a
    /// decaying flow sees the same noise relative to its velocities early and late (see
    /// [`mrflow_data::loader::BatchSource::with_noise_following_speed`]).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub noise_follows_speed: bool,
    /// A noise level drawn per window (default: none, one level): each window's random
    /// walk is multiplied by a factor drawn uniformly from `[lo, hi]`, with `0 <= lo <= hi
    /// <= 10`; `[0, 1.732]` keeps the mean noise variance. From `lo = 0` the network also
    /// sees clean inputs and learns to take out of an input the noise the input has, not
    /// the training noise (see [`mrflow_data::loader::BatchSource::with_noise_levels`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_levels: Option<[f64; 2]>,
    /// Read each graph's inputs and predict its acceleration in units of the graph's own
    /// speed (default: `false`): the velocity history is divided by `s`, the RMS speed of
    /// the last input frame over the training data's mean, `ln s` is one more node
    /// feature, and the predicted acceleration is multiplied by `s` (the normalisation
    /// statistics are those of the scaled training data). A decaying flow's late, slow
    /// frames then look to the network like its early ones, and its errors shrink with
    /// the flow. For flows whose speed sets their accelerations (a decaying vortex); not
    /// for a flow spun up from rest by a body force, whose first frames have no speed to
    /// scale by. Mean decoder only (see [`mrflow_layers::featurize::Features::speed_reference`]).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub scale_by_speed: bool,
    /// Weight each training window's loss by the speed of its last input frame (over the
    /// training data's mean speed) to the power `-loss_speed_power`, the weights scaled to
    /// mean 1 over the training windows (default: none, every window weighs 1). With `2`
    /// the loss is the relative error of the acceleration, so a decaying flow's late,
    /// slow frames weigh as much as its early ones; in `[0, 4]`, mean decoder only (see
    /// [`mrflow_data::loader::BatchSource::with_loss_speed_power`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss_speed_power: Option<f64>,
    /// The share of the input noise's last position error the target asks the model to
    /// undo per step, in `[0, 1]` (default: `0`, GNS's target: the model corrects the noisy
    /// velocity and keeps the noisy position). Above 0 the model learns to pull disordered
    /// particles back, a learned counterpart of particle shifting (see
    /// [`mrflow_data::loader::BatchSource::with_position_correction`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_position_correction: Option<f64>,
    /// Static position jitter on the inputs, box units (default: none): each particle
    /// offset by a normal draw of this standard deviation in every input frame, so the
    /// arrangement is disturbed and the velocities are not; with
    /// `noise_position_correction` the model learns to undo that share of it (see
    /// [`mrflow_data::loader::BatchSource::with_position_jitter`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_position_jitter: Option<f64>,
    /// LagrangeBench's pushforward schedule (default: none; see
    /// [`mrflow_data::loader::Pushforward`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pushforward: Option<mrflow_data::loader::Pushforward>,
    /// Edge capacity over the most edges seen in the training frames (default: `1.2`).
    #[serde(default = "default_headroom")]
    pub edge_headroom: f64,
    /// Batches the loader thread prepares ahead (default: `4`).
    #[serde(default = "default_prefetch")]
    pub prefetch: usize,
}

fn default_input_frames() -> usize {
    6
}
fn default_batch() -> usize {
    1
}
/// The input noise when neither `noise_std` nor `noise_relative` is given (frame units).
pub const DEFAULT_NOISE_STD: f64 = 3e-4;

impl DataConfig {
    /// The standard deviation of the input noise in frame units, for training data with
    /// the statistics `stats`.
    pub fn noise_std(&self, stats: &mrflow_data::Normalisation) -> f64 {
        match (self.noise_std, self.noise_relative) {
            (Some(abs), _) => abs,
            (None, Some(rel)) => {
                let s = &stats.velocity.std;
                rel * (s.iter().map(|v| v * v).sum::<f64>() / s.len().max(1) as f64).sqrt()
            }
            (None, None) => DEFAULT_NOISE_STD,
        }
    }
}
fn default_headroom() -> f64 {
    1.2
}
fn default_prefetch() -> usize {
    4
}

/// Adam with an exponentially decaying learning rate,
/// `lr(s) = lr_final + (lr - lr_final) * decay_rate^(s / decay_steps)`
/// (LagrangeBench: `lr` 5e-4, `lr_final` 1e-6, rate 0.1 per 1e5 steps). Missing keys take
/// the values of [`OptimizerConfig::default`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OptimizerConfig {
    /// Initial learning rate (default: `5e-4`).
    pub lr: f64,
    /// Final learning rate (default: `1e-6`).
    pub lr_final: f64,
    /// Decay factor per `decay_steps` (default: `0.1`).
    pub decay_rate: f64,
    /// Steps over which the rate decays by `decay_rate` (default: `100000`).
    pub decay_steps: u64,
    /// Clip the gradient norm to this value (default: none).
    #[serde(default)]
    pub grad_clip_norm: Option<f64>,
    /// Ramp the learning rate up linearly over this many first steps (default `0`: none):
    /// Adam's first updates, with its second-moment estimate from a handful of batches,
    /// are the largest of a run.
    #[serde(default)]
    pub warmup_steps: u64,
}

impl Default for OptimizerConfig {
    fn default() -> Self {
        Self {
            lr: 5e-4,
            lr_final: 1e-6,
            decay_rate: 0.1,
            decay_steps: 100_000,
            grad_clip_norm: None,
            warmup_steps: 0,
        }
    }
}

impl OptimizerConfig {
    /// The learning rate at step `s`: the decay, times `(s + 1) / warmup_steps` during the
    /// warm-up.
    pub fn lr_at(&self, s: u64) -> f64 {
        let warm = if s < self.warmup_steps {
            (s + 1) as f64 / self.warmup_steps as f64
        } else {
            1.0
        };
        warm * self.decayed_lr(s)
    }

    /// The exponential decay alone.
    fn decayed_lr(&self, s: u64) -> f64 {
        self.lr_final
            + (self.lr - self.lr_final)
                * self
                    .decay_rate
                    .powf(s as f64 / self.decay_steps.max(1) as f64)
    }
}

/// How long to train and how often to log, save and validate. Missing keys take the
/// values of [`ScheduleConfig::default`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScheduleConfig {
    /// Training steps (default: `1000`).
    pub steps: u64,
    /// Steps between checkpoints (default: `200`).
    pub checkpoint_every: u64,
    /// Steps between `metrics.jsonl` lines (default: `10`).
    pub log_every: u64,
    /// Steps between validation rollouts; 0 turns them off (default: `500`).
    pub validate_every: u64,
    /// Steps of each validation rollout (default: `20`).
    pub validation_steps: usize,
    /// Windows of `input + validation_steps` frames each validation rolls out, evenly
    /// spaced over all windows of the validation split (LagrangeBench's protocol, thinned
    /// to the budget; default: `4`).
    pub validation_windows: usize,
    /// Each validation also rolls every validation trajectory out at full length, from its
    /// first frames to its end, and logs the kinetic energy's error at the end and the
    /// position MSE over the whole rollout (default: `false`): what a full-length rollout
    /// does, read while training, on the validation split.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub validation_full_length: bool,
    /// Which validation's weights `checkpoint/weights-best.bpk` keeps (default: `mse20`,
    /// the lowest MSE20, as LagrangeBench keeps its best checkpoint): `full_length` keeps
    /// the lowest mean `|E_end / E_true,end - 1|` of the full-length validation (needs
    /// `validation_full_length: true`).
    #[serde(skip_serializing_if = "KeepBest::is_mse20")]
    pub keep_best: KeepBest,
}

/// The validation measure whose best weights a run keeps ([`ScheduleConfig::keep_best`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KeepBest {
    /// The lowest position MSE over the validation windows' first 20 steps.
    #[default]
    Mse20,
    /// The lowest kinetic-energy error at the end of the full-length validation rollouts.
    FullLength,
}

impl KeepBest {
    fn is_mse20(&self) -> bool {
        *self == Self::Mse20
    }
}

impl Default for ScheduleConfig {
    fn default() -> Self {
        Self {
            steps: 1000,
            checkpoint_every: 200,
            log_every: 10,
            validate_every: 500,
            validation_steps: 20,
            validation_windows: 4,
            validation_full_length: false,
            keep_best: KeepBest::Mse20,
        }
    }
}

/// A training run (`configs/train/*.yaml`). Unknown keys are errors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Data.
    pub data: DataConfig,
    /// The network (default: GNS-10-128).
    #[serde(default)]
    pub model: GnsConfig,
    /// The optimiser.
    #[serde(default)]
    pub optimizer: OptimizerConfig,
    /// The schedule.
    #[serde(default)]
    pub schedule: ScheduleConfig,
    /// Seed of the weights, the batch order and the noise (default: `0`).
    #[serde(default)]
    pub seed: u64,
}

impl RunConfig {
    /// Reads a run configuration and applies `key=value` overrides (dotted keys, YAML
    /// values, as `sph --set`); errors name the file, the key and the value.
    ///
    /// # Errors
    /// When the file cannot be read, a key is unknown, a value has the wrong type or is
    /// out of range.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self, LearnError> {
        Ok(mrflow_io::load(path, overrides)?)
    }

    /// Parses a run configuration from YAML text; `source` names it in errors.
    ///
    /// # Errors
    /// When a key is unknown, a value has the wrong type or is out of range.
    pub fn from_yaml(text: &str, source: &Path, overrides: &[String]) -> Result<Self, LearnError> {
        Ok(mrflow_io::parse(text, source, Format::Yaml, overrides)?)
    }
}

impl Validate for RunConfig {
    fn validate(&self) -> Result<(), Invalid> {
        let d = &self.data;
        Invalid::check(
            d.input_frames >= 2,
            "data.input_frames",
            d.input_frames,
            "must be at least 2 (one velocity)",
        )?;
        Invalid::check(
            d.input_accelerations + 2 <= d.input_frames,
            "data.input_accelerations",
            d.input_accelerations,
            format!(
                "at most data.input_frames - 2 = {}: an acceleration needs two velocities of the history",
                d.input_frames.saturating_sub(2)
            ),
        )?;
        Invalid::check(
            d.batch_size >= 1,
            "data.batch_size",
            d.batch_size,
            "must be at least 1",
        )?;
        if let Some(n) = d.noise_std {
            Invalid::non_negative("data.noise_std", n)?;
        }
        if let Some(p) = &d.pushforward {
            p.validate().map_err(|e| e.within("data.pushforward"))?;
        }
        if let Some(j) = d.noise_position_jitter {
            Invalid::non_negative("data.noise_position_jitter", j)?;
        }
        if let Some([lo, hi]) = d.noise_levels {
            Invalid::check(
                lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi && hi <= 10.0,
                "data.noise_levels",
                format!("[{lo}, {hi}]"),
                "must be [lo, hi] with 0 <= lo <= hi <= 10",
            )?;
        }
        if let Some(b) = d.noise_position_correction {
            Invalid::check(
                (0.0..=1.0).contains(&b),
                "data.noise_position_correction",
                b,
                "must be between 0 and 1",
            )?;
        }
        if let Some(p) = d.loss_speed_power {
            Invalid::check(
                (0.0..=4.0).contains(&p),
                "data.loss_speed_power",
                p,
                "must be between 0 and 4",
            )?;
            Invalid::check(
                self.model.decoder == mrflow_layers::DecoderKind::Mean,
                "data.loss_speed_power",
                p,
                "weights the mean decoder's MSE; model.decoder.kind must be mean",
            )?;
        }
        if d.scale_by_speed {
            Invalid::check(
                self.model.decoder == mrflow_layers::DecoderKind::Mean,
                "data.scale_by_speed",
                true,
                "scales the mean decoder's acceleration; model.decoder.kind must be mean",
            )?;
        }
        if let Some(n) = d.noise_relative {
            Invalid::non_negative("data.noise_relative", n)?;
            Invalid::check(
                d.noise_std.is_none(),
                "data.noise_relative",
                n,
                "give either data.noise_std or data.noise_relative, not both",
            )?;
        }

        Invalid::check(
            d.edge_headroom.is_finite() && d.edge_headroom >= 1.0,
            "data.edge_headroom",
            d.edge_headroom,
            "must be at least 1",
        )?;
        if let DataSource::Mrflow { split, .. } = &d.source {
            let [train, valid] = *split;
            Invalid::check(
                train > 0.0 && valid >= 0.0 && train + valid <= 1.0,
                "data.source.split",
                format!("{split:?}"),
                "needs 0 < train, 0 <= valid, train + valid <= 1",
            )?;
        }
        let o = &self.optimizer;
        Invalid::positive("optimizer.lr", o.lr)?;
        Invalid::non_negative("optimizer.lr_final", o.lr_final)?;
        Invalid::check(
            o.decay_rate > 0.0 && o.decay_rate <= 1.0,
            "optimizer.decay_rate",
            o.decay_rate,
            "must be in (0, 1]",
        )?;
        Invalid::check(
            o.decay_steps >= 1,
            "optimizer.decay_steps",
            0,
            "must be at least 1",
        )?;
        if let Some(c) = o.grad_clip_norm {
            Invalid::positive("optimizer.grad_clip_norm", c)?;
        }
        let s = &self.schedule;
        for (key, v) in [
            ("schedule.steps", s.steps),
            ("schedule.checkpoint_every", s.checkpoint_every),
            ("schedule.log_every", s.log_every),
            ("schedule.validation_windows", s.validation_windows as u64),
        ] {
            Invalid::check(v >= 1, key, v, "must be at least 1")?;
        }
        Invalid::check(
            s.keep_best != KeepBest::FullLength
                || (s.validation_full_length && s.validate_every > 0),
            "schedule.keep_best",
            "full_length",
            "needs the full-length validation: schedule.validation_full_length: true and \
             schedule.validate_every above 0",
        )?;
        self.model.validate().map_err(|e| match e {
            mrflow_layers::LayersError::Config { key, value, reason } => {
                Invalid::new(key, value, reason).within("model")
            }
        })
    }
}

/// Loads the dataset a run configuration names.
///
/// # Errors
/// File errors (naming the file), or an `hdf5` source in a build without the feature.
pub fn load_dataset(source: &DataSource, input_frames: usize) -> Result<LearnDataset, LearnError> {
    match source {
        DataSource::Mrflow { path, .. } if mrflow_data::family::is_family(path) => {
            Ok(mrflow_data::family::read(path, input_frames + 1)?)
        }
        DataSource::Mrflow { path, split } => {
            Ok(mrflow_data::mrflow::read(path, *split, input_frames + 1)?)
        }
        DataSource::Lagrangebench { path } => read_lagrangebench(path),
    }
}

#[cfg(feature = "hdf5")]
fn read_lagrangebench(path: &Path) -> Result<LearnDataset, LearnError> {
    Ok(mrflow_data::lagrangebench::read(path)?)
}

#[cfg(not(feature = "hdf5"))]
fn read_lagrangebench(path: &Path) -> Result<LearnDataset, LearnError> {
    Err(LearnError::Request(format!(
        "{}: reading LagrangeBench HDF5 datasets needs the `hdf5` cargo feature \
         (apt-get install libhdf5-dev, then build with --features hdf5)",
        path.display()
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mrflow_data::{AxisStats, Normalisation};

    fn config(extra: &str) -> Result<RunConfig, LearnError> {
        let yaml = format!(
            "data:\n  source: {{format: mrflow, path: d}}\n{extra}\nmodel: {{}}\n\
             schedule: {{steps: 100}}\n"
        );
        RunConfig::from_yaml(&yaml, Path::new("c.yaml"), &[])
    }

    #[test]
    fn warm_up_ramps_the_decayed_rate_linearly() {
        let o = OptimizerConfig {
            lr: 1e-3,
            lr_final: 0.0,
            decay_rate: 0.5,
            decay_steps: 100,
            grad_clip_norm: None,
            warmup_steps: 10,
        };
        assert!((o.lr_at(0) - 1e-4).abs() < 1e-15);
        assert!((o.lr_at(4) - 0.5 * 1e-3 * 0.5f64.powf(0.04)).abs() < 1e-15);
        assert!((o.lr_at(10) - 1e-3 * 0.5f64.powf(0.1)).abs() < 1e-15);
        assert!((o.lr_at(200) - 0.25e-3).abs() < 1e-15);
        let none = OptimizerConfig {
            warmup_steps: 0,
            ..o
        };
        assert_eq!(none.lr_at(0), 1e-3);
    }

    #[test]
    fn relative_noise_scales_with_the_velocities_and_excludes_absolute_noise() {
        let stats = Normalisation {
            velocity: AxisStats {
                mean: vec![0.0, 0.0],
                std: vec![3.0, 4.0],
            },
            acceleration: AxisStats {
                mean: vec![0.0, 0.0],
                std: vec![1.0, 1.0],
            },
        };
        let c = config("  noise_relative: 0.1").unwrap();
        assert!((c.data.noise_std(&stats) - 0.1 * 12.5f64.sqrt()).abs() < 1e-12);
        let c = config("  noise_std: 2.0e-4").unwrap();
        assert_eq!(c.data.noise_std(&stats), 2e-4);
        let c = config("").unwrap();
        assert_eq!(c.data.noise_std(&stats), DEFAULT_NOISE_STD);
        let e = config("  noise_std: 2.0e-4\n  noise_relative: 0.1")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("data.noise_relative") && e.contains("not both"),
            "{e}"
        );
        let e = config("  noise_relative: -1").unwrap_err().to_string();
        assert!(e.contains("data.noise_relative"), "{e}");
    }

    #[test]
    fn position_correction_is_a_share_between_0_and_1() {
        assert_eq!(config("").unwrap().data.noise_position_correction, None);
        let c = config("  noise_position_correction: 0.25").unwrap();
        assert_eq!(c.data.noise_position_correction, Some(0.25));
        let e = config("  noise_position_jitter: -1e-3")
            .unwrap_err()
            .to_string();
        assert!(e.contains("data.noise_position_jitter"), "{e}");
        for bad in ["1.5", "-0.1", ".nan"] {
            let e = config(&format!("  noise_position_correction: {bad}"))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("data.noise_position_correction") && e.contains("between 0 and 1"),
                "{bad}: {e}"
            );
        }
    }

    #[test]
    fn keeping_the_best_full_length_validation_needs_that_validation() {
        let schedule = |extra: &str| {
            let yaml = format!(
                "data:\n  source: {{format: mrflow, path: d}}\nmodel: {{}}\n\
                 schedule: {{steps: 100{extra}}}\n"
            );
            RunConfig::from_yaml(&yaml, Path::new("c.yaml"), &[])
        };
        assert_eq!(schedule("").unwrap().schedule.keep_best, KeepBest::Mse20);
        let c = schedule(", keep_best: full_length, validation_full_length: true").unwrap();
        assert_eq!(c.schedule.keep_best, KeepBest::FullLength);
        for bad in [
            ", keep_best: full_length",
            ", keep_best: full_length, validation_full_length: true, validate_every: 0",
        ] {
            let e = schedule(bad).unwrap_err().to_string();
            assert!(
                e.contains("schedule.keep_best") && e.contains("validation_full_length"),
                "{bad}: {e}"
            );
        }
        let e = schedule(", keep_best: energy").unwrap_err().to_string();
        assert!(e.contains("keep_best"), "{e}");
        let written = serde_yaml_ng::to_string(&schedule("").unwrap().schedule).expect("yaml");
        assert!(!written.contains("keep_best"), "{written}");
    }

    #[test]
    fn noise_levels_are_an_ordered_pair_of_factors() {
        assert_eq!(config("").unwrap().data.noise_levels, None);
        let c = config("  noise_levels: [0, 1.732]").unwrap();
        assert_eq!(c.data.noise_levels, Some([0.0, 1.732]));
        for bad in ["[1, 0.5]", "[-0.1, 1]", "[0, 11]", "[0, .nan]"] {
            let e = config(&format!("  noise_levels: {bad}"))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("data.noise_levels") && e.contains("0 <= lo <= hi <= 10"),
                "{bad}: {e}"
            );
        }
        let e = config("  noise_levels: [0.5]").unwrap_err().to_string();
        assert!(e.contains("noise_levels"), "{e}");
        let written = serde_yaml_ng::to_string(&config("").unwrap().data).expect("yaml");
        assert!(!written.contains("noise_levels"), "{written}");
    }

    #[test]
    fn noise_following_speed_is_off_by_default_and_a_boolean() {
        assert!(!config("").unwrap().data.noise_follows_speed);
        assert!(
            config("  noise_follows_speed: true")
                .unwrap()
                .data
                .noise_follows_speed
        );
        let e = config("  noise_follows_speed: 0.5")
            .unwrap_err()
            .to_string();
        assert!(e.contains("noise_follows_speed"), "{e}");
        // off, it is left out of the written config, so older runs resume unchanged
        let written = serde_yaml_ng::to_string(&config("").unwrap().data).expect("yaml");
        assert!(!written.contains("noise_follows_speed"), "{written}");
    }

    #[test]
    fn loss_speed_power_is_bounded_and_for_the_mean_decoder() {
        assert_eq!(config("").unwrap().data.loss_speed_power, None);
        let c = config("  loss_speed_power: 2").unwrap();
        assert_eq!(c.data.loss_speed_power, Some(2.0));
        for bad in ["-1", "4.5", ".nan"] {
            let e = config(&format!("  loss_speed_power: {bad}"))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("data.loss_speed_power") && e.contains("between 0 and 4"),
                "{bad}: {e}"
            );
        }
        let e = with_the_gaussian_decoder("  loss_speed_power: 2");
        assert!(
            e.contains("data.loss_speed_power") && e.contains("mean"),
            "{e}"
        );
        let written = serde_yaml_ng::to_string(&config("").unwrap().data).expect("yaml");
        assert!(!written.contains("loss_speed_power"), "{written}");
    }

    /// The error of a config with `data_line` under `data:` and the Gaussian decoder.
    fn with_the_gaussian_decoder(data_line: &str) -> String {
        let yaml = format!(
            "data:\n  source: {{format: mrflow, path: d}}\n{data_line}\n\
             model: {{decoder: {{kind: gaussian}}}}\nschedule: {{steps: 100}}\n"
        );
        RunConfig::from_yaml(&yaml, Path::new("c.yaml"), &[])
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn speed_scaling_is_off_by_default_and_for_the_mean_decoder() {
        assert!(!config("").unwrap().data.scale_by_speed);
        assert!(
            config("  scale_by_speed: true")
                .unwrap()
                .data
                .scale_by_speed
        );
        let e = with_the_gaussian_decoder("  scale_by_speed: true");
        assert!(
            e.contains("data.scale_by_speed") && e.contains("mean"),
            "{e}"
        );
        let written = serde_yaml_ng::to_string(&config("").unwrap().data).expect("yaml");
        assert!(!written.contains("scale_by_speed"), "{written}");
    }

    #[test]
    fn input_accelerations_are_bounded_by_the_velocity_history() {
        assert_eq!(config("").unwrap().data.input_accelerations, 0);
        assert_eq!(
            config("  input_accelerations: 4")
                .unwrap()
                .data
                .input_accelerations,
            4
        );
        let e = config("  input_accelerations: 5").unwrap_err().to_string();
        assert!(
            e.contains("data.input_accelerations") && e.contains("5") && e.contains("= 4"),
            "{e}"
        );
        let e = config("  input_frames: 3\n  input_accelerations: 2")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("data.input_accelerations") && e.contains("= 1"),
            "{e}"
        );
    }
}
