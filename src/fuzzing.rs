//! Entry points for fuzzing the readers of untrusted input: the ALOHA HDF5 episode reader, the
//! annotations CSV and the pipeline TOML (beside the CDR and `ros2msg` targets, which call
//! `sources::mcap` directly). Each takes arbitrary bytes and must return, never panic, hang or
//! allocate without bound. The cargo-fuzz targets in `fuzz/` call these; so does a bounded,
//! seeded mutation run in `cargo test` (below), which CI runs on every change.

use std::path::{Path, PathBuf};

use crate::episode::{Annotation, Mode};
use crate::sources::aloha_hdf5::{self, ArmSelect, ReadOptions};

/// A scratch file for inputs the readers take by path: one per thread, reused.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("momo-fuzz-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let thread = format!("{:?}", std::thread::current().id())
        .chars()
        .filter(char::is_ascii_alphanumeric)
        .collect::<String>();
    dir.join(format!("{thread}-{name}"))
}

/// Read `data` as an ALOHA episode file: its structure, then the whole episode resized.
pub fn aloha_hdf5(data: &[u8]) {
    let path = scratch("episode.hdf5");
    if std::fs::write(&path, data).is_err() {
        return;
    }
    read_aloha(&path);
}

fn read_aloha(path: &Path) {
    if aloha_hdf5::info(path).is_err() {
        return;
    }
    let opts = ReadOptions {
        arm: ArmSelect::Both,
        cameras: None,
        image_size: Some((8, 8)),
        frames_per_read: 4,
    };
    let annotation = Annotation {
        task: "fuzz".into(),
        mode: Some(Mode::A),
        mode_scaler: 0.9,
        split: None,
        segment: None,
    };
    let _ = aloha_hdf5::read(path, &opts, "fuzz".into(), String::new(), annotation);
}

/// Read `data` as an annotations CSV (its episode paths resolve next to it).
pub fn annotations_csv(data: &[u8]) {
    let path = scratch("annotations.csv");
    if std::fs::write(&path, data).is_ok() {
        let _ = crate::annotations::CsvAnnotations::read(&path);
    }
}

/// Parse `data` as a pipeline file, and each stage's command line.
pub fn pipeline_toml(data: &[u8]) {
    if let Ok(p) = crate::pipeline::config::parse(&String::from_utf8_lossy(data)) {
        for s in &p.stages {
            let _ = s.parse(false);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// Mutate `seed` `n` times (bit flips, byte sets, cuts, duplicated runs, interesting
    /// values) and feed every mutant to `target`; a panic names the case that caused it.
    fn mutate_run(name: &str, seed: &[u8], n: usize, target: fn(&[u8])) {
        let mut rng = Rng::derive(7, name);
        let mut pick = |k: usize| (rng.next_u64() % k.max(1) as u64) as usize;
        for case in 0..n {
            let mut d = seed.to_vec();
            for _ in 0..1 + pick(4) {
                if d.is_empty() {
                    d.push(0);
                }
                let i = pick(d.len());
                match pick(6) {
                    0 => d[i] ^= 1 << pick(8),
                    1 => d[i] = [0, 0xff, 0x7f, 0x80, 1][pick(5)],
                    2 => d.truncate(i),
                    3 => {
                        let len = pick(16).min(d.len() - i);
                        let run: Vec<u8> = d[i..i + len].to_vec();
                        d.splice(i..i, run);
                    }
                    4 => {
                        // an interesting little-endian integer (sizes, offsets, lengths)
                        let v: u64 = [0, u64::MAX, 1 << 31, 1 << 40, 0xffff][pick(5)];
                        for (k, b) in v.to_le_bytes().iter().enumerate() {
                            if let Some(x) = d.get_mut(i + k) {
                                *x = *b;
                            }
                        }
                    }
                    _ => {
                        let j = pick(d.len());
                        d.swap(i, j);
                    }
                }
            }
            let r = std::panic::catch_unwind(|| target(&d));
            assert!(r.is_ok(), "{name}: mutant {case} panicked");
        }
    }

    fn aloha_seed() -> Vec<u8> {
        let dir = tempfile::tempdir().unwrap();
        let s = crate::synth::run(&crate::synth::SynthOptions {
            tasks: Some(vec!["pick".into()]),
            episodes: 1,
            dof: 14,
            cameras: vec!["cam_high".into()],
            image_size: (8, 8),
            duration: Some(0.2),
            ..crate::synth::SynthOptions::new(dir.path().join("rec"))
        })
        .unwrap();
        std::fs::read(s.out.join(&s.episodes[0].episode)).unwrap()
    }

    #[test]
    fn aloha_reader_survives_mutants() {
        mutate_run("aloha_hdf5", &aloha_seed(), 4000, aloha_hdf5);
    }

    #[test]
    fn annotations_csv_survives_mutants() {
        let seed = b"episode,task,mode,mode_scaler,split,segment_start,segment_end\n\
                     a.hdf5,pick,A,0.9,train,,\n# comment\nb.hdf5,wipe,mode_b,0.1,valid,10,90\n";
        mutate_run("annotations_csv", seed, 3000, annotations_csv);
    }

    #[test]
    fn pipeline_toml_survives_mutants() {
        let seed = include_bytes!("../pipelines/demo.toml");
        mutate_run("pipeline_toml", seed, 3000, pipeline_toml);
    }
}
