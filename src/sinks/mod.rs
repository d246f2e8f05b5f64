//! Writers of dataset formats, each self-contained: Robomimic HDF5, LeRobot v3, and the
//! statistics LeRobot stores.

pub mod lerobot;
pub mod mp4;
pub mod quantiles;
pub mod robomimic;
pub mod stats;
pub mod video;

use crate::episode::Episode;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;

/// Properties of every Parquet file momo-data writes: snappy (as LeRobot writes), our
/// `created_by`, and dictionary encoding on `dictionary` columns only, or on all with `None`
/// (LeRobot's choice). On float columns a dictionary costs time and falls back to plain anyway.
pub fn parquet_properties(dictionary: Option<&[&str]>) -> WriterProperties {
    parquet_properties_with(dictionary, &[])
}

/// [`parquet_properties`], with the `uncompressed` leaf columns (dotted paths) left plain:
/// snappy gains nothing on dense floats such as DCT coefficients.
pub fn parquet_properties_with(
    dictionary: Option<&[&str]>,
    uncompressed: &[&str],
) -> WriterProperties {
    let mut b = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_created_by(format!("momo-data {}", env!("CARGO_PKG_VERSION")))
        .set_dictionary_enabled(dictionary.is_none());
    for c in dictionary.unwrap_or_default() {
        b = b.set_column_dictionary_enabled((*c).into(), true);
    }
    for c in uncompressed {
        let parts: Vec<String> = c.split('.').map(str::to_string).collect();
        b = b.set_column_compression(
            parquet::schema::types::ColumnPath::new(parts),
            Compression::UNCOMPRESSED,
        );
    }
    b.build()
}
use crate::error::{Error, Result};
use crate::manifest::{CameraEntry, KeyInfo};
use std::path::Path;

/// What every episode of a dataset must share: fixed by the first episode, checked for the rest.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Layout {
    pub fps: f64,
    pub joint_names: Vec<String>,
    pub has_qvel: bool,
    pub has_effort: bool,
    pub cameras: Vec<CameraEntry>,
}

impl Layout {
    /// The layout of `ep`.
    pub fn of(ep: &Episode, fps: f64, joint_names: Vec<String>) -> Layout {
        Layout {
            fps,
            joint_names,
            has_qvel: ep.qvel.is_some(),
            has_effort: ep.effort.is_some(),
            cameras: ep
                .cameras
                .iter()
                .map(|c| CameraEntry {
                    name: c.name.clone(),
                    height: c.height,
                    width: c.width,
                })
                .collect(),
        }
    }

    /// Check that `ep` (read from `path`) fits this layout.
    pub fn check(&self, ep: &Episode, path: &Path) -> Result<()> {
        let dof = self.joint_names.len();
        if ep.qpos.cols != dof {
            return Err(Error::input(
                path,
                "/observations/qpos",
                format!(
                    "width {} differs from the dataset's {dof} (set by the first episode)",
                    ep.qpos.cols
                ),
            ));
        }
        if ep.qvel.is_some() != self.has_qvel {
            return Err(Error::input(
                path,
                "/observations/qvel",
                "present in some episodes and missing in others",
            ));
        }
        if ep.effort.is_some() != self.has_effort {
            return Err(Error::input(
                path,
                "/observations/effort",
                "present in some episodes and missing in others",
            ));
        }
        let names: Vec<&str> = ep.cameras.iter().map(|c| c.name.as_str()).collect();
        let want: Vec<&str> = self.cameras.iter().map(|c| c.name.as_str()).collect();
        if names != want {
            return Err(Error::input(
                path,
                "/observations/images",
                format!(
                    "cameras {names:?} differ from the dataset's {want:?} (pass --cameras to choose)"
                ),
            ));
        }
        for (c, w) in ep.cameras.iter().zip(&self.cameras) {
            if (c.height, c.width) != (w.height, w.width) {
                return Err(Error::input(
                    path,
                    format!("/observations/images/{}", c.name),
                    format!(
                        "frames are {}x{} but earlier episodes' are {}x{} (pass --image-size to resize all)",
                        c.height, c.width, w.height, w.width
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Per-frame Robomimic keys and shapes.
    pub fn keys(&self) -> Vec<KeyInfo> {
        let dof = self.joint_names.len();
        let f32k = |name: &str| KeyInfo {
            name: name.into(),
            dtype: "float32".into(),
            shape: vec![dof],
        };
        let mut keys = vec![f32k("actions"), f32k("obs/qpos")];
        if self.has_qvel {
            keys.push(f32k("obs/qvel"));
        }
        if self.has_effort {
            keys.push(f32k("obs/effort"));
        }
        for c in &self.cameras {
            keys.push(KeyInfo {
                name: format!("obs/{}_image", c.name),
                dtype: "uint8".into(),
                shape: vec![c.height, c.width, 3],
            });
        }
        keys
    }
}
