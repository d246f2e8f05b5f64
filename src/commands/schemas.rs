//! The JSON Schemas under `schemas/`, generated from the Rust types so code and schema cannot
//! drift (a test checks the committed files are current).

use std::path::Path;

use crate::error::{Error, IoContext, Result};

/// `(file name, schema)` of every generated schema.
pub fn all() -> Vec<(&'static str, serde_json::Value)> {
    vec![("momo.schema.json", crate::manifest::schema())]
}

/// Write the schemas into `dir`, or with `check` report which ones differ.
pub fn run(dir: &Path, check: bool) -> Result<Vec<String>> {
    let mut stale = Vec::new();
    std::fs::create_dir_all(dir).at(dir)?;
    for (name, schema) in all() {
        let path = dir.join(name);
        let text = serde_json::to_string_pretty(&schema).expect("json") + "\n";
        if check {
            if std::fs::read_to_string(&path).ok().as_deref() != Some(text.as_str()) {
                stale.push(path.display().to_string());
            }
        } else {
            crate::fsutil::write_atomic(&path, text.as_bytes())?;
        }
    }
    if check && !stale.is_empty() {
        return Err(Error::Many {
            summary: "schemas are out of date (run `cargo run -- schemas --out schemas`)".into(),
            list: stale,
        });
    }
    Ok(stale)
}
