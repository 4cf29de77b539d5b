//! Dataset families (`configs/families/*.yaml`): many trajectories of one scene, each with
//! its own seed and, where the family says so, its own parameter values drawn from stated
//! ranges, split by trajectory into train/valid/test, written in mrflow's layout and in
//! LagrangeBench's ([`mrflow_data::family`] describes the directory).
//!
//! Every member is one run of [`crate::simulate::run_scene`], so it flushes atomically and resumes on its
//! own; the family resumes by skipping complete members and resuming the partial ones.
//! Members are run by `jobs` worker threads (the force loops inside share rayon's pool).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use burn::tensor::Device;
use mrflow_data::SplitName;
use mrflow_data::family::{FAMILY, FORMAT, FamilyIndex, Member, is_complete};
use mrflow_io::{Invalid, Validate};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tracing::info;

use crate::simulate::{Outcome, RunOptions, run_scene, styled_bar};
use mrflow_sph::Scene;

/// A family configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FamilyConfig {
    /// The scene file, relative to the family file.
    pub scene: PathBuf,
    /// Scene overrides (`key=value`) applied to every member, before its own.
    #[serde(default)]
    pub set: Vec<String>,
    /// Members per split.
    pub trajectories: SplitCounts,
    /// Member `k` (counting train, then valid, then test) runs with scene seed
    /// `seed + k` (default `0`: seeds 0..n, as LagrangeBench's `dataset_tgv.sh`).
    #[serde(default)]
    pub seed: u64,
    /// Scene keys drawn per member (default: none).
    #[serde(default)]
    pub vary: Vec<Vary>,
}

/// Members per split.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitCounts {
    /// Training trajectories.
    pub train: usize,
    /// Validation trajectories.
    pub valid: usize,
    /// Test trajectories.
    pub test: usize,
}

/// A scene key whose value each member draws.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Vary {
    /// The dotted scene key (`body_force.magnitude`).
    pub key: String,
    /// `[lo, hi]`: drawn uniformly, or log-uniformly with `log`.
    pub range: [f64; 2],
    /// Draw `ln(value)` uniformly (default `false`).
    #[serde(default)]
    pub log: bool,
}

impl Validate for FamilyConfig {
    fn validate(&self) -> Result<(), Invalid> {
        let t = &self.trajectories;
        Invalid::check(
            t.train >= 1,
            "trajectories.train",
            t.train,
            "needs at least one training trajectory",
        )?;
        for (k, v) in self.vary.iter().enumerate() {
            let key = |f: &str| format!("vary[{k}].{f}");
            Invalid::check(
                !v.key.is_empty(),
                key("key"),
                "\"\"",
                "must name a scene key",
            )?;
            let [lo, hi] = v.range;
            Invalid::check(
                lo.is_finite() && hi.is_finite() && lo <= hi,
                key("range"),
                format!("{:?}", v.range),
                "needs finite lo <= hi",
            )?;
            Invalid::check(
                !v.log || lo > 0.0,
                key("range"),
                format!("{:?}", v.range),
                "a log-uniform range needs lo > 0",
            )?;
        }
        Ok(())
    }
}

impl FamilyConfig {
    /// Reads a family file with overrides of its own keys.
    ///
    /// # Errors
    /// Naming the file, the key and the value.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self> {
        Ok(mrflow_io::load(path, overrides)?)
    }

    /// The members: seeds `seed + k` and the drawn values, member `k` drawing from
    /// ChaCha8 stream `k` of `seed` (so a member's values do not depend on the counts).
    pub fn members(&self) -> Vec<Member> {
        let t = &self.trajectories;
        let splits = [
            (SplitName::Train, t.train),
            (SplitName::Valid, t.valid),
            (SplitName::Test, t.test),
        ];
        let mut members = Vec::new();
        for (split, count) in splits {
            for index in 0..count {
                let k = members.len() as u64;
                let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
                rng.set_stream(k);
                let seed = self.seed + k;
                let mut overrides = self.set.clone();
                overrides.push(format!("seed={seed}"));
                for v in &self.vary {
                    let [lo, hi] = v.range;
                    let u: f64 = rng.random();
                    let value = if v.log {
                        (lo.ln() + u * (hi.ln() - lo.ln())).exp()
                    } else {
                        lo + u * (hi - lo)
                    };
                    overrides.push(format!("{}={value:?}", v.key));
                }
                members.push(Member {
                    split,
                    index,
                    seed,
                    overrides,
                });
            }
        }
        members
    }
}

/// Options of [`run_family`].
pub struct FamilyOptions<'a> {
    /// The family directory.
    pub out: &'a Path,
    /// Continue an interrupted family in `out`.
    pub resume: bool,
    /// Device of the solvers.
    pub device: &'a Device,
    /// Set to stop every member cleanly (Ctrl-C).
    pub interrupt: Arc<AtomicBool>,
    /// Show a progress bar over the members.
    pub progress: bool,
    /// Members run at once.
    pub jobs: usize,
}

/// Summary of a family run.
#[derive(Clone, Debug, Serialize)]
pub struct FamilySummary {
    /// Complete, or interrupted (resume with `--resume`).
    pub outcome: Outcome,
    /// Members in the family.
    pub members: usize,
    /// Members that were already complete when this invocation started.
    pub skipped: usize,
    /// Members run (to completion) by this invocation.
    pub ran: usize,
    /// Wall time of this invocation.
    pub wall_s: f64,
    /// Wall time per member run by this invocation (relaxation included), median and
    /// range.
    pub member_wall_s: Option<[f64; 3]>,
    /// Members run at once.
    pub jobs: usize,
    /// Whether the LagrangeBench layout was written.
    pub lagrangebench: bool,
    /// For a Taylor-Green scene: the kinetic energy against the analytic decay, over the
    /// complete members.
    pub kinetic_energy: Option<EnergyReport>,
    /// For a reverse Poiseuille flow from rest: the velocity profile against the analytic
    /// start-up series, over the complete members.
    pub velocity_profile: Option<ProfileReport>,
    /// The family directory.
    pub dir: PathBuf,
}

/// The members' mean kinetic energy per unit mass against the analytic Taylor-Green
/// decay `0.25 U^2 exp(-16 pi^2 nu t)`.
#[derive(Clone, Debug, Serialize)]
pub struct EnergyReport {
    /// Members measured (the complete ones).
    pub members: usize,
    /// `(E - E_exact) / E_exact` at t = 1, 2 (those before t_end) and t_end (the frame
    /// nearest each), over the members.
    pub relative_error: Vec<EnergyAt>,
}

/// The members' binned `u_x(y)` profile against the analytic start-up series of the
/// reverse Poiseuille flow from rest (each member with its own force magnitude), as the
/// relative L2 error over [`crate::validate::PROFILE_BINS`] slabs
/// ([`crate::validate::rpf_profile`], the measure of `validate`).
#[derive(Clone, Debug, Serialize)]
pub struct ProfileReport {
    /// Members measured (the complete ones).
    pub members: usize,
    /// The relative L2 error at t = 1, 2 (those before t_end) and t_end (the frame nearest
    /// each), over the members.
    pub relative_l2: Vec<EnergyAt>,
}

/// A relative error (of the kinetic energy, or of the velocity profile) at one time, over
/// the members.
#[derive(Clone, Debug, Serialize)]
pub struct EnergyAt {
    /// Time of the frame.
    pub time: f64,
    /// Mean, standard deviation and range over the members.
    pub spread: mrflow_learn::evaluate::Spread,
}

/// [`EnergyReport`] of the complete members of a Taylor-Green family (`None` for other
/// scenes or before any member is complete).
///
/// # Errors
/// When a complete member's trajectory cannot be read.
pub fn energy_report(
    out: &Path,
    members: &[Member],
    scene: &Scene,
) -> Result<Option<EnergyReport>> {
    let Some(mrflow_sph::scene::InitialVelocity::TaylorGreen { amplitude }) =
        scene.initial_velocity
    else {
        return Ok(None);
    };
    let nu = scene.kinematic_viscosity();
    let measured = errors_at_report_times(out, members, scene, |_, traj, f| {
        let (_, n, dim) = traj.shape;
        let total: f64 = traj.mass.iter().sum();
        let v = &traj.velocities[f * n * dim..(f + 1) * n * dim];
        let e: f64 = v
            .chunks_exact(dim)
            .zip(&traj.mass)
            .map(|(v, m)| 0.5 * m * v.iter().map(|x| x * x).sum::<f64>())
            .sum::<f64>()
            / total;
        let exact = mrflow_sph::analytic::taylor_green_kinetic_energy(traj.times[f], amplitude, nu);
        Ok(e / exact - 1.0)
    })?;
    Ok(measured.map(|(members, relative_error)| EnergyReport {
        members,
        relative_error,
    }))
}

/// `error(k, trajectory, frame)` of every complete member `k` at the frame nearest each of
/// the family's report times ([`report_times`] of `scene`), over the members: their count
/// and the spread at each time (`None` before any member is complete).
fn errors_at_report_times(
    out: &Path,
    members: &[Member],
    scene: &Scene,
    mut error: impl FnMut(usize, &mrflow_data::trajectory::Trajectory, usize) -> Result<f64>,
) -> Result<Option<(usize, Vec<EnergyAt>)>> {
    let times = report_times(scene);
    let mut errors: Vec<Vec<f64>> = vec![Vec::new(); times.len()];
    let mut at = vec![f64::NAN; times.len()];
    let mut measured = 0;
    for (k, m) in members.iter().enumerate() {
        if !is_complete(&m.dir(out)) {
            continue;
        }
        let path = m.dir(out).join(mrflow_data::trajectory::TRAJECTORY);
        let traj = mrflow_data::read_trajectory(&path)?;
        for (i, &t) in times.iter().enumerate() {
            let Some(f) = nearest_frame(&traj.times, t) else {
                continue;
            };
            errors[i].push(error(k, &traj, f).with_context(|| format!("{}", path.display()))?);
            at[i] = traj.times[f];
        }
        measured += 1;
    }
    if measured == 0 {
        return Ok(None);
    }
    let spreads = errors
        .into_iter()
        .zip(at)
        .map(|(e, time)| EnergyAt {
            time,
            spread: mrflow_learn::evaluate::Spread::of(e),
        })
        .collect();
    Ok(Some((measured, spreads)))
}

/// The times the family reports: t = 1 and 2 where they come before `t_end`, and `t_end`.
fn report_times(scene: &Scene) -> Vec<f64> {
    let mut times: Vec<f64> = [1.0, 2.0]
        .into_iter()
        .filter(|&t| t < scene.t_end)
        .collect();
    times.push(scene.t_end);
    times
}

/// The frame whose time is nearest `t` (`None` without frames).
fn nearest_frame(times: &[f64], t: f64) -> Option<usize> {
    (0..times.len()).min_by(|&a, &b| (times[a] - t).abs().total_cmp(&(times[b] - t).abs()))
}

/// [`ProfileReport`] of the complete members of a family of reverse Poiseuille flows from
/// rest in 2D (`None` for other scenes or before any member is complete); `scenes[k]` is
/// member `k`'s scene, with its own force magnitude.
///
/// # Errors
/// When a complete member's trajectory cannot be read.
pub fn profile_report(
    out: &Path,
    members: &[Member],
    scenes: &[Scene],
) -> Result<Option<ProfileReport>> {
    let rpf_from_rest = |s: &Scene| {
        matches!(
            s.body_force,
            Some(mrflow_graphs::BodyForce::ReversePoiseuille { .. })
        ) && s.initial_velocity.is_none()
            && s.dim() == 2
    };
    if scenes.is_empty() || !scenes.iter().all(rpf_from_rest) {
        return Ok(None);
    }
    if scenes.len() != members.len() {
        bail!(
            "profile report: {} scenes for {} members",
            scenes.len(),
            members.len()
        );
    }
    let measured = errors_at_report_times(out, members, &scenes[0], |k, traj, f| {
        let profile = crate::validate::rpf_profile(
            &crate::pictures::frame_particles(traj, f),
            &scenes[k],
            traj.times[f],
            crate::validate::PROFILE_BINS,
        )?;
        Ok(profile.rel_l2)
    })?;
    Ok(measured.map(|(members, relative_l2)| ProfileReport {
        members,
        relative_l2,
    }))
}

/// Loads every member's scene (so a bad override or drawn value fails before any work).
fn scenes(config_path: &Path, config: &FamilyConfig, members: &[Member]) -> Result<Vec<Scene>> {
    let base = config_path.parent().unwrap_or(Path::new("."));
    let scene_path = base.join(&config.scene);
    members
        .iter()
        .map(|m| {
            Scene::load(&scene_path, &m.overrides).with_context(|| {
                format!(
                    "family {}: member {} {} (overrides {:?})",
                    config_path.display(),
                    m.split.as_str(),
                    m.index,
                    m.overrides
                )
            })
        })
        .collect()
}

/// The members of `config` and their scenes (loaded first, so that a bad one fails before
/// anything is written), with the family directory `out` created or checked against them.
fn open(
    config_path: &Path,
    config: &FamilyConfig,
    out: &Path,
    resume: bool,
) -> Result<(Vec<Member>, Vec<Scene>)> {
    let members = config.members();
    let scenes = scenes(config_path, config, &members)?;
    let index = FamilyIndex {
        format: FORMAT.into(),
        config: serde_json::to_value(config)?,
        members,
    };
    open_index(out, resume, &index)?;
    Ok((index.members, scenes))
}

/// Creates or checks the family directory and its index.
fn open_index(out: &Path, resume: bool, index: &FamilyIndex) -> Result<()> {
    let path = out.join(FAMILY);
    if path.exists() {
        if !resume {
            bail!(
                "{} exists; continue it with --resume or write to another --out",
                path.display()
            );
        }
        let old = FamilyIndex::read(out)?;
        if old != *index {
            bail!(
                "{} was made by another family configuration (or other overrides); resuming \
                 needs the same",
                path.display()
            );
        }
        return Ok(());
    }
    if resume {
        bail!("--resume: {} has no {FAMILY} to continue", out.display());
    }
    if out.exists() && std::fs::read_dir(out)?.next().is_some() {
        bail!(
            "{} exists and is not a family directory; write to an empty or new --out",
            out.display()
        );
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    index.write(out)?;
    Ok(())
}

/// Runs one member into its directory: resumed when it has a flushed checkpoint, started
/// afresh otherwise (a directory without metadata holds nothing of value).
fn run_member(scene: &Scene, dir: &Path, opts: &FamilyOptions) -> Result<Outcome> {
    let started = Instant::now();
    let resume = dir.join(mrflow_data::trajectory::METADATA).is_file()
        && dir.join(mrflow_data::trajectory::CHECKPOINT).is_file();
    if !resume && dir.exists() {
        std::fs::remove_dir_all(dir).with_context(|| format!("clearing {}", dir.display()))?;
    }
    let run = RunOptions {
        resume,
        interrupt: opts.interrupt.clone(),
        flush_interval: Duration::from_secs(120),
        ..RunOptions::new(dir, opts.device)
    };
    let outcome = run_scene(scene, &run)?.outcome;
    if outcome == Outcome::Complete {
        let timing = MemberTiming {
            wall_s: started.elapsed().as_secs_f64(),
            resumed: resume,
        };
        mrflow_io::write_atomic_bytes(&dir.join(TIMING), &serde_json::to_vec(&timing)?)?;
    }
    Ok(outcome)
}

/// A member's `timing.json`: the wall time of the invocation that completed it
/// (relaxation included; only the last part of a resumed member).
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct MemberTiming {
    /// Seconds.
    pub wall_s: f64,
    /// Whether that invocation resumed the member.
    pub resumed: bool,
}

/// Name of a member's timing file.
pub const TIMING: &str = "timing.json";

/// What is in a family directory so far: complete members per split, the wall time of
/// the members that ran in one piece, and (Taylor-Green) the kinetic-energy report.
#[derive(Clone, Debug, Serialize)]
pub struct FamilyReport {
    /// Members in the family.
    pub members: usize,
    /// Complete members of train, valid and test.
    pub complete: [usize; 3],
    /// Wall seconds per member, over the complete members that ran in one invocation.
    pub member_wall_s: Option<mrflow_learn::evaluate::Spread>,
    /// Those members' count.
    pub timed: usize,
    /// See [`EnergyReport`].
    pub kinetic_energy: Option<EnergyReport>,
    /// See [`ProfileReport`].
    pub velocity_profile: Option<ProfileReport>,
    /// The family directory.
    pub dir: PathBuf,
}

/// [`FamilyReport`] of the family in `out` made by `config` (read only; nothing runs).
///
/// # Errors
/// When `out` holds another family, a member's scene does not load or a trajectory
/// cannot be read.
pub fn report(config_path: &Path, config: &FamilyConfig, out: &Path) -> Result<FamilyReport> {
    let (members, scenes) = open(config_path, config, out, true)?;
    let mut complete = [0usize; 3];
    let mut walls = Vec::new();
    for m in &members {
        let dir = m.dir(out);
        if !is_complete(&dir) {
            continue;
        }
        complete[m.split as usize] += 1;
        if let Ok(bytes) = std::fs::read(dir.join(TIMING))
            && let Ok(t) = serde_json::from_slice::<MemberTiming>(&bytes)
            && !t.resumed
        {
            walls.push(t.wall_s);
        }
    }
    Ok(FamilyReport {
        members: members.len(),
        complete,
        timed: walls.len(),
        member_wall_s: (!walls.is_empty()).then(|| mrflow_learn::evaluate::Spread::of(walls)),
        kinetic_energy: energy_report(out, &members, &scenes[0])?,
        velocity_profile: profile_report(out, &members, &scenes)?,
        dir: out.to_path_buf(),
    })
}

/// Runs (or resumes) a family into `opts.out`, then writes its LagrangeBench layout.
///
/// # Errors
/// A bad configuration or member scene (before any work), a directory that belongs to
/// something else, a failed member (the others stop at their next step, flushed and
/// resumable), or a file that cannot be written.
pub fn run_family(
    config_path: &Path,
    config: &FamilyConfig,
    opts: &FamilyOptions,
) -> Result<FamilySummary> {
    let started = Instant::now();
    let (members, scenes) = open(config_path, config, opts.out, opts.resume)?;
    let todo: Vec<usize> = (0..members.len())
        .filter(|&k| !is_complete(&members[k].dir(opts.out)))
        .collect();
    let skipped = members.len() - todo.len();
    info!(
        members = members.len(),
        complete = skipped,
        jobs = opts.jobs,
        "family"
    );
    let bar = styled_bar(opts.progress, members.len() as u64, "trajectories");
    bar.set_position(skipped as u64);
    let walls = run_members(&members, &scenes, &todo, opts, &bar)?;
    bar.finish_and_clear();
    let mut walls = walls;
    let complete = members.iter().all(|m| is_complete(&m.dir(opts.out)));
    let lagrangebench = complete && write_lagrangebench(opts.out)?;
    walls.sort_by(f64::total_cmp);
    let kinetic_energy = energy_report(opts.out, &members, &scenes[0])?;
    let velocity_profile = profile_report(opts.out, &members, &scenes)?;
    Ok(FamilySummary {
        outcome: if complete {
            Outcome::Complete
        } else {
            Outcome::Interrupted
        },
        members: members.len(),
        skipped,
        ran: walls.len(),
        wall_s: started.elapsed().as_secs_f64(),
        member_wall_s: (!walls.is_empty())
            .then(|| [walls[walls.len() / 2], walls[0], walls[walls.len() - 1]]),
        jobs: opts.jobs,
        lagrangebench,
        kinetic_energy,
        velocity_profile,
        dir: opts.out.to_path_buf(),
    })
}

/// Runs the members `todo` on `opts.jobs` threads, each taking the next member until none
/// is left, the interrupt flag is set or a member fails (which sets the flag, so the
/// others stop at their next step, flushed). Returns the wall time of each member run to
/// completion.
fn run_members(
    members: &[Member],
    scenes: &[Scene],
    todo: &[usize],
    opts: &FamilyOptions,
    bar: &indicatif::ProgressBar,
) -> Result<Vec<f64>> {
    let next = AtomicUsize::new(0);
    let walls = Mutex::new(Vec::new());
    let failure = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..opts.jobs.max(1) {
            s.spawn(|| {
                while !opts.interrupt.load(Ordering::SeqCst) {
                    let Some(&k) = todo.get(next.fetch_add(1, Ordering::SeqCst)) else {
                        break;
                    };
                    let m = &members[k];
                    let t0 = Instant::now();
                    match run_member(&scenes[k], &m.dir(opts.out), opts) {
                        Ok(Outcome::Complete) => {
                            walls.lock().unwrap().push(t0.elapsed().as_secs_f64());
                            bar.inc(1);
                        }
                        Ok(Outcome::Interrupted) => break,
                        Err(e) => {
                            let e = e.context(format!(
                                "member {} {} of {}",
                                m.split.as_str(),
                                m.index,
                                opts.out.display()
                            ));
                            failure.lock().unwrap().get_or_insert(e);
                            opts.interrupt.store(true, Ordering::SeqCst);
                            break;
                        }
                    }
                }
            });
        }
    });
    if let Some(e) = failure.into_inner().unwrap() {
        return Err(e);
    }
    Ok(walls.into_inner().unwrap())
}

/// Writes the family's LagrangeBench layout (metadata with the training split's
/// normalisation statistics, one h5 file per split); `false` without the `hdf5` feature.
fn write_lagrangebench(out: &Path) -> Result<bool> {
    #[cfg(feature = "hdf5")]
    {
        let mut ds = mrflow_data::family::read(out, 1)?;
        ds.meta.stats = Some(mrflow_data::window::statistics(&ds.meta, &ds.train)?);
        mrflow_data::lagrangebench::write(out, &ds)?;
        info!(dir = %out.display(), "wrote the LagrangeBench layout");
        Ok(true)
    }
    #[cfg(not(feature = "hdf5"))]
    {
        tracing::warn!(
            "built without the `hdf5` feature: {} has the mrflow layout only",
            out.display()
        );
        Ok(false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(vary: Vec<Vary>) -> FamilyConfig {
        FamilyConfig {
            scene: "s.yaml".into(),
            set: vec!["t_end=1".into()],
            trajectories: SplitCounts {
                train: 3,
                valid: 1,
                test: 2,
            },
            seed: 10,
            vary,
        }
    }

    #[test]
    fn members_have_consecutive_seeds_and_reproducible_draws_in_range() {
        let vary = vec![
            Vary {
                key: "body_force.magnitude".into(),
                range: [0.5, 2.0],
                log: false,
            },
            Vary {
                key: "fluid.viscosity".into(),
                range: [0.01, 1.0],
                log: true,
            },
        ];
        let c = config(vary);
        let m = c.members();
        assert_eq!(m.len(), 6);
        let splits: Vec<_> = m.iter().map(|m| (m.split, m.index)).collect();
        assert_eq!(splits[2], (SplitName::Train, 2));
        assert_eq!(splits[3], (SplitName::Valid, 0));
        assert_eq!(splits[5], (SplitName::Test, 1));
        assert_eq!(
            m.iter().map(|m| m.seed).collect::<Vec<_>>(),
            [10, 11, 12, 13, 14, 15]
        );
        assert_eq!(m, c.members(), "deterministic");
        let value = |m: &Member, key: &str| -> f64 {
            let o = m.overrides.iter().find(|o| o.starts_with(key)).unwrap();
            o[key.len() + 1..].parse().unwrap()
        };
        for mm in &m {
            assert_eq!(mm.overrides[0], "t_end=1");
            assert_eq!(mm.overrides[1], format!("seed={}", mm.seed));
            let f = value(mm, "body_force.magnitude");
            let nu = value(mm, "fluid.viscosity");
            assert!((0.5..=2.0).contains(&f) && (0.01..=1.0).contains(&nu));
        }
        assert_ne!(
            value(&m[0], "fluid.viscosity"),
            value(&m[1], "fluid.viscosity")
        );
        // a member's draw depends on its position, not on the other splits' counts
        let mut more = c.clone();
        more.trajectories.test = 5;
        assert_eq!(more.members()[..6], m[..]);
    }

    #[test]
    fn impossible_configs_name_the_key() {
        let bad = |c: FamilyConfig| c.validate().unwrap_err().key;
        let mut c = config(vec![]);
        c.trajectories.train = 0;
        assert_eq!(bad(c), "trajectories.train");
        let v = |range, log| Vary {
            key: "x".into(),
            range,
            log,
        };
        assert_eq!(bad(config(vec![v([2.0, 1.0], false)])), "vary[0].range");
        assert_eq!(bad(config(vec![v([0.0, 1.0], true)])), "vary[0].range");
        assert_eq!(
            bad(config(vec![v([f64::NAN, 1.0], false)])),
            "vary[0].range"
        );
    }
}
