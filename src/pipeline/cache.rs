//! `run`'s cache: content hashes of a stage's inputs (remembered by path, size and mtime so
//! unchanged files are not re-read) and the stage stamps in `<output>/.momo/<command>.json`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::UNIX_EPOCH;

use serde::{Deserialize, Serialize};

use crate::error::{Error, IoContext, Result};
use crate::fsutil::{sha256_bytes, sha256_file};

/// What a stage reads, for its stamp.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// One file, which must exist.
    File(PathBuf),
    /// A file, or every file under a directory, hashed when present.
    Optional(PathBuf),
    /// Every file under a directory (or one file), skipping `.momo/` stamps and
    /// `__pycache__/`.
    Tree(PathBuf),
    /// A dataset manifest without its `provenance` (later stages add records there without
    /// changing the data).
    Manifest(PathBuf),
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Entry {
    len: u64,
    mtime_ns: u128,
    sha256: String,
}

/// Remembered file hashes, `<workdir>/.momo/hash-cache.json`.
#[derive(Debug, Default)]
pub struct HashCache {
    path: PathBuf,
    entries: BTreeMap<String, Entry>,
    dirty: bool,
}

impl HashCache {
    /// Load the cache of `workdir` (empty if absent or unreadable: it is only a cache).
    pub fn load(workdir: &Path) -> HashCache {
        let path = workdir.join(crate::dataset::STAMPS).join("hash-cache.json");
        let entries = std::fs::read_to_string(&path)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default();
        HashCache {
            path,
            entries,
            dirty: false,
        }
    }

    /// Write the cache back if it changed.
    pub fn save(&self) -> Result<()> {
        if !self.dirty {
            return Ok(());
        }
        if let Some(dir) = self.path.parent() {
            std::fs::create_dir_all(dir).at(dir)?;
        }
        crate::fsutil::write_atomic(
            &self.path,
            serde_json::to_string(&self.entries)
                .expect("json")
                .as_bytes(),
        )
    }

    /// SHA-256 of a file, from the cache when its size and mtime are unchanged.
    pub fn file(&mut self, path: &Path) -> Result<String> {
        let md = std::fs::metadata(path).at(path)?;
        let mtime_ns = md
            .modified()
            .ok()
            .and_then(|t| t.duration_since(UNIX_EPOCH).ok())
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let key = std::path::absolute(path)
            .unwrap_or_else(|_| path.to_path_buf())
            .to_string_lossy()
            .into_owned();
        if let Some(e) = self.entries.get(&key)
            && e.len == md.len()
            && e.mtime_ns == mtime_ns
            && mtime_ns != 0
        {
            return Ok(e.sha256.clone());
        }
        let sha = sha256_file(path)?;
        self.entries.insert(
            key,
            Entry {
                len: md.len(),
                mtime_ns,
                sha256: sha.clone(),
            },
        );
        self.dirty = true;
        Ok(sha)
    }

    /// The hash of one input (`None` for an absent optional file).
    pub fn input(&mut self, input: &Input) -> Result<Option<String>> {
        match input {
            Input::File(p) => self.file(p).map(Some),
            Input::Optional(p) => {
                if p.is_file() {
                    self.file(p).map(Some)
                } else if p.is_dir() {
                    self.input(&Input::Tree(p.clone()))
                } else {
                    Ok(None)
                }
            }
            Input::Tree(p) => {
                if p.is_file() {
                    return self.file(p).map(Some);
                }
                let mut files = Vec::new();
                walk(p, p, &mut files)?;
                files.sort();
                let mut listing = String::new();
                for rel in files {
                    let h = self.file(&p.join(&rel))?;
                    listing.push_str(&format!("{rel}\t{h}\n"));
                }
                Ok(Some(sha256_bytes(listing.as_bytes())))
            }
            Input::Manifest(p) => {
                let dir_manifest = crate::dataset::Dataset::at(p).manifest_path();
                let p = if p.is_dir() { &dir_manifest } else { p };
                let text = std::fs::read_to_string(p).at(p)?;
                let mut v: serde_json::Value = serde_json::from_str(&text)
                    .map_err(|e| Error::input(p, "json", crate::error::Invalid::from_error(e)))?;
                if let Some(o) = v.as_object_mut() {
                    o.remove("provenance");
                }
                Ok(Some(sha256_bytes(
                    serde_json::to_string(&v).expect("json").as_bytes(),
                )))
            }
        }
    }
}

fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) -> Result<()> {
    for e in std::fs::read_dir(dir).at(dir)? {
        let e = e.at(dir)?;
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        // Stamps, staging, and Python's byte-code caches (written by running the code).
        if name == crate::dataset::STAMPS || name.contains(".tmp-") || name == "__pycache__" {
            continue;
        }
        if p.is_dir() {
            walk(root, &p, out)?;
        } else {
            out.push(crate::fsutil::relative_str(&p, root));
        }
    }
    Ok(())
}

/// `<output>/.momo/<command>.json`: what a stage ran with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stamp {
    pub stage: String,
    pub command: String,
    /// SHA-256 of the tool version, command, arguments and input hashes.
    pub key: String,
    pub args: Vec<String>,
    pub inputs: BTreeMap<String, Option<String>>,
    pub tool_version: String,
}

impl Stamp {
    /// The stamp a stage would have with these arguments and input hashes.
    pub fn compute(
        stage: &str,
        command: &str,
        args: &[String],
        inputs: BTreeMap<String, Option<String>>,
    ) -> Stamp {
        let tool_version = env!("CARGO_PKG_VERSION").to_string();
        let material = serde_json::json!({
            "tool_version": tool_version,
            "command": command,
            "args": args,
            "inputs": inputs,
        });
        Stamp {
            stage: stage.to_string(),
            command: command.to_string(),
            key: sha256_bytes(material.to_string().as_bytes()),
            args: args.to_vec(),
            inputs,
            tool_version,
        }
    }

    /// Read a stamp; `None` if absent or unreadable.
    pub fn read(path: &Path) -> Option<Stamp> {
        std::fs::read_to_string(path)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
    }

    /// Write the stamp.
    pub fn write(&self, path: &Path) -> Result<()> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).at(dir)?;
        }
        crate::fsutil::write_atomic(
            path,
            (serde_json::to_string_pretty(self).expect("json") + "\n").as_bytes(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trees_skip_stamps_and_see_changes() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("a.txt"), "1").unwrap();
        std::fs::create_dir_all(d.path().join("sub")).unwrap();
        std::fs::write(d.path().join("sub/b.txt"), "2").unwrap();
        let mut c = HashCache::load(d.path());
        let t = Input::Tree(d.path().to_path_buf());
        let h1 = c.input(&t).unwrap();
        std::fs::create_dir_all(d.path().join(".momo")).unwrap();
        std::fs::write(d.path().join(".momo/synth.json"), "{}").unwrap();
        assert_eq!(c.input(&t).unwrap(), h1);
        std::fs::write(d.path().join("sub/b.txt"), "22").unwrap();
        assert_ne!(c.input(&t).unwrap(), h1);
    }

    #[test]
    fn manifests_ignore_provenance() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("momo.json");
        std::fs::write(&p, r#"{"fps": 50, "provenance": []}"#).unwrap();
        let mut c = HashCache::default();
        let h = c.input(&Input::Manifest(p.clone())).unwrap();
        std::fs::write(&p, r#"{"fps": 50, "provenance": [{"stage": "features"}]}"#).unwrap();
        assert_eq!(c.input(&Input::Manifest(p.clone())).unwrap(), h);
        std::fs::write(&p, r#"{"fps": 30, "provenance": []}"#).unwrap();
        assert_ne!(c.input(&Input::Manifest(p)).unwrap(), h);
    }

    #[test]
    fn keys_change_with_arguments_and_inputs() {
        let i = |h: &str| {
            [("x".to_string(), Some(h.to_string()))]
                .into_iter()
                .collect()
        };
        let a = Stamp::compute("s", "features", &["d".into()], i("1"));
        let b = Stamp::compute(
            "s",
            "features",
            &["d".into(), "--stride".into(), "5".into()],
            i("1"),
        );
        let c = Stamp::compute("s", "features", &["d".into()], i("2"));
        assert_ne!(a.key, b.key);
        assert_ne!(a.key, c.key);
        assert_eq!(
            a.key,
            Stamp::compute("other", "features", &["d".into()], i("1")).key
        );
    }
}
