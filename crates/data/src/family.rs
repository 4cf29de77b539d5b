//! Dataset families: many trajectories of one scene, each with its own seed (and drawn
//! parameter values), split by trajectory into train, valid and test, as LagrangeBench's
//! datasets are.
//!
//! Layout of a family directory (the `family` binary writes it):
//! - `family.json` ([`FamilyIndex`](crate::family::FamilyIndex)): the members, their seeds and scene overrides, the
//!   configuration that made them;
//! - `mrflow/{train,valid,test}/NNNNN/`: one mrflow trajectory directory per member
//!   ([`crate::trajectory`]), resumable on its own;
//! - `metadata.json`, `train.h5`, `valid.h5`, `test.h5`: the same trajectories in
//!   LagrangeBench's layout, written once every member is complete.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::dataset::{DatasetMeta, LearnDataset, Split, SplitName};
use crate::error::DataError;
use crate::trajectory::{METADATA, Metadata};

/// Name of the family index.
pub const FAMILY: &str = "family.json";
/// Format tag of the family index.
pub const FORMAT: &str = "mrflow-family-v1";
/// The folder of the members' mrflow trajectories.
pub const MEMBERS: &str = "mrflow";

/// One trajectory of a family.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Member {
    /// Its split.
    pub split: SplitName,
    /// Its index within the split.
    pub index: usize,
    /// The scene's `seed`.
    pub seed: u64,
    /// The scene overrides that make it (`key=value`, the seed and drawn values
    /// included).
    pub overrides: Vec<String>,
}

impl Member {
    /// Its trajectory directory under the family directory `root`.
    pub fn dir(&self, root: &Path) -> PathBuf {
        member_dir(root, self.split, self.index)
    }
}

/// The trajectory directory of member `index` of `split` under `root`.
pub fn member_dir(root: &Path, split: SplitName, index: usize) -> PathBuf {
    root.join(MEMBERS)
        .join(split.as_str())
        .join(format!("{index:05}"))
}

/// Contents of `family.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FamilyIndex {
    /// Always [`FORMAT`].
    pub format: String,
    /// The configuration that made the family, as resolved (for resuming and provenance).
    pub config: serde_json::Value,
    /// The members, train first, then valid, then test.
    pub members: Vec<Member>,
}

impl FamilyIndex {
    /// Reads `dir/family.json`.
    ///
    /// # Errors
    /// When it is missing or not a family index, naming it.
    pub fn read(dir: &Path) -> Result<Self, DataError> {
        let path = dir.join(FAMILY);
        let bytes = std::fs::read(&path).map_err(|source| DataError::Read {
            path: path.clone(),
            source,
        })?;
        let index: Self = serde_json::from_slice(&bytes).map_err(|e| DataError::Format {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        if index.format != FORMAT {
            return Err(DataError::Format {
                path,
                reason: format!("format {:?}, expected {FORMAT:?}", index.format),
            });
        }
        Ok(index)
    }

    /// Writes `dir/family.json` atomically.
    ///
    /// # Errors
    /// When it cannot be written.
    pub fn write(&self, dir: &Path) -> Result<(), DataError> {
        let json = serde_json::to_vec_pretty(self).map_err(|e| DataError::Format {
            path: dir.join(FAMILY),
            reason: e.to_string(),
        })?;
        Ok(mrflow_io::write_atomic_bytes(&dir.join(FAMILY), &json)?)
    }
}

/// True when `dir` holds a family (`family.json`).
pub fn is_family(dir: &Path) -> bool {
    dir.join(FAMILY).is_file()
}

/// True when the member's trajectory has reached its scene's `t_end`.
pub fn is_complete(dir: &Path) -> bool {
    Metadata::read(dir).is_ok_and(|m| m.complete)
}

/// Reads a family's complete members as a learning dataset, split by trajectory. Every
/// member must share the dimension, particle count, box, time between frames, spacing,
/// connectivity radius and the kind of body force of the first; where the members' forces
/// differ (a drawn magnitude), each sequence carries its own
/// ([`crate::Sequence::external_force`]) and the metadata the first member's.
///
/// # Errors
/// When the index or a member is missing or malformed, a member is incomplete, members
/// disagree (naming the member and the key), or the training split has a trajectory
/// shorter than `min_frames`.
pub fn read(dir: &Path, min_frames: usize) -> Result<LearnDataset, DataError> {
    let index = FamilyIndex::read(dir)?;
    let mut meta: Option<(DatasetMeta, PathBuf, usize)> = None;
    let mut splits = [Split::default(), Split::default(), Split::default()];
    for m in &index.members {
        let mdir = m.dir(dir);
        if !is_complete(&mdir) {
            return Err(DataError::unusable(
                mdir.display().to_string(),
                "this member has not reached t_end; finish the family with `family ... \
                 --resume`",
            ));
        }
        let (this, traj) = crate::mrflow::read_one(&mdir)?;
        let this_force = this.external_force.clone();
        let n = traj.shape.1;
        match &meta {
            None => meta = Some((this, mdir.join(METADATA), n)),
            Some((first, first_path, first_n)) => {
                check_alike(first, first_path, *first_n, &this, &mdir, n)?;
            }
        }
        let mut seq = crate::mrflow::sequence(&traj);
        seq.external_force = this_force;
        if m.split == SplitName::Train && seq.n_frames < min_frames {
            return Err(DataError::unusable(
                mdir.display().to_string(),
                format!(
                    "{} frames, fewer than the {min_frames} a training window needs",
                    seq.n_frames
                ),
            ));
        }
        let k = match m.split {
            SplitName::Train => 0,
            SplitName::Valid => 1,
            SplitName::Test => 2,
        };
        splits[k].sequences.push(seq);
    }
    let Some((meta, _, _)) = meta else {
        return Err(DataError::unusable(
            dir.join(FAMILY).display().to_string(),
            "the family has no members",
        ));
    };
    // a force per trajectory only where the members' forces differ
    let mut all = splits.iter().flat_map(|s| &s.sequences);
    let first = all.next().and_then(|q| q.external_force.clone());
    if all.all(|q| q.external_force == first) {
        for q in splits.iter_mut().flat_map(|s| s.sequences.iter_mut()) {
            q.external_force = None;
        }
    }
    let [train, valid, test] = splits;
    Ok(LearnDataset {
        meta,
        train,
        valid,
        test,
    })
}

/// A member that differs from the first in what every trajectory of a dataset shares.
fn check_alike(
    first: &DatasetMeta,
    first_path: &Path,
    first_n: usize,
    this: &DatasetMeta,
    dir: &Path,
    n: usize,
) -> Result<(), DataError> {
    let differs = |key: &str, a: String, b: String| {
        Err(DataError::Format {
            path: dir.join(METADATA),
            reason: format!(
                "`{key}` is {b}, but {} has {a}: the trajectories of a dataset share it",
                first_path.display()
            ),
        })
    };
    if n != first_n && this.dim == first.dim {
        return differs("n_particles", first_n.to_string(), n.to_string());
    }
    if let Some((key, a, b)) = first.scene_difference(this, 1e-12) {
        return differs(key, a, b);
    }
    // the force's kind is shared (it decides the features); its values may be drawn
    let kind = |f: &Option<mrflow_graphs::BodyForce>| f.as_ref().map(std::mem::discriminant);
    if kind(&this.external_force) != kind(&first.external_force) {
        return differs(
            "body_force",
            format!("{:?}", first.external_force),
            format!("{:?}", this.external_force),
        );
    }
    Ok(())
}
