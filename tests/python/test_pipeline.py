"""`momo-data run PIPELINE.toml`: the demo pipeline end to end, the cache (an immediate second
run does nothing; one changed parameter re-runs exactly the stages it affects), whole-file
validation with line numbers, --force STAGE, and refusing to overwrite foreign outputs."""

import json
import shutil
import sys
import textwrap
import time

import h5py
import pyarrow.parquet as pq
import pytest

from conftest import ROOT, momo

DEMO = ROOT / "pipelines" / "demo.toml"
STAGES = ["recordings", "rollout_recordings", "dataset", "rollouts", "features", "pairs",
          "tokenizer", "report"]


def run_pipeline(path, workdir, *extra, check=True):
    p = momo("run", path, "--workdir", workdir, "--json", *extra, check=check)
    return p, (json.loads(p.stdout) if p.returncode == 0 else None)


def fates(summary):
    return {s["name"]: s["status"] for s in summary["stages"]}


def ran(summary):
    return {s["name"] for s in summary["stages"] if s["status"] == "ran"}


@pytest.fixture(scope="module")
def demo(tmp_path_factory, bin_path):
    wd = tmp_path_factory.mktemp("demo")
    _, first = run_pipeline(DEMO, wd)
    return wd, first


def test_demo_pipeline_end_to_end(demo):
    wd, first = demo
    assert [s["name"] for s in first["stages"]] == STAGES
    assert ran(first) == set(STAGES)
    d = wd / "demo"
    momo("validate", d / "dataset")
    momo("validate", d / "rollouts")
    with h5py.File(d / "dataset" / "robomimic.hdf5") as f:
        assert len(f["data"]) == 30
    assert json.loads((d / "run" / "status.json").read_text())["state"] == "succeeded"
    rep = json.loads((d / "report" / "report.json").read_text())
    assert {p["stream"] for p in rep["pca"]} == {"z_sp", "z_te"}
    assert first["report"] == str(d / "report" / "index.html")
    assert (d / "report" / "index.html").is_file()
    # provenance of the pipeline stages in the datasets' momo.json
    prov = {r["stage"]: r for r in json.loads((d / "dataset" / "momo.json").read_text())["provenance"]}
    assert {"ingest", "features", "pair-swaps", "run:dataset", "run:features", "run:pairs"} <= set(prov)
    assert prov["run:features"]["parameters"]["pipeline"] == "demo"
    # the tokenizer's purity summary shows the paper's split on the demo data too
    m = json.loads((d / "run" / "metrics.json").read_text())
    assert m["temporal_separates_modes_better"] and m["spatial_separates_tasks_better"]
    # stage stamps
    for stamp in ("recordings/.momo/synth.json", "dataset/.momo/ingest.json",
                  "dataset/.momo/features.json", "dataset/.momo/pair-swaps.json",
                  "run/.momo/train.json", "report/.momo/report.json"):
        assert (d / stamp).is_file(), stamp


def test_second_run_does_nothing_in_under_a_second(demo):
    wd, _ = demo
    before = {p: p.stat().st_mtime_ns for p in (wd / "demo").rglob("*") if p.is_file()}
    t0 = time.time()
    _, again = run_pipeline(DEMO, wd)
    wall = time.time() - t0
    assert set(fates(again).values()) == {"skipped"}
    # The bar (measured here ~0.01 s): the check hashes nothing it has hashed before.
    assert wall < 1.0, wall
    after = {p: p.stat().st_mtime_ns for p in (wd / "demo").rglob("*") if p.is_file()}
    assert before == after


def copy_demo(demo, tmp_path, edit):
    """The demo's workdir and pipeline copied, with `edit` applied to the file's text."""
    wd, _ = demo
    w = tmp_path / "wd"
    shutil.copytree(wd, w, symlinks=True)
    text = DEMO.read_text()
    new = edit(text)
    assert new != text
    path = tmp_path / "p.toml"
    path.write_text(new)
    return w, path


@pytest.mark.parametrize("edit,expected", [
    # a features parameter: features and everything downstream of the chunks
    (lambda t: t.replace("stride = 10", "stride = 20"), {"features", "pairs", "tokenizer", "report"}),
    # a report parameter: the report only
    (lambda t: t.replace('out = "demo/report"', 'out = "demo/report"\npca_solver = "exact"'), {"report"}),
    # the rollouts' seed: the rollouts, their encoding and the report; not the training side
    (lambda t: t.replace("seed = 7", "seed = 8"), {"rollout_recordings", "rollouts", "tokenizer", "report"}),
    # the tokenizer: train and report
    (lambda t: t.replace("iterations = 8", "iterations = 7"), {"tokenizer", "report"}),
])
def test_one_changed_parameter_reruns_exactly_the_affected_stages(demo, tmp_path, edit, expected):
    w, path = copy_demo(demo, tmp_path, edit)
    _, dry = run_pipeline(path, w, "--dry-run")
    assert {s["name"] for s in dry["stages"] if s["status"] == "would-run"} == expected
    _, s = run_pipeline(path, w)
    assert ran(s) == expected, fates(s)
    _, again = run_pipeline(path, w)
    assert ran(again) == set()


def test_force_reruns_a_stage_and_identical_outputs_stop_there(demo, tmp_path):
    w, path = copy_demo(demo, tmp_path, lambda t: t + "\n")
    _, s = run_pipeline(path, w, "--force", "features")
    # features ran; its bytes did not change, so what reads the chunks is up to date —
    # except pair-swaps, whose table `features --force` removes with the old features.
    assert ran(s) == {"features", "pairs"}, fates(s)
    p, _ = run_pipeline(path, w, "--force", "nosuch", check=False)
    assert p.returncode == 2 and "no such stage" in p.stderr


def test_a_deleted_output_is_rebuilt(demo, tmp_path):
    w, path = copy_demo(demo, tmp_path, lambda t: t + "\n")
    (w / "demo" / "run" / "latents.parquet").unlink()
    (w / "demo" / "run" / "status.json").unlink()
    _, s = run_pipeline(path, w)
    assert ran(s) == {"tokenizer"}, fates(s)
    assert pq.read_table(w / "demo" / "run" / "latents.parquet").num_rows > 0


def test_whole_file_validated_with_line_numbers_before_anything_runs(tmp_path, bin_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("""[pipeline]
name = "bad"

[stage.rec]
run = "synth"
out = "rec"
episodes = "three"

[stage.ds]
run = "ingest"
inputs = ["@recs"]
out = "ds"
fps = 50.0
fpz = 30

[stage.feat]
run = "features"
dataset = "@ds"
force = true

[stage.x]
run = "validate"
""")
    p = momo("run", bad, "--workdir", tmp_path / "wd", check=False)
    assert p.returncode == 1
    err = p.stderr
    for needle in ("line 11:", "unknown stage \"recs\"", "line 14:", "fpz", "line 19:", "force",
                   "line 21:", "not a stage command",
                   # the one stage without structural problems has its command line checked too
                   "line 7:", "invalid value 'three'"):
        assert needle in err, (needle, err)
    assert not (tmp_path / "wd" / "rec").exists()
    # an invalid file (or --force naming no stage) does not even create the workdir
    assert not (tmp_path / "wd").exists()
    p = momo("run", DEMO, "--workdir", tmp_path / "wd2", "--force", "nosuch", check=False)
    assert p.returncode == 2 and "no such stage" in p.stderr
    assert not (tmp_path / "wd2").exists()
    # once the structure is right, the command lines are checked too (line of the stage)
    bad.write_text('[stage.rec]\nrun = "synth"\nout = "rec"\nepisodes = "three"\n')
    p = momo("run", bad, "--workdir", tmp_path / "wd", check=False)
    assert p.returncode == 1 and "line 4:" in p.stderr and "episodes" in p.stderr
    bad.write_text('[stage.a]\nrun = "synth"\nout = \n')
    p = momo("run", bad, "--check", check=False)
    assert p.returncode == 1 and "line 3:" in p.stderr
    p = momo("run", DEMO, "--check", "--json")
    assert {s["status"] for s in json.loads(p.stdout)["stages"]} == {"checked"}


def test_existing_outputs_not_from_a_pipeline_are_not_overwritten(tmp_path, bin_path):
    wd = tmp_path / "wd"
    momo("synth", "--out", wd / "demo" / "recordings", "--episodes", "1", "--no-images")
    p = momo("run", DEMO, "--workdir", wd, check=False)
    assert p.returncode == 1
    assert "demo/recordings exists but was not written by a pipeline" in p.stderr
    assert "--force recordings" in p.stderr
    assert not (wd / "demo" / "dataset").exists()


def test_mcap_topics_mapped_in_the_pipeline_file(tmp_path, bin_path):
    """Issue MCAP: topic roles set in a pipeline's ingest stage (an inline table → --topic)."""
    p = tmp_path / "mcap.toml"
    p.write_text("""
[stage.bags]
run = "synth"
out = "bags"
format = "mcap"
episodes = 1
tasks = ["pick"]
image_size = "24x32"
duration = 3.0

[stage.ds]
run = "ingest"
inputs = ["@bags"]
out = "ds"
cameras = ["front"]
topic = { "camera.front" = "/cam_left_wrist/camera/color/image_rect_raw/compressed" }
""")
    _, s = run_pipeline(p, tmp_path / "wd")
    assert ran(s) == {"bags", "ds"}
    m = json.loads((tmp_path / "wd" / "ds" / "momo.json").read_text())
    assert [c["name"] for c in m["cameras"]] == ["front"]
    topics = [t["topic"] for t in m["episodes"][0]["recording"]["topics"]]
    assert "/cam_left_wrist/camera/color/image_rect_raw/compressed" in topics


def test_a_failing_stage_stops_the_pipeline_and_a_fixed_one_resumes(demo, tmp_path):
    w, _ = copy_demo(demo, tmp_path, lambda t: t + "\n")
    script = tmp_path / "t.py"
    script.write_text("import sys\nprint('no GPU here', file=sys.stderr)\nsys.exit(4)\n")
    spec = tmp_path / "t.toml"
    spec.write_text(f'command = ["{sys.executable}", "{script}"]\n')
    text = DEMO.read_text().replace('trainer = "rvq"', f'trainer = "{spec}"')
    text = text.replace('set = { iterations = 8 }\n', '')
    path = tmp_path / "ext.toml"
    path.write_text(text)
    p, _ = run_pipeline(path, w, check=False)
    assert p.returncode == 1
    assert 'stage "tokenizer"' in p.stderr and "exited with code 4" in p.stderr and "no GPU here" in p.stderr
    assert json.loads((w / "demo" / "run" / "status.json").read_text())["state"] == "failed"
    # the upstream stages stay done; a fixed trainer replaces the failed run
    script.write_text(textwrap.dedent("""
        import json, os, shutil
        m = json.load(open(os.environ["MOMO_MANIFEST"]))
        src = os.path.join(os.path.dirname(m["dataset"]["dir"]), "run_rvq_latents.parquet")
        shutil.copy(src, os.path.join(m["output_dir"], "latents.parquet"))
        print(json.dumps({"type": "artifact", "kind": "latents", "path": "latents.parquet"}))
    """))
    shutil.copy(demo[0] / "demo" / "run" / "latents.parquet", w / "demo" / "run_rvq_latents.parquet")
    _, s = run_pipeline(path, w)
    # the new run's latents are byte-identical to those the report last read: it stays done
    assert ran(s) == {"tokenizer"}, fates(s)
    assert json.loads((w / "demo" / "run" / "status.json").read_text())["state"] == "succeeded"


def test_two_pipelines_in_one_workdir_keep_their_own_interrupted_stages(tmp_path, bin_path):
    """Two pipelines sharing a workdir and stage names (as momo.toml and expert.toml share
    `rollouts`): one's failed stage stays marked interrupted while the other runs its
    same-named stage from scratch, and the other's finishing does not clear the first's mark."""
    script = tmp_path / "t.py"
    script.write_text("import sys\nprint('no GPU here', file=sys.stderr)\nsys.exit(4)\n")
    spec = tmp_path / "t.toml"
    spec.write_text(f'command = ["{sys.executable}", "{script}"]\n')
    # both start with a synth stage `rec` and an ingest of it; only `one` goes on to train
    head = """
[stage.rec]
run = "synth"
out = "{p}/rec"
episodes = 1
tasks = ["pick"]
no_images = true
duration = 3.0

[stage.{ingest}]
run = "ingest"
inputs = ["@rec"]
annotations = "@rec/annotations.csv"
out = "{p}/{ingest}"
formats = ["robomimic"]
"""
    one = tmp_path / "one.toml"
    one.write_text(head.format(p="one", ingest="data") + f"""
[stage.feat]
run = "features"
dataset = "@data"

[stage.ds]
run = "train"
dataset = "@feat"
trainer = "{spec}"
out = "one/run"
""")
    two = tmp_path / "two.toml"
    two.write_text(head.format(p="two", ingest="ds"))
    wd = tmp_path / "wd"
    p, _ = run_pipeline(one, wd, check=False)
    assert p.returncode == 1 and "exited with code 4" in p.stderr
    _, s = run_pipeline(two, wd)
    assert {x["name"]: x["reason"] for x in s["stages"]} == {"rec": "new", "ds": "new"}
    p, _ = run_pipeline(one, wd, check=False)
    assert p.returncode == 1
    assert "ds (train): running (interrupted last time)" in p.stderr, p.stderr


def test_the_whole_demo_is_byte_identical_for_any_jobs(tmp_path, bin_path):
    for j in ("1", "2"):
        momo("run", DEMO, "--workdir", tmp_path / j, "--jobs", j)
    files = sorted(p.relative_to(tmp_path / "1") for p in (tmp_path / "1" / "demo").rglob("*") if p.is_file())
    assert len(files) > 50
    differ = [str(f) for f in files if (tmp_path / "1" / f).read_bytes() != (tmp_path / "2" / f).read_bytes()]
    # the run manifest names its absolute paths; nothing else may differ
    assert differ == ["demo/run/manifest.json"], differ
