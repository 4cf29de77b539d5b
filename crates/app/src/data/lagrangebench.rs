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
//! - `external_force` is [`ExternalForce::ReversePoiseuille`] with magnitude
//!   `g_ext_magnitude` when `case == "RPF"` (LagrangeBench keeps that force in a separate
//!   `force.py`: `f_x = +g` where `y <= 1`, the box's mid-height, and `-g` above), `None`
//!   for every other case. `force.py` itself is not read: recent LagrangeBench releases also
//!   ship one for the dam break (gravity), which therefore reads as `None` here. A key
//!   `mrflow_external_force` (written by [`write`] for forces LagrangeBench has no `case`
//!   for) takes precedence;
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
//! Numbers in `metadata.json` are parsed correctly rounded (`serde_json` with its
//! `float_roundtrip` feature; its default parser can be one ulp off), which keeps
//! `read(write(read(x))) == read(x)` exact.

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail, ensure};
use hdf5_metno as hdf5;
use hdf5_metno::types::TypeDescriptor;
use ndarray::{ArrayView1, ArrayView3};
use serde_json::{Map, Value, json};

use super::{
    AxisStats, DatasetMeta, ExternalForce, LearnDataset, Normalisation, Sequence, Split, SplitName,
};
use crate::dataset::write_atomic;

/// Name of the metadata file.
pub const METADATA: &str = "metadata.json";

/// Name of the external force module LagrangeBench imports, if present.
pub const FORCE_PY: &str = "force.py";

/// Key under which [`write()`] stores a force LagrangeBench has no `case` for.
pub const MRFLOW_FORCE_KEY: &str = "mrflow_external_force";

/// The three splits in file order.
const SPLITS: [SplitName; 3] = [SplitName::Train, SplitName::Valid, SplitName::Test];

/// Values per compressed chunk of `position` (whole frames, at least one): 1 MiB of f32.
const CHUNK_VALUES: usize = 1 << 18;

/// Gzip level of `position` (h5py's default).
const DEFLATE_LEVEL: u8 = 4;

/// `dir/{split}.h5`.
pub fn split_path(dir: &Path, split: SplitName) -> PathBuf {
    dir.join(format!("{}.h5", split.as_str()))
}

/// Reads a LagrangeBench dataset directory: `metadata.json` and the three splits, each
/// validated against the metadata (see the module documentation for the mapping).
pub fn read(dir: &Path) -> Result<LearnDataset> {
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
pub fn read_meta(dir: &Path) -> Result<DatasetMeta> {
    let path = dir.join(METADATA);
    let text = fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let json = parse_json(&text).with_context(|| format!("{}: not valid JSON", path.display()))?;
    let Value::Object(obj) = json else {
        bail!(
            "{}: expected a JSON object at the top level",
            path.display()
        );
    };
    meta_from_json(&obj).with_context(|| {
        format!(
            "{}: not a valid LagrangeBench metadata file",
            path.display()
        )
    })
}

/// Reads one split (`dir/{split}.h5`), every trajectory validated against `meta`: the
/// position arrays' last axis is `meta.dim`, `particle_type` has one entry per particle,
/// at least one frame, every position finite.
pub fn read_split(dir: &Path, split: SplitName, meta: &DatasetMeta) -> Result<Split> {
    let path = split_path(dir, split);
    fs::metadata(&path).with_context(|| {
        format!(
            "{}: the {} split of the LagrangeBench dataset is missing",
            path.display(),
            split.as_str()
        )
    })?;
    let file = hdf5::File::open(&path).with_context(|| {
        format!(
            "{}: cannot open as HDF5 (truncated or corrupt?)",
            path.display()
        )
    })?;
    let mut names = file
        .member_names()
        .with_context(|| format!("{}: listing the trajectory groups", path.display()))?;
    names.sort();
    let mut sequences = Vec::with_capacity(names.len());
    for name in &names {
        let loc = format!("{}: group {name:?}", path.display());
        sequences.push(read_sequence(&file, name, meta.dim, &loc)?);
    }
    Ok(Split { sequences })
}

/// One trajectory group; `loc` names the file and group in every error.
fn read_sequence(file: &hdf5::File, name: &str, dim: usize, loc: &str) -> Result<Sequence> {
    let group = file.group(name).with_context(|| {
        format!("{loc}: not a group (LagrangeBench expects one group per trajectory)")
    })?;

    let pos = group
        .dataset("position")
        .with_context(|| format!("{loc}: no dataset \"position\""))?;
    let shape = pos.shape();
    ensure!(
        shape.len() == 3,
        "{loc}: position has shape {shape:?}, expected [T, N, dim] (3 axes, found {})",
        shape.len()
    );
    let (n_frames, n_particles) = (shape[0], shape[1]);
    ensure!(
        shape[2] == dim,
        "{loc}: position has {} components per particle (shape {shape:?}) but metadata.json \
         says dim = {dim}",
        shape[2]
    );
    ensure!(
        n_frames >= 1,
        "{loc}: position has no frames (shape {shape:?}), expected T >= 1"
    );
    let desc = pos
        .dtype()
        .and_then(|t| t.to_descriptor())
        .with_context(|| format!("{loc}: reading the type of position"))?;
    ensure!(
        matches!(desc, TypeDescriptor::Float(_)),
        "{loc}: position has type {desc}, expected a float type"
    );
    let positions: Vec<f32> = pos
        .read_raw()
        .with_context(|| format!("{loc}: reading position"))?;
    let expected = n_frames * n_particles * dim;
    ensure!(
        positions.len() == expected,
        "{loc}: position holds {} values, expected T * N * dim = {expected}",
        positions.len()
    );
    if let Some(i) = positions.iter().position(|v| !v.is_finite()) {
        let per_frame = (n_particles * dim).max(1);
        bail!(
            "{loc}: position at frame {}, particle {}, axis {} is {} (positions must be finite)",
            i / per_frame,
            (i % per_frame) / dim,
            i % dim,
            positions[i]
        );
    }

    let types = group
        .dataset("particle_type")
        .with_context(|| format!("{loc}: no dataset \"particle_type\""))?;
    let tshape = types.shape();
    ensure!(
        tshape == [n_particles],
        "{loc}: particle_type has shape {tshape:?}, expected [N] = [{n_particles}] (N from \
         position)"
    );
    let tdesc = types
        .dtype()
        .and_then(|t| t.to_descriptor())
        .with_context(|| format!("{loc}: reading the type of particle_type"))?;
    ensure!(
        matches!(
            tdesc,
            TypeDescriptor::Integer(_) | TypeDescriptor::Unsigned(_)
        ),
        "{loc}: particle_type has type {tdesc}, expected an integer type"
    );
    // Read at 64 bits (HDF5 converts any integer width), then narrow with a check.
    let wide: Vec<i64> = types
        .read_raw()
        .with_context(|| format!("{loc}: reading particle_type"))?;
    let particle_type = wide
        .iter()
        .enumerate()
        .map(|(i, &t)| {
            i32::try_from(t)
                .with_context(|| format!("{loc}: particle_type[{i}] = {t} does not fit in i32"))
        })
        .collect::<Result<Vec<i32>>>()?;

    Ok(Sequence {
        positions,
        particle_type,
        n_frames,
        n_particles,
    })
}

/// [`DatasetMeta`] from the parsed `metadata.json`.
fn meta_from_json(obj: &Map<String, Value>) -> Result<DatasetMeta> {
    let dim = get_usize(obj, "dim")?;
    ensure!(dim >= 1, "key \"dim\" is {dim}, expected at least 1");
    let dx = get_positive(obj, "dx")?;
    let solver_dt = get_positive(obj, "dt")?;
    let write_every = match obj.get("write_every") {
        None => 1,
        Some(_) => get_usize(obj, "write_every")?,
    };
    ensure!(
        write_every >= 1,
        "key \"write_every\" is {write_every}, expected at least 1"
    );
    let connectivity_radius = get_positive(obj, "default_connectivity_radius")?;

    let raw_bounds = get_array(obj, "bounds")?;
    ensure!(
        raw_bounds.len() >= dim,
        "key \"bounds\" has {} entries, expected at least dim = {dim}",
        raw_bounds.len()
    );
    let mut bounds = Vec::with_capacity(dim);
    for (axis, b) in raw_bounds.iter().take(dim).enumerate() {
        let pair = b
            .as_array()
            .filter(|p| p.len() == 2)
            .with_context(|| format!("key \"bounds\"[{axis}] is {b}, expected [lo, hi]"))?;
        let lo = number(&pair[0]).with_context(|| format!("key \"bounds\"[{axis}][0]"))?;
        let hi = number(&pair[1]).with_context(|| format!("key \"bounds\"[{axis}][1]"))?;
        ensure!(
            lo < hi,
            "key \"bounds\"[{axis}] is [{lo}, {hi}], expected lo < hi"
        );
        bounds.push([lo, hi]);
    }

    let raw_periodic = get_array(obj, "periodic_boundary_conditions")?;
    ensure!(
        raw_periodic.len() >= dim,
        "key \"periodic_boundary_conditions\" has {} entries, expected at least dim = {dim}",
        raw_periodic.len()
    );
    let periodic = raw_periodic
        .iter()
        .take(dim)
        .enumerate()
        .map(|(axis, p)| {
            p.as_bool().with_context(|| {
                format!("key \"periodic_boundary_conditions\"[{axis}] is {p}, expected a bool")
            })
        })
        .collect::<Result<Vec<bool>>>()?;

    let external_force = if let Some(v) = obj.get(MRFLOW_FORCE_KEY) {
        let force: ExternalForce = serde_json::from_value(v.clone())
            .with_context(|| format!("key {MRFLOW_FORCE_KEY:?} is not a valid external force"))?;
        Some(force)
    } else {
        match obj.get("case") {
            None => None,
            Some(Value::String(case)) if case == "RPF" => Some(ExternalForce::ReversePoiseuille {
                magnitude: get_finite(obj, "g_ext_magnitude")
                    .context("case \"RPF\" needs the force magnitude")?,
            }),
            Some(Value::String(_)) => None,
            Some(v) => bail!("key \"case\" is {v}, expected a string"),
        }
    };
    match &external_force {
        Some(ExternalForce::ReversePoiseuille { .. }) => ensure!(
            dim >= 2,
            "a reverse Poiseuille force needs dim >= 2, metadata says dim = {dim}"
        ),
        Some(ExternalForce::Constant { acceleration }) => ensure!(
            acceleration.len() == dim,
            "the constant external force has {} components, expected dim = {dim}",
            acceleration.len()
        ),
        None => {}
    }

    const STATS: [&str; 4] = ["vel_mean", "vel_std", "acc_mean", "acc_std"];
    let present: Vec<&str> = STATS.into_iter().filter(|k| obj.contains_key(*k)).collect();
    let stats = if present.is_empty() {
        None
    } else {
        let missing: Vec<&str> = STATS
            .into_iter()
            .filter(|k| !obj.contains_key(*k))
            .collect();
        ensure!(
            missing.is_empty(),
            "normalisation statistics are incomplete: {present:?} present but key(s) \
             {missing:?} missing"
        );
        Some(Normalisation {
            velocity: AxisStats {
                mean: get_axes(obj, "vel_mean", dim)?,
                std: get_axes(obj, "vel_std", dim)?,
            },
            acceleration: AxisStats {
                mean: get_axes(obj, "acc_mean", dim)?,
                std: get_axes(obj, "acc_std", dim)?,
            },
        })
    };

    Ok(DatasetMeta {
        dim,
        bounds,
        periodic,
        dt: solver_dt * write_every as f64,
        dx,
        connectivity_radius,
        external_force,
        stats,
    })
}

/// A required key.
fn get<'a>(obj: &'a Map<String, Value>, key: &str) -> Result<&'a Value> {
    obj.get(key)
        .with_context(|| format!("key {key:?} is missing"))
}

/// A required finite number.
fn get_finite(obj: &Map<String, Value>, key: &str) -> Result<f64> {
    number(get(obj, key)?).with_context(|| format!("key {key:?}"))
}

/// A required number > 0.
fn get_positive(obj: &Map<String, Value>, key: &str) -> Result<f64> {
    let v = get_finite(obj, key)?;
    ensure!(v > 0.0, "key {key:?} is {v}, expected a positive number");
    Ok(v)
}

/// A required non-negative integer (an integral float such as `2.0` is accepted).
fn get_usize(obj: &Map<String, Value>, key: &str) -> Result<usize> {
    let v = get(obj, key)?;
    if let Some(u) = v.as_u64() {
        return usize::try_from(u).with_context(|| format!("key {key:?} is {u}, too large"));
    }
    match v.as_f64() {
        Some(f) if f >= 0.0 && f.fract() == 0.0 && f < u32::MAX as f64 => Ok(f as usize),
        _ => bail!("key {key:?} is {v}, expected a non-negative integer"),
    }
}

/// A required array.
fn get_array<'a>(obj: &'a Map<String, Value>, key: &str) -> Result<&'a Vec<Value>> {
    let v = get(obj, key)?;
    v.as_array()
        .with_context(|| format!("key {key:?} is {v}, expected an array"))
}

/// A required array of exactly `dim` numbers.
fn get_axes(obj: &Map<String, Value>, key: &str, dim: usize) -> Result<Vec<f64>> {
    let a = get_array(obj, key)?;
    ensure!(
        a.len() == dim,
        "key {key:?} has {} entries, expected dim = {dim}",
        a.len()
    );
    a.iter()
        .enumerate()
        .map(|(i, v)| number(v).with_context(|| format!("key {key:?}[{i}]")))
        .collect()
}

/// A finite JSON number.
fn number(v: &Value) -> Result<f64> {
    match v.as_f64() {
        Some(f) if f.is_finite() => Ok(f),
        _ => bail!("{v} is not a finite number"),
    }
}

/// Writes `ds` as a LagrangeBench dataset into `dir` (created if missing): the three split
/// files, `force.py` for an external force, then `metadata.json`, each atomically (see the
/// module documentation for the keys).
pub fn write(dir: &Path, ds: &LearnDataset) -> Result<()> {
    validate_for_write(ds)?;
    fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for split in SPLITS {
        write_split(&split_path(dir, split), ds.split(split), ds.meta.dim)?;
    }
    let force_path = dir.join(FORCE_PY);
    match force_py(&ds.meta) {
        Some(src) => write_atomic(&force_path, |w| {
            std::io::Write::write_all(w, src.as_bytes())?;
            Ok(())
        })?,
        None => match fs::remove_file(&force_path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => {
                return Err(e)
                    .with_context(|| format!("removing the stale {}", force_path.display()));
            }
        },
    }
    let json =
        serde_json::to_vec_pretty(&metadata_json(ds)).context("serialising metadata.json")?;
    write_atomic(&dir.join(METADATA), |w| {
        std::io::Write::write_all(w, &json)?;
        Ok(())
    })
}

/// Everything [`read`] would reject, rejected before anything is written.
fn validate_for_write(ds: &LearnDataset) -> Result<()> {
    let m = &ds.meta;
    let dim = m.dim;
    ensure!(dim >= 1, "dataset dim is {dim}, expected at least 1");
    ensure!(
        m.bounds.len() == dim,
        "dataset has {} bounds, expected dim = {dim}",
        m.bounds.len()
    );
    ensure!(
        m.periodic.len() == dim,
        "dataset has {} periodic flags, expected dim = {dim}",
        m.periodic.len()
    );
    for (axis, [lo, hi]) in m.bounds.iter().enumerate() {
        ensure!(
            lo.is_finite() && hi.is_finite() && lo < hi,
            "bounds[{axis}] is [{lo}, {hi}], expected finite lo < hi"
        );
    }
    for (name, v) in [
        ("dt", m.dt),
        ("dx", m.dx),
        ("connectivity radius", m.connectivity_radius),
    ] {
        ensure!(
            v.is_finite() && v > 0.0,
            "{name} is {v}, expected a positive number"
        );
    }
    match &m.external_force {
        Some(ExternalForce::ReversePoiseuille { magnitude }) => {
            ensure!(
                magnitude.is_finite(),
                "reverse Poiseuille magnitude is {magnitude}"
            );
            ensure!(
                dim >= 2,
                "a reverse Poiseuille force needs dim >= 2, not {dim}"
            );
        }
        Some(ExternalForce::Constant { acceleration }) => {
            ensure!(
                acceleration.len() == dim && acceleration.iter().all(|a| a.is_finite()),
                "constant external force {acceleration:?}: expected {dim} finite components"
            );
        }
        None => {}
    }
    if let Some(s) = &m.stats {
        for (name, v) in [
            ("vel_mean", &s.velocity.mean),
            ("vel_std", &s.velocity.std),
            ("acc_mean", &s.acceleration.mean),
            ("acc_std", &s.acceleration.std),
        ] {
            ensure!(
                v.len() == dim && v.iter().all(|x| x.is_finite()),
                "statistics {name} = {v:?}: expected {dim} finite entries"
            );
        }
    }
    for split in SPLITS {
        for (i, s) in ds.split(split).sequences.iter().enumerate() {
            let loc = format!("{} trajectory {i}", split.as_str());
            ensure!(s.n_frames >= 1, "{loc} has no frames");
            ensure!(
                s.positions.len() == s.n_frames * s.n_particles * dim,
                "{loc} has {} position values, expected T * N * dim = {} * {} * {dim}",
                s.positions.len(),
                s.n_frames,
                s.n_particles
            );
            ensure!(
                s.particle_type.len() == s.n_particles,
                "{loc} has {} particle types, expected N = {}",
                s.particle_type.len(),
                s.n_particles
            );
            ensure!(
                s.positions.iter().all(|v| v.is_finite()),
                "{loc} has non-finite positions"
            );
        }
    }
    Ok(())
}

/// One split file, through a temporary sibling and a rename.
fn write_split(path: &Path, split: &Split, dim: usize) -> Result<()> {
    let name = path
        .file_name()
        .with_context(|| format!("{} has no file name", path.display()))?;
    let tmp = path.with_file_name(format!(".{}.tmp", name.to_string_lossy()));
    let result = write_h5(&tmp, split, dim).and_then(|()| {
        // HDF5 has closed the file; make its bytes durable before the rename.
        fs::File::open(&tmp)
            .and_then(|f| f.sync_all())
            .with_context(|| format!("syncing {}", tmp.display()))?;
        fs::rename(&tmp, path)
            .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
    });
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// The HDF5 file itself, closed on return.
fn write_h5(path: &Path, split: &Split, dim: usize) -> Result<()> {
    ensure!(
        hdf5::filters::deflate_available(),
        "the HDF5 library has no gzip (deflate) filter"
    );
    let file = hdf5::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    for (i, s) in split.sequences.iter().enumerate() {
        let name = format!("{i:05}");
        let loc = format!("{}: group {name:?}", path.display());
        let group = file
            .create_group(&name)
            .with_context(|| format!("{loc}: creating the group"))?;
        let shape = (s.n_frames, s.n_particles, dim);
        let view = ArrayView3::from_shape(shape, &s.positions)
            .with_context(|| format!("{loc}: positions do not have shape {shape:?}"))?;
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
            .with_context(|| format!("{loc}: writing position"))?;
        group
            .new_dataset_builder()
            .with_data(ArrayView1::from(&s.particle_type[..]))
            .create("particle_type")
            .with_context(|| format!("{loc}: writing particle_type"))?;
    }
    file.close()
        .with_context(|| format!("closing {}", path.display()))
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
    match &m.external_force {
        Some(ExternalForce::ReversePoiseuille { magnitude }) => {
            obj.insert("case".into(), json!("RPF"));
            obj.insert("g_ext_magnitude".into(), json!(magnitude));
        }
        Some(f @ ExternalForce::Constant { .. }) => {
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
        ExternalForce::ReversePoiseuille { magnitude } => {
            let mid = 0.5 * (meta.bounds[1][0] + meta.bounds[1][1]);
            let rest = zeros(meta.dim - 1);
            format!(
                "    return jnp.where(\n        r[1] > {mid:?},\n        \
                 jnp.array([{:?}{rest}]),\n        jnp.array([{magnitude:?}{rest}]),\n    )\n",
                -magnitude
            )
        }
        ExternalForce::Constant { acceleration } => {
            let a: Vec<String> = acceleration.iter().map(|a| format!("{a:?}")).collect();
            format!("    return jnp.array([{}])\n", a.join(", "))
        }
    };
    Some(format!(
        "\"\"\"External force per unit mass of this dataset (written by mrflow).\"\"\"\n\n\
         import jax.numpy as jnp\n\n\ndef force_fn(r):\n{body}"
    ))
}

/// Parses JSON into a [`Value`]; the workspace enables `serde_json`'s `float_roundtrip`,
/// so numbers are parsed correctly rounded and written metadata reads back bit for bit.
fn parse_json(text: &str) -> Result<Value> {
    Ok(serde_json::from_str(text)?)
}

#[cfg(test)]
mod tests {
    use super::*;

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
            Some(ExternalForce::ReversePoiseuille { magnitude: 1.5 })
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
                format!("{err:#}").contains(&format!("\"{key}\"")),
                "{err:#}"
            );
        }
        let err = meta_from_json(&meta_json(", \"vel_mean\": [0.0, 0.0]")).expect_err("partial");
        assert!(format!("{err:#}").contains("acc_std"), "{err:#}");
        let mut obj = meta_json("");
        obj.insert("dim".into(), json!(3));
        let err = meta_from_json(&obj).expect_err("bounds too short");
        assert!(format!("{err:#}").contains("dim = 3"), "{err:#}");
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
            external_force: Some(ExternalForce::Constant {
                acceleration: vec![0.0, -9.81],
            }),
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
            external_force: Some(ExternalForce::ReversePoiseuille { magnitude: 1.0 }),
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
