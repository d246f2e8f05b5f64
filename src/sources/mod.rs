//! Readers of recordings: one module per format, each implementing [`Source`], and the
//! [`SOURCES`] registry that discovery, `ingest` and `inspect` go through. A new recording
//! format is one module implementing [`Source`] and one line in [`SOURCES`].

pub mod aloha_hdf5;
pub mod mcap;

use std::path::{Path, PathBuf};

use crate::annotations::MetaAnnotation;
use crate::episode::{Annotation, Episode};
use crate::error::{Error, IoContext, Result};
use crate::fsutil::relative_str;

/// How recordings are read (what the ingest options say of them).
#[derive(Debug, Clone)]
pub struct SourceOptions {
    pub read: aloha_hdf5::ReadOptions,
    pub mcap: mcap::McapOptions,
}

/// `[start, end]` stamps (ns) of one part of a recording that splits at its gaps.
pub type StampRange = (i64, i64);

/// A recording format.
pub trait Source: Sync {
    /// The format's name (`inspect`'s `kind` of a recording).
    fn name(&self) -> &'static str;

    /// File endings (lower case, no dot) taken as this format's recordings.
    fn extensions(&self) -> &'static [&'static str];

    /// Whether `path` is this format's: by its ending, so a directory walk declines foreign
    /// files without opening them.
    fn probe(&self, path: &Path) -> bool {
        path.extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| self.extensions().contains(&e.to_ascii_lowercase().as_str()))
    }

    /// Whether a file's first bytes are this format's (for a file named on the command line
    /// whose ending no source claims).
    fn sniff(&self, _head: &[u8]) -> bool {
        false
    }

    /// The annotation the recording carries itself, if the format has one.
    fn self_annotation(&self, _path: &Path) -> Result<Option<MetaAnnotation>> {
        Ok(None)
    }

    /// The parts a recording splits into at its gaps (kept, and too short to keep), for
    /// `--split-at-gaps`; `None` when the format has no gaps to split at.
    fn split_parts(
        &self,
        _path: &Path,
        _opts: &SourceOptions,
        _min_s: f64,
    ) -> Result<Option<(Vec<StampRange>, Vec<StampRange>)>> {
        Ok(None)
    }

    /// Read one recording (or one part of it) into an episode.
    fn read(
        &self,
        path: &Path,
        window: Option<StampRange>,
        opts: &SourceOptions,
        source: String,
        annotation: Annotation,
    ) -> Result<Episode>;

    /// The frames [`Source::read`] would give `path` (or its `window`), found without decoding
    /// images: what `momo-data plan` numbers frames by. By default, a full read.
    fn frames(
        &self,
        path: &Path,
        window: Option<StampRange>,
        opts: &SourceOptions,
    ) -> Result<usize> {
        let annotation = Annotation {
            task: String::new(),
            mode: None,
            mode_scaler: 0.5,
            split: None,
            segment: None,
        };
        Ok(self
            .read(path, window, opts, String::new(), annotation)?
            .len())
    }

    /// `inspect`'s summary of one recording.
    fn inspect(&self, path: &Path) -> Result<serde_json::Value>;
}

/// Every recording format momo-data reads.
pub static SOURCES: &[&dyn Source] = &[&aloha_hdf5::AlohaHdf5, &mcap::Mcap];

/// The source that reads `path`, from `sources`.
pub fn source_in(sources: &[&'static dyn Source], path: &Path) -> Option<&'static dyn Source> {
    sources.iter().copied().find(|s| s.probe(path))
}

/// The source that reads `path`: by its ending, else (a file named on the command line) by
/// its first bytes.
pub fn source_for(path: &Path) -> Result<&'static dyn Source> {
    if let Some(s) = source_in(SOURCES, path) {
        return Ok(s);
    }
    let mut head = [0u8; 8];
    let n = std::fs::File::open(path)
        .and_then(|mut f| std::io::Read::read(&mut f, &mut head))
        .at(path)?;
    SOURCES
        .iter()
        .copied()
        .find(|s| s.sniff(&head[..n]))
        .ok_or_else(|| {
            Error::input(
                path,
                "file",
                format!("not a recording (expected {})", endings(SOURCES)),
            )
        })
}

fn endings(sources: &[&dyn Source]) -> String {
    sources
        .iter()
        .flat_map(|s| s.extensions())
        .map(|e| format!(".{e}"))
        .collect::<Vec<_>>()
        .join(" / ")
}

/// An input file found on the command line or under an input directory.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct InputFile {
    /// The name the dataset records (relative to its input directory, or as given).
    pub name: String,
    pub path: PathBuf,
}

fn walk(
    sources: &[&'static dyn Source],
    dir: &Path,
    root: &Path,
    out: &mut Vec<InputFile>,
) -> Result<()> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .at(dir)?
        .map(|e| e.map(|e| e.path()))
        .collect::<std::io::Result<_>>()
        .at(dir)?;
    entries.sort();
    for p in entries {
        let hidden = p
            .file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with('.'));
        if hidden {
            continue;
        }
        if p.is_dir() {
            walk(sources, &p, root, out)?;
        } else if source_in(sources, &p).is_some() {
            out.push(InputFile {
                name: relative_str(&p, root),
                path: p,
            });
        }
    }
    Ok(())
}

/// Expand inputs (files, or directories walked recursively) into recording files, sorted by
/// name so that `demo_N` numbering is stable.
pub fn discover(inputs: &[PathBuf]) -> Result<Vec<InputFile>> {
    discover_in(SOURCES, inputs)
}

/// [`discover`] over the formats `sources`.
pub fn discover_in(sources: &[&'static dyn Source], inputs: &[PathBuf]) -> Result<Vec<InputFile>> {
    let mut out = Vec::new();
    for input in inputs {
        let meta = std::fs::metadata(input).at(input)?;
        if meta.is_dir() {
            let before = out.len();
            walk(sources, input, input, &mut out)?;
            if out.len() == before {
                return Err(Error::input(
                    input,
                    "directory",
                    format!("contains no {} recordings", endings(sources)),
                ));
            }
        } else {
            out.push(InputFile {
                name: relative_str(input, Path::new("")),
                path: input.clone(),
            });
        }
    }
    out.sort();
    for w in out.windows(2) {
        if w[0].name == w[1].name {
            return Err(Error::Usage(format!(
                "two inputs have the same name {:?} ({} and {}); pass their common parent directory instead",
                w[0].name,
                w[0].path.display(),
                w[1].path.display()
            )));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::{Matrix, Mode};

    /// A toy format, to show what a new source takes: this impl and one registry entry. Its
    /// file is `T J` then T × J joint values, whitespace-separated.
    struct Toy;

    impl Source for Toy {
        fn name(&self) -> &'static str {
            "toy"
        }

        fn extensions(&self) -> &'static [&'static str] {
            &["toyrec"]
        }

        fn read(
            &self,
            path: &Path,
            _window: Option<StampRange>,
            _opts: &SourceOptions,
            source: String,
            annotation: Annotation,
        ) -> Result<Episode> {
            let text = std::fs::read_to_string(path).at(path)?;
            let v: Vec<f32> = text
                .split_whitespace()
                .map(|x| {
                    x.parse()
                        .map_err(|_| Error::input(path, "values", "not a number"))
                })
                .collect::<Result<_>>()?;
            let (t, j) = (v[0] as usize, v[1] as usize);
            let m = Matrix::new(t, j, v[2..].to_vec());
            Ok(Episode {
                source,
                source_sha256: crate::fsutil::sha256_bytes(text.as_bytes()),
                annotation,
                qpos: m.clone(),
                qvel: None,
                effort: None,
                action: m,
                cameras: vec![],
                recording: None,
            })
        }

        fn inspect(&self, path: &Path) -> Result<serde_json::Value> {
            Ok(serde_json::json!({"kind": self.name(), "path": path}))
        }
    }

    #[test]
    fn a_new_source_is_one_impl_and_one_registry_line() {
        let registry: &[&'static dyn Source] = &[&aloha_hdf5::AlohaHdf5, &mcap::Mcap, &Toy];
        let dir = tempfile::tempdir().unwrap();
        let rec = dir.path().join("pick").join("mode_a");
        std::fs::create_dir_all(&rec).unwrap();
        std::fs::write(rec.join("e.toyrec"), "2 7\n0 1 2 3 4 5 6\n6 5 4 3 2 1 0\n").unwrap();
        std::fs::write(rec.join("notes.txt"), "ignored").unwrap();
        let found = discover_in(registry, &[dir.path().to_path_buf()]).unwrap();
        assert_eq!(found.len(), 1);
        assert_eq!(found[0].name, "pick/mode_a/e.toyrec");
        let src = source_in(registry, &found[0].path).unwrap();
        assert_eq!(src.name(), "toy");
        // without the registry line, the file is not a recording
        assert!(discover_in(SOURCES, &[dir.path().to_path_buf()]).is_err());
        let opts = SourceOptions {
            read: aloha_hdf5::ReadOptions {
                arm: aloha_hdf5::ArmSelect::Both,
                cameras: None,
                image_size: None,
                frames_per_read: 1,
            },
            mcap: mcap::McapOptions {
                fps: 50.0,
                max_gap: 0.25,
                topics: Default::default(),
                cameras: None,
                resize_to: None,
                window: None,
                stamps_only: false,
            },
        };
        let a = Annotation {
            task: "pick".into(),
            mode: Some(Mode::A),
            mode_scaler: 0.9,
            split: None,
            segment: None,
        };
        let ep = src
            .read(&found[0].path, None, &opts, found[0].name.clone(), a)
            .unwrap();
        assert_eq!(ep.len(), 2);
    }

    #[test]
    fn the_registry_covers_every_recording_ending_once() {
        let mut all: Vec<&str> = SOURCES
            .iter()
            .flat_map(|s| s.extensions())
            .copied()
            .collect();
        all.sort();
        assert_eq!(all, ["h5", "hdf5", "mcap"]);
        assert!(source_for(Path::new("x.MCAP")).is_ok_and(|s| s.name() == "mcap"));
        assert!(source_for(Path::new("missing.txt")).is_err());
        // a file named on the command line is recognized by its first bytes too
        let dir = tempfile::tempdir().unwrap();
        let odd = dir.path().join("episode.data");
        std::fs::write(&odd, b"\x89HDF\r\n\x1a\n rest").unwrap();
        assert_eq!(source_for(&odd).unwrap().name(), "aloha_episode");
        std::fs::write(&odd, b"not a recording").unwrap();
        assert!(source_for(&odd).is_err());
    }
}
