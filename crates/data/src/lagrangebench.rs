//! The public LagrangeBench dataset layout, read into a [`LearnDataset`] and written back.
//!
//! A LagrangeBench dataset is a directory holding
//! - `metadata.json`: `dim`, `dx` (initial particle spacing), `dt` (the *solver* step),
//!   `write_every` (a frame every that many solver steps; absent in some files, then 1),
//!   `bounds` (`[[lo, hi], ...]`), `periodic_boundary_conditions` (three entries even in
//!   2D: only the first `dim` count), `default_connectivity_radius`, `num_particles_max`,
//!   `sequence_length_{train,test}`, `num_trajs_{train,test}`, the normalisation statistics
//!   `vel_mean`, `vel_std`, `acc_mean`, `acc_std` (per axis, in frame units), `case`
//!   (`"RPF"`, `"TGV"`, `"LDC"`, `"DAM"`, ...), `g_ext_magnitude`, and solver-specific keys
//!   that are ignored here;
//! - `train.h5`, `valid.h5`, `test.h5`: one group per trajectory, named `00000`, `00001`,
//!   ..., each with the datasets `position` (float32 `[T, N, dim]`, usually
//!   gzip-compressed) and `particle_type` (`[N]`, any integer type: int64 and int32 both
//!   occur in published files).
//!
//! Mapping onto [`DatasetMeta`]:
//! - `dt` is the time between *frames*: `dt * write_every`;
//! - `bounds`, `periodic` are the first `dim` entries of `bounds` and
//!   `periodic_boundary_conditions`; `connectivity_radius` is `default_connectivity_radius`;
//! - `external_force` is
//!   [`BodyForce::ReversePoiseuille`](mrflow_graphs::BodyForce::ReversePoiseuille) with
//!   magnitude `g_ext_magnitude` when `case == "RPF"` (LagrangeBench keeps that force in a
//!   separate `force.py`: `f_x = +g` where `y <= 1`, the box's mid-height, and `-g` above,
//!   the convention of [`mrflow_graphs::BodyForce`]), `None` for every other case. `force.py` itself is not read: recent LagrangeBench releases also
//!   ship one for the dam break (gravity), which therefore reads as `None` here. A key
//!   `mrflow_external_force` (written by [`write`] for forces LagrangeBench has no `case`
//!   for) takes precedence;
//! - `bodies` are `mrflow_bodies` (written by [`write`] for scenes with solid bodies inside
//!   the fluid, [`SolidBody`](mrflow_graphs::SolidBody)s; LagrangeBench's own files describe walls by their particles
//!   only), none when absent;
//! - `stats` come from `vel_mean`/`vel_std`/`acc_mean`/`acc_std` when all four are present.
//!
//! Groups are read in sorted name order (h5py's order, which LagrangeBench uses).
//! `sequence_length_*` and `num_trajs_*` are not checked: published files disagree on
//! whether the sequence length counts frames or steps.
//!
//! [`write`] produces what LagrangeBench's `H5Dataset` loads: `dt` is the frame time with
//! `write_every = 1`; `periodic_boundary_conditions` is padded to three entries with the
//! last axis' value; `sequence_length_{train,test}` is the number of steps (frames - 1) of
//! the split's first trajectory, as LagrangeBench's dataset tool wrote it for the RPF data
//! (its loader ignores the key and takes the length from the array); `position` is
//! gzip-compressed float32 chunked by whole frames, `particle_type` int32. For an external
//! force it also writes `force.py` with the `force_fn` LagrangeBench imports (and removes a
//! stale one when the dataset has no force). Every file is written to a temporary sibling
//! and renamed into place.
//!
//! `metadata.json` is read into
//! [`LagrangeBenchMeta`](crate::lagrangebench::LagrangeBenchMeta) (serde, then
//! [`Validate`](mrflow_io::Validate)): errors name the file, the key and the value. Numbers are parsed correctly rounded (`serde_json`
//! with its `float_roundtrip` feature; its default parser can be one ulp off), which keeps
//! `read(write(read(x))) == read(x)` exact.

use std::fs;
use std::path::{Path, PathBuf};

use hdf5_metno as hdf5;
use hdf5_metno::types::TypeDescriptor;
use mrflow_graphs::{BodyForce, PeriodicBox, SolidBody, validate_bodies};
use mrflow_io::{Format, Invalid, Validate};
use ndarray::{ArrayView1, ArrayView3};
use serde::{Deserialize, Deserializer};
use serde_json::{Map, Value, json};

use crate::dataset::{
    AxisStats, DatasetMeta, LearnDataset, Normalisation, Sequence, Split, SplitName,
};
use crate::error::DataError;

/// Name of the metadata file.
pub const METADATA: &str = "metadata.json";

/// Name of the external force module LagrangeBench imports, if present.
pub const FORCE_PY: &str = "force.py";

/// Key under which [`write()`] stores a force LagrangeBench has no `case` for.
pub const MRFLOW_FORCE_KEY: &str = "mrflow_external_force";

/// Key under which [`write()`] stores the solid bodies of a scene.
pub const MRFLOW_BODIES_KEY: &str = "mrflow_bodies";

/// The three splits in file order.
const SPLITS: [SplitName; 3] = [SplitName::Train, SplitName::Valid, SplitName::Test];

/// Values per compressed chunk of `position` (whole frames, at least one): 1 MiB of f32.
const CHUNK_VALUES: usize = 1 << 18;

/// Gzip level of `position` (h5py's default).
const DEFLATE_LEVEL: u8 = 4;

/// The keys of LagrangeBench's `metadata.json` that mrflow reads (the solver settings it
/// also holds are ignored).
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct LagrangeBenchMeta {
    /// Spatial dimension.
    #[serde(deserialize_with = "integral")]
    pub dim: usize,
    /// Initial particle spacing.
    pub dx: f64,
    /// The solver's time step.
    pub dt: f64,
    /// A frame every this many solver steps (absent in some files: 1).
    #[serde(default = "one", deserialize_with = "integral")]
    pub write_every: usize,
    /// `[lo, hi]` per axis (at least `dim` entries).
    pub bounds: Vec<[f64; 2]>,
    /// Periodic axes (three entries even in 2D: only the first `dim` count).
    pub periodic_boundary_conditions: Vec<bool>,
    /// The connectivity radius of the graph.
    pub default_connectivity_radius: f64,
    /// The case (`RPF`, `TGV`, `LDC`, `DAM`, ...).
    #[serde(default)]
    pub case: Option<String>,
    /// The external force's magnitude (needed for `RPF`).
    #[serde(default)]
    pub g_ext_magnitude: Option<f64>,
    /// Velocity mean per axis (frame units).
    #[serde(default)]
    pub vel_mean: Option<Vec<f64>>,
    /// Velocity standard deviation per axis.
    #[serde(default)]
    pub vel_std: Option<Vec<f64>>,
    /// Acceleration mean per axis.
    #[serde(default)]
    pub acc_mean: Option<Vec<f64>>,
    /// Acceleration standard deviation per axis.
    #[serde(default)]
    pub acc_std: Option<Vec<f64>>,
    /// A force LagrangeBench has no `case` for, written by mrflow (takes precedence).
    #[serde(default, rename = "mrflow_external_force")]
    pub mrflow_external_force: Option<BodyForce>,
    /// The solid bodies inside the fluid, written by mrflow for scenes that have them
    /// (LagrangeBench's files describe walls by their particles only).
    #[serde(default, rename = "mrflow_bodies")]
    pub mrflow_bodies: Vec<SolidBody>,
}

fn one() -> usize {
    1
}

/// A non-negative integer, also written as an integral float (`2.0`).
fn integral<'de, D: Deserializer<'de>>(d: D) -> Result<usize, D::Error> {
    let v = f64::deserialize(d)?;
    if v >= 0.0 && v.fract() == 0.0 && v < u32::MAX as f64 {
        Ok(v as usize)
    } else {
        Err(serde::de::Error::custom(format!(
            "{v} is not a non-negative integer"
        )))
    }
}

impl LagrangeBenchMeta {
    /// The four statistics, when all are present.
    fn stats(&self) -> Option<Normalisation> {
        let (Some(vm), Some(vs), Some(am), Some(as_)) =
            (&self.vel_mean, &self.vel_std, &self.acc_mean, &self.acc_std)
        else {
            return None;
        };
        Some(Normalisation {
            velocity: AxisStats {
                mean: vm.clone(),
                std: vs.clone(),
            },
            acceleration: AxisStats {
                mean: am.clone(),
                std: as_.clone(),
            },
        })
    }

    /// The body force: `mrflow_external_force`, else reverse Poiseuille for `case: RPF`.
    fn external_force(&self) -> Option<BodyForce> {
        if let Some(f) = &self.mrflow_external_force {
            return Some(f.clone());
        }
        match (self.case.as_deref(), self.g_ext_magnitude) {
            (Some("RPF"), Some(magnitude)) => Some(BodyForce::ReversePoiseuille { magnitude }),
            _ => None,
        }
    }

    /// The mapping onto [`DatasetMeta`] (see the module documentation).
    pub fn to_meta(&self) -> DatasetMeta {
        DatasetMeta {
            dim: self.dim,
            bounds: self.bounds[..self.dim].to_vec(),
            periodic: self.periodic_boundary_conditions[..self.dim].to_vec(),
            dt: self.dt * self.write_every as f64,
            dx: self.dx,
            connectivity_radius: self.default_connectivity_radius,
            external_force: self.external_force(),
            bodies: self.mrflow_bodies.clone(),
            stats: self.stats(),
        }
    }
}

impl Validate for LagrangeBenchMeta {
    fn validate(&self) -> Result<(), Invalid> {
        let dim = self.dim;
        Invalid::check(dim >= 1, "dim", dim, "must be at least 1")?;
        Invalid::positive("dx", self.dx)?;
        Invalid::positive("dt", self.dt)?;
        Invalid::check(
            self.write_every >= 1,
            "write_every",
            0,
            "must be at least 1",
        )?;
        Invalid::positive(
            "default_connectivity_radius",
            self.default_connectivity_radius,
        )?;
        Invalid::check(
            self.bounds.len() >= dim,
            "bounds",
            format!("{:?}", self.bounds),
            format!(
                "has {} entries, needs at least dim = {dim}",
                self.bounds.len()
            ),
        )?;
        for (axis, [lo, hi]) in self.bounds.iter().take(dim).enumerate() {
            Invalid::check(
                lo.is_finite() && hi.is_finite() && lo < hi,
                format!("bounds[{axis}]"),
                format!("[{lo}, {hi}]"),
                "needs finite lo < hi",
            )?;
        }
        let periodic = &self.periodic_boundary_conditions;
        Invalid::check(
            periodic.len() >= dim,
            "periodic_boundary_conditions",
            format!("{periodic:?}"),
            format!("has {} entries, needs at least dim = {dim}", periodic.len()),
        )?;
        if self.case.as_deref() == Some("RPF") && self.mrflow_external_force.is_none() {
            let g = self.g_ext_magnitude.unwrap_or(f64::NAN);
            Invalid::check(
                g.is_finite(),
                "g_ext_magnitude",
                g,
                "case \"RPF\" needs the force magnitude, a finite number",
            )?;
        }
        if let Some(f) = self.external_force() {
            f.validate(dim).map_err(|e| e.within(MRFLOW_FORCE_KEY))?;
        }
        self.validate_bodies()?;
        self.validate_stats()
    }
}

impl LagrangeBenchMeta {
    /// The bodies, in the box, for distances up to the connectivity radius.
    fn validate_bodies(&self) -> Result<(), Invalid> {
        if self.mrflow_bodies.is_empty() {
            return Ok(());
        }
        let dim = self.dim;
        let bx = PeriodicBox::from_bounds(
            &self.bounds[..dim],
            &self.periodic_boundary_conditions[..dim],
        )
        .map_err(|e| {
            Invalid::new(
                MRFLOW_BODIES_KEY,
                format!("dim = {dim}"),
                format!("bodies need a 2D or 3D box: {e}"),
            )
        })?;
        validate_bodies(&self.mrflow_bodies, &bx, self.default_connectivity_radius)
            .map_err(|e| e.within(MRFLOW_BODIES_KEY))
    }

    /// The four statistics: all or none, `dim` finite entries each.
    fn validate_stats(&self) -> Result<(), Invalid> {
        let dim = self.dim;
        let stats = [
            ("vel_mean", &self.vel_mean),
            ("vel_std", &self.vel_std),
            ("acc_mean", &self.acc_mean),
            ("acc_std", &self.acc_std),
        ];
        let present: Vec<&str> = stats
            .iter()
            .filter(|s| s.1.is_some())
            .map(|s| s.0)
            .collect();
        if !present.is_empty() && present.len() < stats.len() {
            let missing: Vec<&str> = stats
                .iter()
                .filter(|s| s.1.is_none())
                .map(|s| s.0)
                .collect();
            return Err(Invalid::new(
                missing.join(", "),
                "missing",
                format!("normalisation statistics are incomplete: {present:?} are present"),
            ));
        }
        for (key, v) in stats {
            if let Some(v) = v {
                Invalid::check(
                    v.len() == dim && v.iter().all(|x| x.is_finite()),
                    key,
                    format!("{v:?}"),
                    format!("needs {dim} finite entries (dim)"),
                )?;
            }
        }
        Ok(())
    }
}

/// `dir/{split}.h5`.
pub fn split_path(dir: &Path, split: SplitName) -> PathBuf {
    dir.join(format!("{}.h5", split.as_str()))
}

/// Reads a LagrangeBench dataset directory: `metadata.json` and the three splits, each
/// validated against the metadata (see the module documentation for the mapping).
///
/// # Errors
/// A missing or malformed file, naming it (and the key, or the HDF5 group).
pub fn read(dir: &Path) -> Result<LearnDataset, DataError> {
    let meta = read_meta(dir)?;
    let train = read_split(dir, SplitName::Train, &meta)?;
    let valid = read_split(dir, SplitName::Valid, &meta)?;
    let test = read_split(dir, SplitName::Test, &meta)?;
    Ok(LearnDataset {
        meta,
        train,
        valid,
        test,
    })
}

/// Reads and validates `dir/metadata.json` alone.
///
/// # Errors
/// [`DataError::Config`] naming the file, the key and the value.
pub fn read_meta(dir: &Path) -> Result<DatasetMeta, DataError> {
    let path = dir.join(METADATA);
    let text = fs::read_to_string(&path).map_err(|source| DataError::Read {
        path: path.clone(),
        source,
    })?;
    let meta: LagrangeBenchMeta = mrflow_io::parse(&text, &path, Format::Json, &[])?;
    Ok(meta.to_meta())
}

/// Reads one split (`dir/{split}.h5`), every trajectory validated against `meta`: the
/// position arrays' last axis is `meta.dim`, `particle_type` has one entry per particle,
/// at least one frame, every position finite.
///
/// # Errors
/// A missing, corrupt or inconsistent file, naming it and the group.
pub fn read_split(dir: &Path, split: SplitName, meta: &DatasetMeta) -> Result<Split, DataError> {
    let path = split_path(dir, split);
    let fail = |reason: String| DataError::Format {
        path: path.clone(),
        reason,
    };
    fs::metadata(&path).map_err(|e| {
        fail(format!(
            "the {} split of the LagrangeBench dataset is missing ({e})",
            split.as_str()
        ))
    })?;
    let file = hdf5::File::open(&path)
        .map_err(|e| fail(format!("cannot open as HDF5 (truncated or corrupt?): {e}")))?;
    let mut names = file
        .member_names()
        .map_err(|e| fail(format!("listing the trajectory groups: {e}")))?;
    names.sort();
    let mut sequences = Vec::with_capacity(names.len());
    for name in &names {
        let group = Group { path: &path, name };
        sequences.push(read_sequence(&file, group, meta.dim)?);
    }
    Ok(Split { sequences })
}

/// A trajectory group in a split file, for error messages.
#[derive(Clone, Copy)]
struct Group<'a> {
    path: &'a Path,
    name: &'a str,
}

impl Group<'_> {
    fn fail(&self, reason: impl std::fmt::Display) -> DataError {
        DataError::Format {
            path: self.path.to_path_buf(),
            reason: format!("group {:?}: {reason}", self.name),
        }
    }

    fn check(&self, ok: bool, reason: impl FnOnce() -> String) -> Result<(), DataError> {
        if ok { Ok(()) } else { Err(self.fail(reason())) }
    }
}

/// One trajectory group.
fn read_sequence(file: &hdf5::File, at: Group<'_>, dim: usize) -> Result<Sequence, DataError> {
    let group = file.group(at.name).map_err(|e| {
        at.fail(format!(
            "not a group (LagrangeBench expects one group per trajectory): {e}"
        ))
    })?;
    let (positions, n_frames, n_particles) = read_positions(&group, at, dim)?;
    let particle_type = read_particle_types(&group, at, n_particles)?;
    Ok(Sequence {
        positions,
        particle_type,
        n_frames,
        n_particles,
        external_force: read_group_force(&group, at, dim)?,
    })
}

/// Attribute of a trajectory group with its own reverse Poiseuille magnitude (mrflow's
/// families that draw it; LagrangeBench's reader ignores it and uses `force.py`).
pub const GROUP_MAGNITUDE: &str = "g_ext_magnitude";
/// Attribute of a trajectory group with its own constant acceleration `[dim]`.
pub const GROUP_ACCELERATION: &str = "mrflow_acceleration";

/// The body force a group carries of its own, if any.
fn read_group_force(
    group: &hdf5::Group,
    at: Group<'_>,
    dim: usize,
) -> Result<Option<BodyForce>, DataError> {
    let names = group
        .attr_names()
        .map_err(|e| at.fail(format!("listing attributes: {e}")))?;
    let read = |name: &str| -> Result<Vec<f64>, DataError> {
        group
            .attr(name)
            .and_then(|a| a.read_raw::<f64>())
            .map_err(|e| at.fail(format!("attribute {name}: {e}")))
    };
    let force = if names.iter().any(|n| n == GROUP_MAGNITUDE) {
        let v = read(GROUP_MAGNITUDE)?;
        at.check(v.len() == 1 && v[0].is_finite(), || {
            format!("attribute {GROUP_MAGNITUDE} must be one finite number, got {v:?}")
        })?;
        Some(BodyForce::ReversePoiseuille { magnitude: v[0] })
    } else if names.iter().any(|n| n == GROUP_ACCELERATION) {
        let v = read(GROUP_ACCELERATION)?;
        at.check(v.len() == dim && v.iter().all(|x| x.is_finite()), || {
            format!("attribute {GROUP_ACCELERATION} must be {dim} finite numbers, got {v:?}")
        })?;
        Some(BodyForce::Constant { acceleration: v })
    } else {
        None
    };
    Ok(force)
}

/// Writes a sequence's own body force as an attribute of its group.
fn write_group_force(
    group: &hdf5::Group,
    at: Group<'_>,
    force: &BodyForce,
) -> Result<(), DataError> {
    let (name, values) = match force {
        BodyForce::ReversePoiseuille { magnitude } => (GROUP_MAGNITUDE, vec![*magnitude]),
        BodyForce::Constant { acceleration } => (GROUP_ACCELERATION, acceleration.clone()),
    };
    group
        .new_attr::<f64>()
        .shape(values.len())
        .create(name)
        .and_then(|a| a.write_raw(&values))
        .map_err(|e| at.fail(format!("writing attribute {name}: {e}")))
}

/// `position` of a group: the values, `T` and `N`.
fn read_positions(
    group: &hdf5::Group,
    at: Group<'_>,
    dim: usize,
) -> Result<(Vec<f32>, usize, usize), DataError> {
    let pos = group
        .dataset("position")
        .map_err(|e| at.fail(format!("no dataset \"position\": {e}")))?;
    let shape = pos.shape();
    at.check(shape.len() == 3, || {
        format!(
            "position has shape {shape:?}, expected [T, N, dim] (3 axes, found {})",
            shape.len()
        )
    })?;
    let (n_frames, n_particles) = (shape[0], shape[1]);
    at.check(shape[2] == dim, || {
        format!(
            "position has {} components per particle (shape {shape:?}) but metadata.json \
             says dim = {dim}",
            shape[2]
        )
    })?;
    at.check(n_frames >= 1, || {
        format!("position has no frames (shape {shape:?}), expected T >= 1")
    })?;
    let desc = pos
        .dtype()
        .and_then(|t| t.to_descriptor())
        .map_err(|e| at.fail(format!("reading the type of position: {e}")))?;
    at.check(matches!(desc, TypeDescriptor::Float(_)), || {
        format!("position has type {desc}, expected a float type")
    })?;
    let positions: Vec<f32> = pos
        .read_raw()
        .map_err(|e| at.fail(format!("reading position: {e}")))?;
    let expected = n_frames * n_particles * dim;
    at.check(positions.len() == expected, || {
        format!(
            "position holds {} values, expected T * N * dim = {expected}",
            positions.len()
        )
    })?;
    if let Some(i) = positions.iter().position(|v| !v.is_finite()) {
        let per_frame = (n_particles * dim).max(1);
        return Err(at.fail(format!(
            "position at frame {}, particle {}, axis {} is {} (positions must be finite)",
            i / per_frame,
            (i % per_frame) / dim,
            i % dim,
            positions[i]
        )));
    }
    Ok((positions, n_frames, n_particles))
}

/// `particle_type` of a group, `[N]`, any integer type narrowed to `i32` with a check.
fn read_particle_types(
    group: &hdf5::Group,
    at: Group<'_>,
    n_particles: usize,
) -> Result<Vec<i32>, DataError> {
    let types = group
        .dataset("particle_type")
        .map_err(|e| at.fail(format!("no dataset \"particle_type\": {e}")))?;
    let tshape = types.shape();
    at.check(tshape == [n_particles], || {
        format!(
            "particle_type has shape {tshape:?}, expected [N] = [{n_particles}] (N from \
             position)"
        )
    })?;
    let tdesc = types
        .dtype()
        .and_then(|t| t.to_descriptor())
        .map_err(|e| at.fail(format!("reading the type of particle_type: {e}")))?;
    at.check(
        matches!(
            tdesc,
            TypeDescriptor::Integer(_) | TypeDescriptor::Unsigned(_)
        ),
        || format!("particle_type has type {tdesc}, expected an integer type"),
    )?;
    // Read at 64 bits (HDF5 converts any integer width), then narrow with a check.
    let wide: Vec<i64> = types
        .read_raw()
        .map_err(|e| at.fail(format!("reading particle_type: {e}")))?;
    wide.iter()
        .enumerate()
        .map(|(i, &t)| {
            i32::try_from(t)
                .map_err(|_| at.fail(format!("particle_type[{i}] = {t} does not fit in i32")))
        })
        .collect()
}

/// Writes `ds` as a LagrangeBench dataset into `dir` (created if missing): the three split
/// files, `force.py` for an external force, then `metadata.json`, each atomically (see the
/// module documentation for the keys).
///
/// # Errors
/// When `ds` holds something [`read`] would reject, or a file cannot be written.
pub fn write(dir: &Path, ds: &LearnDataset) -> Result<(), DataError> {
    write_splits(dir, ds, &SPLITS)
}

/// As [`write()`], but only the split files of `splits`; the others are removed if `dir`
/// has them, so that what is there opens in LagrangeBench's `H5Dataset` (which fails on a
/// split file without trajectories). Rollouts write their predicted split this way.
///
/// # Errors
/// As [`write()`].
pub fn write_splits(dir: &Path, ds: &LearnDataset, splits: &[SplitName]) -> Result<(), DataError> {
    validate_for_write(ds)?;
    let write_err = |path: &Path, source| {
        DataError::Write(mrflow_io::WriteError {
            path: path.to_path_buf(),
            source,
        })
    };
    fs::create_dir_all(dir).map_err(|e| write_err(dir, e))?;
    for split in SPLITS {
        let path = split_path(dir, split);
        if splits.contains(&split) {
            write_split(&path, ds.split(split), ds.meta.dim)?;
        } else {
            match fs::remove_file(&path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(write_err(&path, e)),
            }
        }
    }
    let force_path = dir.join(FORCE_PY);
    match force_py(&ds.meta) {
        Some(src) => mrflow_io::write_atomic_bytes(&force_path, src.as_bytes())?,
        None => match fs::remove_file(&force_path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(write_err(&force_path, e)),
        },
    }
    let json = serde_json::to_vec_pretty(&metadata_json(ds)).map_err(|e| DataError::Format {
        path: dir.join(METADATA),
        reason: e.to_string(),
    })?;
    Ok(mrflow_io::write_atomic_bytes(&dir.join(METADATA), &json)?)
}

/// Everything [`read`] would reject, rejected before anything is written.
fn validate_for_write(ds: &LearnDataset) -> Result<(), DataError> {
    let m = &ds.meta;
    let lb = LagrangeBenchMeta {
        dim: m.dim,
        dx: m.dx,
        dt: m.dt,
        write_every: 1,
        bounds: m.bounds.clone(),
        periodic_boundary_conditions: m.periodic.clone(),
        default_connectivity_radius: m.connectivity_radius,
        case: None,
        g_ext_magnitude: None,
        vel_mean: m.stats.as_ref().map(|s| s.velocity.mean.clone()),
        vel_std: m.stats.as_ref().map(|s| s.velocity.std.clone()),
        acc_mean: m.stats.as_ref().map(|s| s.acceleration.mean.clone()),
        acc_std: m.stats.as_ref().map(|s| s.acceleration.std.clone()),
        mrflow_external_force: m.external_force.clone(),
        mrflow_bodies: m.bodies.clone(),
    };
    let unusable = |what: String, reason: String| DataError::Unusable { what, reason };
    lb.validate().map_err(|e| {
        unusable(
            format!("dataset metadata `{}` = {}", e.key, e.value),
            e.reason,
        )
    })?;
    Invalid::check(
        m.bounds.len() == m.dim,
        "bounds",
        m.bounds.len(),
        "needs dim entries",
    )
    .and(Invalid::check(
        m.periodic.len() == m.dim,
        "periodic",
        m.periodic.len(),
        "needs dim entries",
    ))
    .map_err(|e| {
        unusable(
            format!("dataset metadata `{}` = {}", e.key, e.value),
            e.reason,
        )
    })?;
    for split in SPLITS {
        for (i, s) in ds.split(split).sequences.iter().enumerate() {
            let what = format!("{} trajectory {i}", split.as_str());
            let ok = s.n_frames >= 1
                && s.positions.len() == s.n_frames * s.n_particles * m.dim
                && s.particle_type.len() == s.n_particles
                && s.positions.iter().all(|v| v.is_finite());
            if !ok {
                return Err(unusable(
                    what,
                    format!(
                        "needs T >= 1 frames, T * N * dim = {} * {} * {} finite positions and \
                         N particle types; has {} positions and {} types",
                        s.n_frames,
                        s.n_particles,
                        m.dim,
                        s.positions.len(),
                        s.particle_type.len()
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// One split file, through a temporary sibling and a rename.
fn write_split(path: &Path, split: &Split, dim: usize) -> Result<(), DataError> {
    let name = path
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    let result = write_h5(&tmp, split, dim).and_then(|()| {
        // HDF5 has closed the file; make its bytes durable before the rename.
        fs::File::open(&tmp)
            .and_then(|f| f.sync_all())
            .and_then(|()| fs::rename(&tmp, path))
            .map_err(|source| {
                DataError::Write(mrflow_io::WriteError {
                    path: path.to_path_buf(),
                    source,
                })
            })
    });
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// The HDF5 file itself, closed on return.
fn write_h5(path: &Path, split: &Split, dim: usize) -> Result<(), DataError> {
    let fail = |reason: String| DataError::Format {
        path: path.to_path_buf(),
        reason,
    };
    if !hdf5::filters::deflate_available() {
        return Err(fail("the HDF5 library has no gzip (deflate) filter".into()));
    }
    let file = hdf5::File::create(path).map_err(|e| fail(format!("creating: {e}")))?;
    for (i, s) in split.sequences.iter().enumerate() {
        let name = format!("{i:05}");
        let at = Group { path, name: &name };
        let group = file
            .create_group(&name)
            .map_err(|e| at.fail(format!("creating the group: {e}")))?;
        let shape = (s.n_frames, s.n_particles, dim);
        let view = ArrayView3::from_shape(shape, &s.positions)
            .map_err(|e| at.fail(format!("positions do not have shape {shape:?}: {e}")))?;
        let builder = group.new_dataset_builder().with_data(view);
        // Chunks of whole frames; none for an empty frame (HDF5 cannot chunk an empty axis,
        // and there is nothing to compress).
        let builder = match CHUNK_VALUES.checked_div(s.n_particles * dim) {
            None => builder,
            Some(frames) => builder
                .chunk((frames.clamp(1, s.n_frames), s.n_particles, dim))
                .deflate(DEFLATE_LEVEL),
        };
        builder
            .create("position")
            .map_err(|e| at.fail(format!("writing position: {e}")))?;
        group
            .new_dataset_builder()
            .with_data(ArrayView1::from(&s.particle_type[..]))
            .create("particle_type")
            .map_err(|e| at.fail(format!("writing particle_type: {e}")))?;
        if let Some(force) = &s.external_force {
            write_group_force(&group, at, force)?;
        }
    }
    file.close().map_err(|e| fail(format!("closing: {e}")))
}

/// `metadata.json` in LagrangeBench's key names.
fn metadata_json(ds: &LearnDataset) -> Value {
    let m = &ds.meta;
    let last = m.periodic.last().copied().unwrap_or(false);
    let mut periodic = m.periodic.clone();
    while periodic.len() < 3 {
        periodic.push(last);
    }
    let steps = |s: &Split| {
        s.sequences
            .first()
            .map_or(0, |q| q.n_frames.saturating_sub(1))
    };
    let n_max = SPLITS
        .iter()
        .flat_map(|&s| ds.split(s).sequences.iter().map(|q| q.n_particles))
        .max()
        .unwrap_or(0);
    let mut obj = Map::new();
    obj.insert("solver".into(), json!("mrflow"));
    obj.insert("dim".into(), json!(m.dim));
    obj.insert("dx".into(), json!(m.dx));
    obj.insert("dt".into(), json!(m.dt));
    obj.insert("write_every".into(), json!(1));
    obj.insert("bounds".into(), json!(m.bounds));
    obj.insert("periodic_boundary_conditions".into(), json!(periodic));
    obj.insert(
        "default_connectivity_radius".into(),
        json!(m.connectivity_radius),
    );
    obj.insert("num_particles_max".into(), json!(n_max));
    obj.insert("sequence_length_train".into(), json!(steps(&ds.train)));
    obj.insert("num_trajs_train".into(), json!(ds.train.sequences.len()));
    obj.insert("sequence_length_test".into(), json!(steps(&ds.test)));
    obj.insert("num_trajs_test".into(), json!(ds.test.sequences.len()));
    if let Some(s) = &m.stats {
        obj.insert("vel_mean".into(), json!(s.velocity.mean));
        obj.insert("vel_std".into(), json!(s.velocity.std));
        obj.insert("acc_mean".into(), json!(s.acceleration.mean));
        obj.insert("acc_std".into(), json!(s.acceleration.std));
    }
    if !m.bodies.is_empty() {
        obj.insert(MRFLOW_BODIES_KEY.into(), json!(m.bodies));
    }
    match &m.external_force {
        Some(BodyForce::ReversePoiseuille { magnitude }) => {
            obj.insert("case".into(), json!("RPF"));
            obj.insert("g_ext_magnitude".into(), json!(magnitude));
        }
        Some(f @ BodyForce::Constant { .. }) => {
            obj.insert(MRFLOW_FORCE_KEY.into(), json!(f));
        }
        None => {}
    }
    Value::Object(obj)
}

/// The `force.py` LagrangeBench imports (`force_fn(r)` for one particle), if any.
fn force_py(meta: &DatasetMeta) -> Option<String> {
    let zeros = |n: usize| ", 0.0".repeat(n);
    let body = match meta.external_force.as_ref()? {
        BodyForce::ReversePoiseuille { magnitude } => {
            // BodyForce's convention: +g up to and including the mid-height
            let mid = meta.bounds[1][0] + 0.5 * (meta.bounds[1][1] - meta.bounds[1][0]);
            let rest = zeros(meta.dim - 1);
            format!(
                "    return jnp.where(\n        r[1] > {mid:?},\n        \
                 jnp.array([{:?}{rest}]),\n        jnp.array([{magnitude:?}{rest}]),\n    )\n",
                -magnitude
            )
        }
        BodyForce::Constant { acceleration } => {
            let a: Vec<String> = acceleration.iter().map(|a| format!("{a:?}")).collect();
            format!("    return jnp.array([{}])\n", a.join(", "))
        }
    };
    Some(format!(
        "\"\"\"External force per unit mass of this dataset (written by mrflow).\"\"\"\n\n\
         import jax.numpy as jnp\n\n\ndef force_fn(r):\n{body}"
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_json(text: &str) -> Result<Value, serde_json::Error> {
        serde_json::from_str(text)
    }

    fn meta_from_json(obj: &Map<String, Value>) -> Result<DatasetMeta, mrflow_io::ConfigError> {
        let text = serde_json::to_string(obj).expect("serialises");
        mrflow_io::parse::<LagrangeBenchMeta>(&text, Path::new(METADATA), Format::Json, &[])
            .map(|m| m.to_meta())
    }

    fn meta_json(extra: &str) -> Map<String, Value> {
        let text = format!(
            "{{\"dim\": 2, \"dx\": 0.025, \"dt\": 0.0005, \"write_every\": 100, \
             \"bounds\": [[0.0, 1.0], [0.0, 2.0]], \
             \"periodic_boundary_conditions\": [true, false, true], \
             \"default_connectivity_radius\": 0.036{extra}}}"
        );
        match parse_json(&text) {
            Ok(Value::Object(m)) => m,
            other => panic!("not an object: {other:?}"),
        }
    }

    #[test]
    fn numbers_are_parsed_correctly_rounded() {
        // 17 significant digits: serde_json's default parser is allowed to be one ulp off.
        for s in [
            "0.00015476347471121699",
            "-4.315979865165964e-11",
            "0.036387357860803604",
            "2.9419813927233918e-06",
            "1.7976931348623157e308",
            "5e-324",
            "0.1",
        ] {
            let v = parse_json(s).expect("parses");
            let expected: f64 = s.parse().expect("std parses");
            assert_eq!(
                v.as_f64().map(f64::to_bits),
                Some(expected.to_bits()),
                "{s}"
            );
        }
        assert_eq!(parse_json("-7").expect("int").as_i64(), Some(-7));
        assert_eq!(
            parse_json("18446744073709551615").expect("u64").as_u64(),
            Some(u64::MAX)
        );
    }

    #[test]
    fn json_structure_and_errors() {
        let v = parse_json(" {\"a\": [1, 2.5, true, null, \"x\\u00e9\\\"\"], \"b\": {}} ")
            .expect("parses");
        assert_eq!(v, json!({"a": [1, 2.5, true, null, "x\u{e9}\""], "b": {}}));
        for bad in [
            "{\"a\": NaN}",
            "[1, 2",
            "{\"a\" 1}",
            "[1] x",
            "01",
            "\"open",
            "[1.e]",
            "-",
            "1e",
            "+1",
            "1e999",
        ] {
            assert!(parse_json(bad).is_err(), "{bad} should fail");
        }
    }

    #[test]
    fn frame_dt_is_solver_dt_times_write_every() {
        let m = meta_from_json(&meta_json("")).expect("valid");
        assert_eq!(m.dt, 0.0005 * 100.0);
        assert_eq!(m.periodic, vec![true, false]);
        assert_eq!(m.bounds, vec![[0.0, 1.0], [0.0, 2.0]]);
        assert_eq!(m.external_force, None);
        assert_eq!(m.stats, None);
        let mut obj = meta_json("");
        obj.remove("write_every");
        assert_eq!(meta_from_json(&obj).expect("valid").dt, 0.0005);
    }

    #[test]
    fn rpf_case_maps_to_reverse_poiseuille() {
        let m = meta_from_json(&meta_json(", \"case\": \"RPF\", \"g_ext_magnitude\": 1.5"))
            .expect("valid");
        assert_eq!(
            m.external_force,
            Some(BodyForce::ReversePoiseuille { magnitude: 1.5 })
        );
        let m = meta_from_json(&meta_json(", \"case\": \"DAM\", \"g_ext_magnitude\": 1.0"))
            .expect("valid");
        assert_eq!(m.external_force, None);
        let err = meta_from_json(&meta_json(", \"case\": \"RPF\"")).expect_err("no magnitude");
        assert!(format!("{err:#}").contains("g_ext_magnitude"), "{err:#}");
    }

    #[test]
    fn metadata_errors_name_the_key() {
        for key in ["dim", "dx", "dt", "bounds", "default_connectivity_radius"] {
            let mut obj = meta_json("");
            obj.remove(key);
            let err = meta_from_json(&obj).expect_err("missing key");
            assert!(
                err.to_string().contains(&format!("missing field `{key}`"))
                    && err.to_string().contains(METADATA),
                "{err:#}"
            );
        }
        let mut obj = meta_json("");
        obj.insert("dx".into(), json!(-0.5));
        let err = meta_from_json(&obj).expect_err("negative dx");
        assert_eq!(err.key(), Some("dx"), "{err}");
        assert!(err.to_string().contains("-0.5"), "{err}");
        let err = meta_from_json(&meta_json(", \"vel_mean\": [0.0, 0.0]")).expect_err("partial");
        assert!(format!("{err:#}").contains("acc_std"), "{err:#}");
        let mut obj = meta_json("");
        obj.insert("dim".into(), json!(3));
        let err = meta_from_json(&obj).expect_err("bounds too short");
        assert!(format!("{err:#}").contains("dim = 3"), "{err:#}");
        // a body: its key and number; one too large for the periodic x axis of length 1
        let disc = |r: f64| {
            format!(
                ", \"mrflow_bodies\": [{{\"kind\": \"disc\", \"centre\": [0.5, 1.0], \"radius\": {r}}}]"
            )
        };
        let m = meta_from_json(&meta_json(&disc(0.2))).expect("valid");
        assert_eq!(
            m.bodies,
            vec![SolidBody::Disc {
                centre: vec![0.5, 1.0],
                radius: 0.2
            }]
        );
        let err = meta_from_json(&meta_json(&disc(-0.2))).expect_err("negative radius");
        assert_eq!(err.key(), Some("mrflow_bodies[0].radius"), "{err}");
        let err = meta_from_json(&meta_json(&disc(0.49))).expect_err("too large");
        assert_eq!(err.key(), Some("mrflow_bodies[0].radius"), "{err}");
        assert!(err.to_string().contains("periodic axis 0"), "{err}");
    }

    #[test]
    fn written_metadata_reads_back() {
        let meta = DatasetMeta {
            dim: 2,
            bounds: vec![[0.0, 1.0], [-1.0, 3.0]],
            periodic: vec![true, false],
            dt: 0.1 + 0.2,
            dx: 0.025,
            connectivity_radius: 0.036,
            external_force: Some(BodyForce::Constant {
                acceleration: vec![0.0, -9.81],
            }),
            bodies: vec![
                SolidBody::Disc {
                    centre: vec![0.5, 1.0],
                    radius: 0.2,
                },
                SolidBody::Block {
                    lo: vec![0.1, 2.0],
                    hi: vec![0.3, 2.5],
                },
            ],
            stats: Some(Normalisation {
                velocity: AxisStats {
                    mean: vec![1e-10, -3.3e-7],
                    std: vec![0.1, 0.2],
                },
                acceleration: AxisStats {
                    mean: vec![0.0, 1.0 / 3.0],
                    std: vec![0.3, 0.4],
                },
            }),
        };
        let ds = LearnDataset {
            meta: meta.clone(),
            train: Split {
                sequences: vec![Sequence {
                    positions: vec![0.0; 3 * 4 * 2],
                    particle_type: vec![0; 4],
                    n_frames: 3,
                    n_particles: 4,
                    external_force: None,
                }],
            },
            valid: Split::default(),
            test: Split::default(),
        };
        let json = metadata_json(&ds);
        assert_eq!(
            json["periodic_boundary_conditions"],
            json!([true, false, false])
        );
        assert_eq!(json["sequence_length_train"], json!(2));
        assert_eq!(json["num_particles_max"], json!(4));
        let text = serde_json::to_string(&json).expect("serialises");
        let Ok(Value::Object(obj)) = parse_json(&text) else {
            panic!("not an object");
        };
        assert_eq!(meta_from_json(&obj).expect("valid"), meta);
    }

    #[test]
    fn force_py_matches_lagrangebench() {
        let meta = DatasetMeta {
            dim: 3,
            bounds: vec![[0.0, 1.0], [0.0, 2.0], [0.0, 0.5]],
            periodic: vec![true; 3],
            dt: 0.05,
            dx: 0.025,
            connectivity_radius: 0.036,
            external_force: Some(BodyForce::ReversePoiseuille { magnitude: 1.0 }),
            bodies: vec![],
            stats: None,
        };
        let src = force_py(&meta).expect("a force");
        assert!(src.contains("r[1] > 1.0"), "{src}");
        assert!(src.contains("jnp.array([-1.0, 0.0, 0.0])"), "{src}");
        assert!(src.contains("jnp.array([1.0, 0.0, 0.0])"), "{src}");
        let none = DatasetMeta {
            external_force: None,
            ..meta
        };
        assert_eq!(force_py(&none), None);
    }
}
