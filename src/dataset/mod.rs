//! The dataset directory: the one place that names its files. Every stage reaches a file of
//! the directory through [`Dataset`] (or the relative names below, for provenance records),
//! so a file is renamed or moved here, once. The modules own their file's reader:
//! [`robomimic`] the demos of `robomimic.hdf5`; `momo.json` is [`crate::manifest`]'s, and
//! [`Dataset::record_stage`] is how a later stage adds its provenance to it.
//!
//! ```text
//! DATASET/
//!   momo.json              manifest (crate::manifest)
//!   robomimic.hdf5         written by sinks::robomimic, read through dataset::robomimic
//!   robomimic/part-K.hdf5  after `merge --adopt`: the parts' files robomimic.hdf5 links to
//!   lerobot/               written by sinks::lerobot (file names: dataset::lerobot)
//!   features/              chunks.parquet + features.hdf5 (dataset::features),
//!                          swap_pairs.parquet + swap_pairs.hdf5 (pair-swaps)
//!   .momo/                 pipeline stamps
//! ```

pub mod features;
pub mod lerobot;
pub mod parquet;
pub mod robomimic;
pub mod swap_pairs;
pub mod tables;

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::manifest::{Manifest, StageRecord};
pub use robomimic::Demos;

/// `momo.json`.
pub const MANIFEST: &str = "momo.json";
/// `robomimic.hdf5`.
pub const ROBOMIMIC: &str = "robomimic.hdf5";
/// `robomimic/`: the parts' Robomimic files an adopted dataset's demos link to.
pub const ROBOMIMIC_PARTS: &str = "robomimic";
/// `lerobot/`.
pub const LEROBOT: &str = "lerobot";
/// `features/`: what `features` and `pair-swaps` add.
pub const FEATURES: &str = "features";
/// `features/chunks.parquet`, relative to `features/`.
pub const CHUNKS: &str = "chunks.parquet";
/// `features/features.hdf5`, relative to `features/`.
pub const FEATURE_ARRAYS: &str = "features.hdf5";
/// `features/swap_pairs.parquet`, relative to `features/`.
pub const SWAP_PAIRS: &str = "swap_pairs.parquet";
/// `features/swap_pairs.hdf5`, relative to `features/`.
pub const SWAP_PAIR_ARRAYS: &str = "swap_pairs.hdf5";
/// The hidden directory of stage stamps (in a dataset and in every other stage output).
pub const STAMPS: &str = ".momo";

/// Names of the dataset's files relative to its root, as provenance records list inputs.
pub mod rel {
    /// `robomimic.hdf5`.
    pub const ROBOMIMIC: &str = super::ROBOMIMIC;
    /// `features/chunks.parquet`.
    pub const CHUNKS: &str = "features/chunks.parquet";
}

/// A dataset directory (it need not exist yet): where each of its files lives.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Dataset {
    root: PathBuf,
}

impl Dataset {
    /// The dataset at `root`.
    pub fn at(root: impl AsRef<Path>) -> Self {
        Dataset {
            root: root.as_ref().to_path_buf(),
        }
    }

    /// The directory itself.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// `momo.json`.
    pub fn manifest_path(&self) -> PathBuf {
        self.root.join(MANIFEST)
    }

    /// `robomimic.hdf5`.
    pub fn robomimic(&self) -> PathBuf {
        self.root.join(ROBOMIMIC)
    }

    /// `robomimic/` (an adopted dataset's part files).
    pub fn robomimic_parts(&self) -> PathBuf {
        self.root.join(ROBOMIMIC_PARTS)
    }

    /// `lerobot/`.
    pub fn lerobot(&self) -> PathBuf {
        self.root.join(LEROBOT)
    }

    /// `features/`.
    pub fn features_dir(&self) -> PathBuf {
        self.root.join(FEATURES)
    }

    /// `features/chunks.parquet`.
    pub fn chunks(&self) -> PathBuf {
        self.features_dir().join(CHUNKS)
    }

    /// `features/features.hdf5`.
    pub fn feature_arrays(&self) -> PathBuf {
        self.features_dir().join(FEATURE_ARRAYS)
    }

    /// `features/swap_pairs.parquet`.
    pub fn swap_pairs(&self) -> PathBuf {
        self.features_dir().join(SWAP_PAIRS)
    }

    /// `features/swap_pairs.hdf5`.
    pub fn swap_pair_arrays(&self) -> PathBuf {
        self.features_dir().join(SWAP_PAIR_ARRAYS)
    }

    /// Whether `dir` looks like a dataset (it has a `momo.json`).
    pub fn is_dataset(dir: &Path) -> bool {
        dir.join(MANIFEST).is_file()
    }

    /// Read `momo.json`.
    pub fn read_manifest(&self) -> Result<Manifest> {
        Manifest::read(&self.manifest_path())
    }

    /// The manifest and the demos of the Robomimic file (what every stage after ingest reads).
    pub fn open_demos(&self) -> Result<(Manifest, Demos)> {
        let manifest = self.read_manifest()?;
        let rm = self.robomimic();
        if !rm.is_file() {
            return Err(Error::input(
                &rm,
                "file",
                "missing: features reads the Robomimic file (ingest with --formats robomimic)",
            ));
        }
        Ok((manifest, Demos::open(&rm)?))
    }

    /// Replace (or add) the provenance record of `record.stage` and rewrite `momo.json`
    /// atomically.
    pub fn record_stage(&self, mut manifest: Manifest, record: StageRecord) -> Result<()> {
        manifest.provenance.retain(|r| r.stage != record.stage);
        manifest.provenance.push(record);
        crate::fsutil::write_atomic(
            &self.manifest_path(),
            (serde_json::to_string_pretty(&manifest).expect("json") + "\n").as_bytes(),
        )
    }
}

/// `<dir>/.momo/<name>.json`: the stamp a pipeline stage leaves in its output.
pub fn stamp_path(dir: &Path, name: &str) -> PathBuf {
    dir.join(STAMPS).join(format!("{name}.json"))
}
