"""`momo-data train`: the built-in rvq tokenizer, the external-trainer protocol (the Python
example trainer round-trips through it), and failing trainers (non-zero exit, hang past
timeout_s, malformed artifact, broken protocol) — exit 1 with the cause, the run marked failed,
and `report` refusing the latents of a run that did not finish."""

import json
import os
import subprocess
import sys
import textwrap
import time

import h5py
import numpy as np
import pandas as pd
import polars as pl
import pyarrow.parquet as pq
import pytest
from sklearn.metrics import normalized_mutual_info_score

from conftest import BIN, ROOT, momo, wait_for_file

EXAMPLE = ROOT / "pipelines" / "trainers" / "example.toml"


def env_with_python():
    """PATH with this interpreter's directory first, so `python3` in a spec has numpy."""
    env = dict(os.environ)
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
    return env


def run(*args, check=True, env=None):
    p = subprocess.run([str(BIN), *map(str, args)], capture_output=True, text=True,
                       env=env or env_with_python())
    if check and p.returncode != 0:
        raise AssertionError(f"momo-data {args} exited {p.returncode}:\n{p.stderr}")
    return p


@pytest.fixture(scope="module")
def data(tmp_path_factory, bin_path):
    d = tmp_path_factory.mktemp("train")
    momo("synth", "--out", d / "rec", "--episodes", "3", "--duration", "12", "--no-images")
    momo("synth", "--out", d / "rrec", "--episodes", "1", "--duration", "12", "--no-images",
         "--mode-scaler", "0.1,0.9", "--seed", "5")
    momo("ingest", d / "rec", "--annotations", d / "rec" / "annotations.csv", "--out", d / "ds")
    momo("ingest", d / "rrec", "--annotations", d / "rrec" / "annotations.csv", "--out", d / "rds")
    momo("features", d / "ds")
    momo("pair-swaps", d / "ds")
    momo("train", d / "ds", "--trainer", "rvq", "--encode", d / "rds", "--out", d / "run",
         "--set", "iterations=6")
    return d


def manifest(ds):
    return json.loads((ds / "momo.json").read_text())


def test_rvq_latents_match_the_chunks_and_open_in_every_reader(data):
    chunks = pq.read_table(data / "ds" / "features" / "chunks.parquet").to_pandas()
    lat = pq.read_table(data / "run" / "latents.parquet").to_pandas()
    train = lat[lat.source == "train"].reset_index(drop=True)
    roll = lat[lat.source == "rollout"]
    # one train row per chunk, in chunk order, labelled as the chunk
    assert len(train) == len(chunks)
    assert (train.chunk_id.values == chunks.chunk_id.values).all()
    assert (train.episode_index.values == chunks.episode_index.values).all()
    assert (train.task.values == chunks.task.values).all()
    assert np.allclose(train.mode_scaler.values, chunks.mode_scaler.values)
    assert lat.id.is_unique
    # widths: K = 20 positions × J joints; C × J DCT coefficients; 4 levels per stream
    j = len(manifest(data / "ds")["joint_names"])
    assert {len(v) for v in lat.z_sp} == {20 * j}
    assert {len(v) for v in lat.z_te} == {16 * j}
    assert {len(v) for v in lat.codes_sp} == {4} and {len(v) for v in lat.codes_te} == {4}
    m = json.loads((data / "run" / "metrics.json").read_text())
    caps = [min(k, len(chunks)) for k in (64, 512, 512, 512)]
    assert [lv["k"] for lv in m["spatial"]["levels"]] == caps
    for s, col in (("spatial", "codes_sp"), ("temporal", "codes_te")):
        ks = [lv["k"] for lv in m[s]["levels"]]
        codes = np.stack(lat[col].values)
        assert (codes >= 0).all() and (codes < np.array(ks)).all()
        errs = [lv["relative_error"] for lv in m[s]["levels"]]
        assert all(a >= b for a, b in zip(errs, errs[1:])), errs
    # rollouts: every chunk of the eval dataset, encoded with the same codebooks
    rm = manifest(data / "rds")
    assert set(roll.episode_index) == {e["index"] for e in rm["episodes"]}
    assert len(roll) == m["rollout_chunks"] > 0
    # pandas / polars read the same table
    assert len(pl.read_parquet(data / "run" / "latents.parquet")) == len(lat)
    assert len(pd.read_parquet(data / "run" / "latents.parquet")) == len(lat)


def test_purity_summary_matches_sklearn_and_shows_the_paper_split(data):
    """Temporal codes separate modes better than spatial codes; spatial codes separate tasks
    better than temporal codes (level-1 codes, NMI as sklearn computes it)."""
    lat = pq.read_table(data / "run" / "latents.parquet").to_pandas()
    train = lat[lat.source == "train"]
    modes = {e["index"]: e["mode"] for e in manifest(data / "ds")["episodes"]}
    mode = train.episode_index.map(modes)
    m = json.loads((data / "run" / "metrics.json").read_text())
    for s, col in (("spatial", "codes_sp"), ("temporal", "codes_te")):
        c1 = [v[0] for v in train[col]]
        assert m[s]["task"]["nmi"] == pytest.approx(normalized_mutual_info_score(train.task, c1), abs=1e-12)
        assert m[s]["mode"]["nmi"] == pytest.approx(normalized_mutual_info_score(mode, c1), abs=1e-12)
    assert m["temporal"]["mode"]["nmi"] > m["spatial"]["mode"]["nmi"]
    assert m["spatial"]["task"]["nmi"] > m["temporal"]["task"]["nmi"]
    assert m["temporal_separates_modes_better"] and m["spatial_separates_tasks_better"]


def test_lloyd_matches_sklearn_from_the_same_start(tmp_path, bin_path):
    """The trainer's k-means (matrix-product assignment) against sklearn's Lloyd."""
    from sklearn.cluster import KMeans
    rng = np.random.default_rng(3)
    cases = []
    for n, d, k, it in ((300, 5, 7, 1), (500, 40, 32, 5), (257, 3, 3, 20), (1000, 12, 100, 8)):
        centres = rng.normal(0, 3, (max(2, k // 2), d))
        x = centres[rng.integers(0, len(centres), n)] + rng.normal(0, 1, (n, d))
        init = x[rng.choice(n, k, replace=False)]
        cases.append({"x": x.tolist(), "init": init.tolist(), "iterations": it})
    f = tmp_path / "cases.json"
    f.write_text(json.dumps(cases))
    got = json.loads(momo("stats", "kmeans", f).stdout)
    for c, g in zip(cases, got):
        km = KMeans(len(c["init"]), init=np.array(c["init"]), n_init=1, max_iter=c["iterations"],
                    tol=0, algorithm="lloyd").fit(np.array(c["x"]))
        assert np.abs(np.array(g["centroids"]) - km.cluster_centers_).max() < 1e-9
        assert (np.array(g["labels"]) == km.predict(np.array(c["x"]))).all()


def test_run_directory_protocol_files(data):
    run_dir = data / "run"
    rm = json.loads((run_dir / "manifest.json").read_text())
    import jsonschema
    jsonschema.validate(rm, json.loads((ROOT / "schemas" / "run_manifest.schema.json").read_text()))
    assert rm["trainer"]["name"] == "rvq"
    assert rm["features"]["chunks"].endswith("features/chunks.parquet")
    assert rm["features"]["swap_pairs"].endswith("swap_pairs.parquet")
    assert rm["encode"]["dir"] == str((data / "rds").resolve())
    assert rm["params"]["iterations"] == 6 and rm["params"]["spatial_levels"] == [64, 512, 512, 512]
    st = json.loads((run_dir / "status.json").read_text())
    jsonschema.validate(st, json.loads((ROOT / "schemas" / "run_status.schema.json").read_text()))
    assert st["state"] == "succeeded"
    kinds = {a["kind"] for a in st["artifacts"]}
    assert kinds == {"latents", "checkpoint", "metrics"}
    ev_schema = json.loads((ROOT / "schemas" / "trainer_event.schema.json").read_text())
    events = [json.loads(l) for l in (run_dir / "events.jsonl").read_text().splitlines()]
    for e in events:
        jsonschema.validate(e, ev_schema)
    assert events[-1]["type"] == "artifact"
    assert any(e["type"] == "progress" for e in events)
    info = json.loads(momo("inspect", run_dir, "--json").stdout)
    assert info["kind"] == "training_run" and info["state"] == "succeeded"
    assert info["events"]["artifact"] == 3 and info["params"]["iterations"] == 6


def test_rvq_is_deterministic_for_any_jobs(data, tmp_path):
    for j in ("1", "2"):
        momo("train", data / "ds", "--out", tmp_path / j, "--set", "iterations=3",
             "--set", "spatial_levels=16,32", "--set", "temporal_levels=16,32", "--jobs", j)
    for f in ("latents.parquet", "codebooks.json", "metrics.json", "events.jsonl", "status.json"):
        assert (tmp_path / "1" / f).read_bytes() == (tmp_path / "2" / f).read_bytes(), f


def test_report_consumes_rvq_latents(data, tmp_path):
    momo("report", data / "rds", "--train", data / "ds", "--latents", data / "run" / "latents.parquet",
         "--out", tmp_path / "rep", "--formats", "json")
    r = json.loads((tmp_path / "rep" / "report.json").read_text())
    streams = {p["stream"]: p for p in r["pca"]}
    assert set(streams) == {"z_sp", "z_te"}
    assert streams["z_te"]["n_rollout"] > 0


def test_example_python_trainer_round_trips(data, tmp_path):
    out = tmp_path / "ex"
    p = run("train", data / "ds", "--trainer", EXAMPLE, "--out", out, "--set", "codebook=8",
            "--json")
    summary = json.loads(p.stdout)
    assert summary["trainer"] == "example"
    assert {a["kind"] for a in summary["artifacts"]} == {"latents", "metrics"}
    rm = json.loads((out / "manifest.json").read_text())
    assert rm["params"] == {"pool": 20, "dim": 16, "codebook": 8, "iterations": 10}
    assert rm["trainer"]["command"] == ["python3", "example_trainer.py"]
    lat = pq.read_table(out / "latents.parquet").to_pandas()
    chunks = pq.read_table(data / "ds" / "features" / "chunks.parquet").to_pandas()
    assert len(lat) == len(chunks) and set(lat.task) == set(chunks.task)
    assert max(v[0] for v in lat.codes_sp) < 8
    events = [json.loads(l) for l in (out / "events.jsonl").read_text().splitlines()]
    assert [e["step"] for e in events if e["type"] == "progress"] == [10, 20]
    assert (out / "stderr.log").read_text().strip() == "example trainer done"
    # its latents feed the report like the built-in's
    momo("report", data / "rds", "--latents", out / "latents.parquet", "--out", tmp_path / "rep",
         "--formats", "json")


def spec(tmp_path, name, body, timeout=None, params=""):
    script = tmp_path / f"{name}.py"
    script.write_text(textwrap.dedent(body))
    lines = [f'name = "{name}"', f'command = ["python3", "{script.name}"]']
    if timeout:
        lines.append(f"timeout_s = {timeout}")
    lines.append("[params]\n" + params)
    path = tmp_path / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def assert_failed(data, tmp_path, spec_path, *needles, extra=()):
    out = tmp_path / ("run_" + spec_path.stem)
    p = run("train", data / "ds", "--trainer", spec_path, "--out", out, *extra, check=False)
    assert p.returncode == 1, (p.returncode, p.stderr)
    assert "panicked" not in p.stderr
    for n in needles:
        assert n in p.stderr, (n, p.stderr)
    st = json.loads((out / "status.json").read_text())
    assert st["state"] == "failed"
    assert st["cause"]
    info = json.loads(momo("inspect", out, "--json").stdout)
    assert info["state"] == "failed" and info["cause"] == st["cause"]
    # nothing that looks like a finished run: report refuses its latents
    if (out / "latents.parquet").exists():
        r = momo("report", data / "rds", "--latents", out / "latents.parquet", "--out",
                 tmp_path / ("rep_" + spec_path.stem), check=False)
        assert r.returncode == 1 and "did not finish" in r.stderr, r.stderr
    return p, st


def test_trainer_exiting_non_zero(data, tmp_path):
    s = spec(tmp_path, "crash", """
        import sys, json
        print(json.dumps({"type": "progress", "step": 1, "total": 3}), flush=True)
        print("loading the dataset", file=sys.stderr)
        print("Traceback: CUDA out of memory", file=sys.stderr)
        sys.exit(3)
    """)
    p, st = assert_failed(data, tmp_path, s, "exited with code 3", "CUDA out of memory")
    assert st["exit_code"] == 3
    assert "CUDA out of memory" in st["stderr_tail"]


def test_trainer_hanging_past_timeout(data, tmp_path):
    s = spec(tmp_path, "hang", """
        import json, time, subprocess, sys
        # a grandchild holding stdout open must not keep momo-data waiting
        subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
        print(json.dumps({"type": "log", "message": "starting"}), flush=True)
        time.sleep(60)
    """, timeout=1.5)
    t0 = time.time()
    p, st = assert_failed(data, tmp_path, s, "timed out after 1.5 s")
    assert time.time() - t0 < 15
    # --timeout overrides the spec
    t0 = time.time()
    assert_failed(data, tmp_path, s, "timed out after 0.5 s", extra=("--timeout", "0.5", "--force"))
    assert time.time() - t0 < 15


def test_ctrl_c_stops_the_trainer_and_marks_the_run_failed(data, tmp_path):
    import signal
    pidfile = tmp_path / "child.pid"
    s = spec(tmp_path, "slow", f"""
        import json, os, time
        open({str(pidfile)!r}, "w").write(str(os.getpid()))
        print(json.dumps({{"type": "log", "message": "working"}}), flush=True)
        time.sleep(60)
    """)
    out = tmp_path / "run_slow"
    proc = subprocess.Popen([str(BIN), "train", data / "ds", "--trainer", s, "--out", out],
                            stderr=subprocess.PIPE, text=True, env=env_with_python())
    assert wait_for_file(pidfile)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 130, err
    st = json.loads((out / "status.json").read_text())
    assert st["state"] == "failed" and "interrupted" in st["cause"]
    child = int(pidfile.read_text())
    time.sleep(0.2)
    with pytest.raises(ProcessLookupError):
        os.kill(child, 0)


def test_trainer_writing_a_malformed_artifact(data, tmp_path):
    s = spec(tmp_path, "badlat", """
        import json, os
        import pyarrow as pa, pyarrow.parquet as pq
        m = json.load(open(os.environ["MOMO_MANIFEST"]))
        t = pa.table({"id": ["a", "b"], "source": ["train", "train"], "task": ["pick", "pick"],
                      "mode_scaler": [0.9, 0.1],
                      "z_sp": pa.array([[1.0, 2.0], [1.0]], type=pa.list_(pa.float32()))})
        pq.write_table(t, os.path.join(m["output_dir"], "latents.parquet"))
        print(json.dumps({"type": "artifact", "kind": "latents", "path": "latents.parquet"}))
    """)
    assert_failed(data, tmp_path, s, "latents artifact latents.parquet", "width")
    s = spec(tmp_path, "missing", """
        import json
        print(json.dumps({"type": "artifact", "kind": "metrics", "path": "metrics.json"}))
    """)
    assert_failed(data, tmp_path, s, "not written")
    s = spec(tmp_path, "escape", """
        import json
        print(json.dumps({"type": "artifact", "kind": "other", "path": "../elsewhere"}))
    """)
    assert_failed(data, tmp_path, s, "outside the run directory")


def test_trainer_breaking_the_protocol(data, tmp_path):
    s = spec(tmp_path, "badevent", """
        import json
        print("plain text is kept as a log line")
        print(json.dumps({"type": "progress", "total": 3}))
    """)
    p, st = assert_failed(data, tmp_path, s, "stdout line 2", "step")
    events = [json.loads(l) for l in (tmp_path / "run_badevent" / "events.jsonl").read_text().splitlines()]
    assert events[0] == {"type": "log", "message": "plain text is kept as a log line", "stream": "stdout"}


def test_bad_specs_and_parameters(data, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('command = []\n')
    p = run("train", data / "ds", "--trainer", bad, "--out", tmp_path / "x", check=False)
    assert p.returncode == 1 and "command" in p.stderr and not (tmp_path / "x").exists()
    bad.write_text('comand = ["python3"]\n')
    p = run("train", data / "ds", "--trainer", bad, "--out", tmp_path / "x", check=False)
    assert p.returncode == 1 and "comand" in p.stderr
    p = run("train", data / "ds", "--trainer", EXAMPLE, "--set", "codebok=3", "--out", tmp_path / "x",
            check=False)
    assert p.returncode == 2 and "no parameter \"codebok\"" in p.stderr and "codebook" in p.stderr
    p = run("train", data / "ds", "--set", "iterations=fast", "--out", tmp_path / "x", check=False)
    assert p.returncode == 2 and "expected an integer" in p.stderr, p.stderr
    p = run("train", data / "ds", "--trainer", "torch", "--out", tmp_path / "x", check=False)
    assert p.returncode == 2 and "rvq" in p.stderr
    # an existing run is not overwritten without --force
    p = run("train", data / "ds", "--out", data / "run", check=False)
    assert p.returncode == 1 and "--force" in p.stderr
    # rvq needs features
    p = run("train", data / "rds", "--out", tmp_path / "y", check=False)
    assert p.returncode == 1 and "features" in p.stderr and not (tmp_path / "y").exists()
    assert not (tmp_path / "x").exists()
