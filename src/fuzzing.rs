//! Entry points for fuzzing the readers of untrusted input: the ALOHA HDF5 episode reader, the
//! annotations CSV, the pipeline TOML, and the two protocols with programs nobody here
//! controls — a policy's answers driving a real rollout, a trainer's event lines and the
//! artifacts they name (beside the CDR and `ros2msg` targets, which call `sources::mcap`
//! directly). Each takes arbitrary bytes and must return, never panic, hang or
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
    use crate::cli::Cli;
    if let Ok(p) = crate::pipeline::config::parse::<Cli>(&String::from_utf8_lossy(data)) {
        for s in &p.stages {
            let _ = s.parse::<Cli>(false);
        }
    }
}

/// A policy whose answers are a script of lines (what it would print on stdout), then the end
/// of its output.
struct ScriptPipe {
    lines: std::collections::VecDeque<String>,
}

impl crate::sim::external::Pipe for ScriptPipe {
    fn send(&mut self, _pieces: &[&[u8]]) -> std::io::Result<()> {
        Ok(())
    }
    fn recv(
        &mut self,
        _wait: std::time::Duration,
    ) -> Result<crate::child::Line, std::sync::mpsc::RecvTimeoutError> {
        Ok(match self.lines.pop_front() {
            Some(l) if l.len() > crate::child::MAX_LINE => crate::child::Line::TooLong,
            Some(l) => crate::child::Line::Text(l),
            None => crate::child::Line::End,
        })
    }
    fn exit_status(&mut self, _wait: std::time::Duration) -> Option<String> {
        self.lines.is_empty().then(|| "exit code 0".into())
    }
    fn stop(&mut self) {
        self.lines.clear();
    }
    fn tail(&self) -> String {
        String::new()
    }
}

/// Roll out with a policy whose answers are `data`'s lines: the first line's first byte picks
/// the options (episodes, batch, query rate), the rest answer `reset`, `observe` and
/// `observe_batch` in order. The rollout must end, successfully or with an error; never a
/// panic or a hang. Returns whether it succeeded.
pub fn policy_answers(data: &[u8]) -> bool {
    let text = String::from_utf8_lossy(data);
    let mut lines: std::collections::VecDeque<String> = text.lines().map(str::to_string).collect();
    let knob = lines
        .pop_front()
        .and_then(|l| l.bytes().next())
        .unwrap_or(0) as usize;
    let dir = scratch("rollout");
    let _ = std::fs::remove_dir_all(&dir);
    let args = [
        "momo-data".to_string(),
        "rollout".into(),
        "--tasks".into(),
        ["pick", "pick,push"][knob % 2].into(),
        "--mode-scaler".into(),
        "0.5".into(),
        "--episodes".into(),
        (1 + (knob / 2) % 2).to_string(),
        "--batch".into(),
        (1 + (knob / 4) % 3).to_string(),
        "--query-every".into(),
        (1 + (knob / 12) % 5).to_string(),
        "--duration".into(),
        "0.2".into(),
        "--no-images".into(),
        "--out".into(),
        dir.display().to_string(),
    ];
    let Ok(crate::cli::Command::Rollout(r)) =
        <crate::cli::Cli as clap::Parser>::try_parse_from(args).map(|c| c.command)
    else {
        return false;
    };
    let mut policy = crate::sim::external::External::over(
        "fuzz".into(),
        Box::new(ScriptPipe { lines }),
        std::time::Duration::from_secs(1),
    );
    let ok = crate::sim::roll_into(&r.options, &mut policy, &dir).is_ok();
    let _ = std::fs::remove_dir_all(&dir);
    ok
}

/// Take `data`'s lines as a trainer's stdout (events, logs, anything), then check the
/// artifacts its events named in a scratch run directory holding a few real files. Must
/// return a protocol error or the artifacts, never panic.
pub fn trainer_events(data: &[u8]) {
    let run = scratch("run");
    let _ = std::fs::remove_dir_all(&run);
    if std::fs::create_dir_all(run.join("checkpoint")).is_err() {
        return;
    }
    let _ = std::fs::write(run.join("metrics.json"), b"{\"loss\": 1}");
    let _ = std::fs::write(run.join("latents.parquet"), b"PAR1 not parquet");
    let _ = std::fs::write(run.join("codes.parquet"), data);
    let Ok(mut log) = crate::trainer::protocol::EventLog::create(&run) else {
        return;
    };
    for line in String::from_utf8_lossy(data).lines() {
        match crate::trainer::external::parse_line(line) {
            Ok(ev) => {
                if log.record(ev).is_err() {
                    return;
                }
            }
            Err(_) => return,
        }
    }
    log.finish();
    let _ = crate::trainer::artifacts::check_artifacts(&run, &log.artifacts);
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
            camera: crate::synth::CameraArgs {
                cameras: vec!["cam_high".into()],
                image_size: (8, 8),
                ..Default::default()
            },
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

    /// A random JSON number as a policy might print one: small, integer, huge, negative,
    /// fractional, overflowing, or not a number at all.
    fn number(rng: &mut Rng) -> String {
        match rng.next_u64() % 10 {
            0 => "1e400".into(),
            1 => "-3".into(),
            2 => "2.5".into(),
            3 => "null".into(),
            4 => "\"0.1\"".into(),
            5 => "[0]".into(),
            6 => format!("{}", rng.next_u64()),
            _ => format!("{:.4}", rng.normal() * 0.5),
        }
    }

    fn array(rng: &mut Rng, n: usize) -> String {
        let xs: Vec<String> = (0..n).map(|_| number(rng)).collect();
        format!("[{}]", xs.join(","))
    }

    /// A chunk object: rows of mostly 7 (sometimes 6 or 8) values, mostly numbers, maybe codes
    /// and latents of drifting lengths, maybe an episode_index.
    fn chunk_object(rng: &mut Rng, episode: Option<usize>) -> String {
        let rows = [0, 1, 5, 10, 12, 30][(rng.next_u64() % 6) as usize];
        let good = !rng.next_u64().is_multiple_of(3);
        let row = |rng: &mut Rng| {
            let n = if rng.next_u64().is_multiple_of(8) {
                6 + (rng.next_u64() % 3) as usize
            } else {
                7
            };
            if good {
                let xs: Vec<String> = (0..n)
                    .map(|_| format!("{:.4}", rng.normal() * 0.3))
                    .collect();
                format!("[{}]", xs.join(","))
            } else {
                array(rng, n)
            }
        };
        let rows: Vec<String> = (0..rows).map(|_| row(rng)).collect();
        let mut fields = vec![format!("\"actions\":[{}]", rows.join(","))];
        for k in ["codes_sp", "codes_te", "z_sp", "z_te"] {
            match rng.next_u64() % 4 {
                0 => {}
                1 => fields.push(format!("\"{k}\":null")),
                2 => {
                    let n = 2 + (rng.next_u64() % 2) as usize;
                    let xs: Vec<String> = (0..n).map(|i| i.to_string()).collect();
                    fields.push(format!("\"{k}\":[{}]", xs.join(",")));
                }
                _ => {
                    let n = (rng.next_u64() % 4) as usize;
                    fields.push(format!("\"{k}\":{}", array(rng, n)));
                }
            }
        }
        if let Some(e) = episode {
            fields.push(format!("\"episode_index\":{e}"));
        }
        format!("{{{}}}", fields.join(","))
    }

    /// One random answer line, of the kind a policy at this point would most likely send.
    fn answer(rng: &mut Rng) -> String {
        match rng.next_u64() % 12 {
            0..=2 => {
                let v = [
                    "",
                    ",\"protocol_version\":1",
                    ",\"protocol_version\":2",
                    ",\"protocol_version\":3",
                    ",\"protocol_version\":\"2\"",
                    ",\"protocol_version\":null",
                ][(rng.next_u64() % 6) as usize];
                format!("{{\"type\":\"ready\"{v}}}")
            }
            3..=6 => format!("{{\"type\":\"chunk\",{}", &chunk_object(rng, None)[1..]),
            7..=9 => {
                let n = (rng.next_u64() % 4) as usize;
                let first = (rng.next_u64() % 3) as usize;
                let chunks: Vec<String> =
                    (0..n).map(|i| chunk_object(rng, Some(first + i))).collect();
                format!(
                    "{{\"type\":\"chunk_batch\",\"chunks\":[{}]}}",
                    chunks.join(",")
                )
            }
            10 => [
                "",
                "hello",
                "{}",
                "{\"type\":7}",
                "{\"type\":\"close\"}",
                "[1,2]",
            ][(rng.next_u64() % 6) as usize]
                .into(),
            _ => "{\"type\":\"chunk\",\"actions\":[[0,-0.96,1.16,0,-0.3,0,0.1]]}".into(),
        }
    }

    /// The answers of a policy that follows the protocol for `policy_answers`' options from
    /// `knob` (v1 or v2), with each line replaced by a random one at rate `noise` in 1/100.
    fn well_behaved(rng: &mut Rng, knob: u8, v2: bool, noise: u64) -> Vec<String> {
        let k = knob as usize;
        let tasks = 1 + k % 2;
        let episodes = tasks * (1 + (k / 2) % 2);
        let batch = 1 + (k / 4) % 3;
        let every = 1 + (k / 12) % 5;
        let queries = 10usize.div_ceil(every);
        let row = "[0,-0.96,1.16,0,-0.3,0,0.1]";
        let rows = format!(
            "[{}]",
            vec![row; every + (rng.next_u64() % 3) as usize].join(",")
        );
        let mut out = Vec::new();
        let mut push = |line: String, rng: &mut Rng| {
            out.push(if rng.next_u64() % 100 < noise {
                answer(rng)
            } else {
                line
            })
        };
        if !v2 {
            for _ in 0..episodes {
                push("{\"type\":\"ready\"}".into(), rng);
                for _ in 0..queries {
                    push(
                        format!(
                            "{{\"type\":\"chunk\",\"actions\":{rows},\"codes_sp\":[1,2],\"codes_te\":[3]}}"
                        ),
                        rng,
                    );
                }
            }
            return out;
        }
        let eps: Vec<usize> = (0..episodes).collect();
        for group in eps.chunks(batch) {
            for _ in group {
                push("{\"type\":\"ready\",\"protocol_version\":2}".into(), rng);
            }
            for _ in 0..queries {
                let chunks: Vec<String> = group
                    .iter()
                    .map(|e| format!("{{\"episode_index\":{e},\"actions\":{rows},\"z_sp\":[0.5],\"z_te\":[1,2]}}"))
                    .collect();
                push(
                    format!(
                        "{{\"type\":\"chunk_batch\",\"chunks\":[{}]}}",
                        chunks.join(",")
                    ),
                    rng,
                );
            }
        }
        out
    }

    #[test]
    fn the_policy_protocol_survives_ten_thousand_random_policies() {
        // Valid JSON of the protocol's shapes with random contents: a third of the cases
        // random lines in random order, the others a policy that follows v1 or v2 with a
        // line now and then replaced by a random one, so the later states are reached too.
        // Every case ends (success or an error), never a panic.
        let mut rng = Rng::derive(11, "policy protocol");
        let (mut ok, n) = ([0usize; 3], 10_000);
        for case in 0..n {
            let knob = (rng.next_u64() % 64) as u8;
            let mode = (rng.next_u64() % 3) as usize;
            let mut script = vec![char::from(knob).to_string()];
            match mode {
                0 => {
                    let lines = 1 + (rng.next_u64() % 40) as usize;
                    script.extend((0..lines).map(|_| answer(&mut rng)));
                }
                m => script.extend(well_behaved(&mut rng, knob, m == 2, 2)),
            }
            let data = script.join("\n");
            let r = std::panic::catch_unwind(|| policy_answers(data.as_bytes()));
            assert!(r.is_ok(), "policy case {case} panicked:\n{data}");
            ok[mode] += r.unwrap() as usize;
        }
        eprintln!(
            "policy protocol: {n} cases; ran to the end: {} of the random, {} of the v1, {} of the v2",
            ok[0], ok[1], ok[2]
        );
        // the well-behaved ones mostly succeed, v1 and v2 alike
        assert!(ok[1] > 500 && ok[2] > 500, "{ok:?}");
    }

    #[test]
    fn a_scripted_expert_like_policy_runs_to_the_end() {
        // the fuzzer's driver is the real one: a v1 script of ready + good chunks succeeds
        let row = "[0,-0.96,1.16,0,-0.3,0,0.1]";
        let chunk = format!(
            "{{\"type\":\"chunk\",\"actions\":[{}]}}",
            [row; 10].join(",")
        );
        let mut script = vec!["\u{0}".to_string(), "{\"type\":\"ready\"}".into()];
        script.extend(std::iter::repeat_n(chunk, 10));
        assert!(policy_answers(script.join("\n").as_bytes()));
        assert!(!policy_answers(
            b"\0\n{\"type\":\"ready\"}\n{\"type\":\"chunk\",\"actions\":[[1e400]]}"
        ));
    }

    #[test]
    fn the_trainer_protocol_survives_ten_thousand_random_trainers() {
        let mut rng = Rng::derive(12, "trainer protocol");
        let paths = [
            "metrics.json",
            "latents.parquet",
            "codes.parquet",
            "../x",
            "/etc/passwd",
            "checkpoint",
            "missing.bin",
            "",
            "a/../../b",
            "checkpoint/../metrics.json",
        ];
        let kinds = [
            "latents",
            "codes",
            "metrics",
            "checkpoint",
            "other",
            "weights",
            "7",
        ];
        for case in 0..10_000 {
            let n = 1 + (rng.next_u64() % 8) as usize;
            let lines: Vec<String> = (0..n)
                .map(|_| match rng.next_u64() % 6 {
                    0 => format!("{{\"type\":\"progress\",\"step\":{},\"total\":{},\"metrics\":{{\"loss\":{}}}}}",
                                 number(&mut rng), number(&mut rng), number(&mut rng)),
                    1 | 2 => format!("{{\"type\":\"artifact\",\"kind\":\"{}\",\"path\":\"{}\"}}",
                                     kinds[(rng.next_u64() % 7) as usize], paths[(rng.next_u64() % 10) as usize]),
                    3 => format!("{{\"type\":\"log\",\"message\":{}}}", number(&mut rng)),
                    4 => "{\"step\":1}".into(),
                    _ => "training...".into(),
                })
                .collect();
            let data = lines.join("\n");
            let r = std::panic::catch_unwind(|| trainer_events(data.as_bytes()));
            assert!(r.is_ok(), "trainer case {case} panicked:\n{data}");
        }
    }
}
