//! Integration tests through the real `momo-data` binary: exit codes, determinism, samples.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_momo-data"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("momo-data runs")
}

fn ok(args: &[&str]) -> Output {
    let out = run(args);
    assert!(
        out.status.success(),
        "momo-data {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every file under `dir`, relative, sorted.
fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
    }
    out.sort();
    out
}

fn assert_same_tree(a: &Path, b: &Path) {
    let (fa, fb) = (files(a), files(b));
    assert_eq!(
        fa,
        fb,
        "different file lists under {} and {}",
        a.display(),
        b.display()
    );
    for f in fa {
        let (x, y) = (
            std::fs::read(a.join(&f)).unwrap(),
            std::fs::read(b.join(&f)).unwrap(),
        );
        assert!(
            x == y,
            "{} differs between {} and {}",
            f.display(),
            a.display(),
            b.display()
        );
    }
}

#[test]
fn samples_regenerate_byte_for_byte() {
    let tmp = tempfile::tempdir().unwrap();
    let sets: [(&str, &[&str]); 2] = [
        (
            "aloha_jpeg",
            &[
                "--episodes",
                "1",
                "--image-size",
                "24x32",
                "--cameras",
                "cam_high",
                "--seed",
                "1",
            ],
        ),
        (
            "aloha_raw",
            &[
                "--tasks",
                "highfive",
                "--dof",
                "14",
                "--episodes",
                "1",
                "--image-size",
                "16x16",
                "--compress",
                "none",
                "--seed",
                "2",
            ],
        ),
    ];
    for (name, args) in sets {
        let out = tmp.path().join(name);
        let mut a = vec!["synth", "--out", out.to_str().unwrap()];
        a.extend_from_slice(args);
        ok(&a);
        assert_same_tree(&repo().join("samples").join(name), &out);
    }
}

#[test]
fn ingest_is_byte_identical_for_any_jobs() {
    let tmp = tempfile::tempdir().unwrap();
    let samples = repo().join("samples/aloha_jpeg");
    let s = samples.to_str().unwrap();
    let csv = samples.join("annotations.csv");
    let mut outs = Vec::new();
    for jobs in ["1", "2", "3"] {
        let out = tmp.path().join(format!("ds{jobs}"));
        ok(&[
            "ingest",
            s,
            "--annotations",
            csv.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--jobs",
            jobs,
            "--image-size",
            "12x16",
        ]);
        outs.push(out);
    }
    assert_same_tree(&outs[0], &outs[1]);
    assert_same_tree(&outs[0], &outs[2]);
    let v = ok(&["validate", outs[0].to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&v.stdout).contains("ok"));
}

#[test]
fn existing_output_needs_force_and_is_left_alone() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("ds");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "mine").unwrap();
    let s = repo().join("samples/aloha_raw");
    let r = run(&[
        "ingest",
        s.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(1));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("already exists") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("keep.txt")).unwrap(),
        "mine"
    );
    ok(&[
        "ingest",
        s.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--force",
    ]);
    assert!(!out.join("keep.txt").exists() && out.join("momo.json").exists());
    // No staging directory is left behind.
    let leftovers: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn usage_errors_exit_2_and_data_errors_exit_1() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x");
    let r = run(&["synth", "--out", out.to_str().unwrap(), "--dof", "5"]);
    assert_eq!(
        r.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let r = run(&["ingest", "--out", out.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    // s is checked where it is parsed, with one message, for both commands that take it
    for cmd in ["synth", "rollout"] {
        let r = run(&[
            cmd,
            "--out",
            out.to_str().unwrap(),
            "--mode-scaler",
            "0.1,1.5",
        ]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{cmd}: {err}");
        assert!(
            err.contains("\"1.5\" is not a number in [0, 1]"),
            "{cmd}: {err}"
        );
    }
    // --json is global: accepted before the subcommand too (after it, as every other test)
    let r = run(&["--json", "validate", out.to_str().unwrap()]);
    assert_eq!(
        r.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let notes = tmp.path().join("notes.hdf5");
    std::fs::write(&notes, "just text").unwrap();
    let r = run(&[
        "ingest",
        notes.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert!(!out.exists());
}

#[test]
fn schemas_are_current() {
    ok(&[
        "schemas",
        "--out",
        repo().join("schemas").to_str().unwrap(),
        "--check",
    ]);
}

#[test]
fn inspect_reports_every_kind_of_path() {
    let tmp = tempfile::tempdir().unwrap();
    let ep = repo().join("samples/aloha_raw/highfive/mode_a/episode_0.hdf5");
    let v: serde_json::Value =
        serde_json::from_slice(&ok(&["inspect", ep.to_str().unwrap(), "--json"]).stdout).unwrap();
    assert_eq!(v["kind"], "aloha_episode");
    assert_eq!(v["episode"]["dof"], 14);
    let out = tmp.path().join("ds");
    let s = repo().join("samples/aloha_jpeg");
    ok(&[
        "ingest",
        s.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let v: serde_json::Value =
        serde_json::from_slice(&ok(&["inspect", out.to_str().unwrap(), "--json"]).stdout).unwrap();
    assert_eq!(v["episodes"], 10);
    assert_eq!(v["coverage"]["single_mode"]["push"], "B");
    let rm = out.join("robomimic.hdf5");
    let v: serde_json::Value =
        serde_json::from_slice(&ok(&["inspect", rm.to_str().unwrap(), "--json"]).stdout).unwrap();
    assert_eq!(v["demos"], 10);
    assert!(v["filter_keys"]["highfive_mode_a"].as_u64() == Some(1));
    let text = String::from_utf8_lossy(&ok(&["inspect", rm.to_str().unwrap()]).stdout).into_owned();
    assert!(text.contains("filter_keys"), "{text}");
}

#[test]
fn an_interrupt_leaves_nothing_behind() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("rec");
    let mut child = bin()
        .args([
            "synth",
            "--out",
            out.to_str().unwrap(),
            "--episodes",
            "20",
            "--jobs",
            "1",
        ])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait until the staging directory exists, then interrupt.
    let staged = || {
        std::fs::read_dir(tmp.path()).unwrap().any(|e| {
            e.unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with(".rec.tmp")
        })
    };
    let t0 = std::time::Instant::now();
    while !staged() && t0.elapsed().as_secs() < 20 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(staged(), "synth never started writing");
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    assert!(!out.exists() && !staged(), "partial output left behind");
}
