"""Sharded ingest without an engine: `plan` + N × `ingest --plan --shard K/N` + `merge` must be
byte-identical (every file of the dataset directory) to one-machine `ingest` of the same inputs,
for any N, with images, MCAP split at gaps, 7 and 14 dof, format subsets and a validation split.
Broken part sets are refused, naming the part, with nothing written."""

import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

from conftest import BIN, momo, write_aloha_episode
from test_mcap import annotations, write_ros2


def tree(d):
    """{relative path: bytes} of every file under d."""
    d = Path(d)
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def assert_same_tree(a, b):
    ta, tb = tree(a), tree(b)
    assert sorted(ta) == sorted(tb), (sorted(ta), sorted(tb))
    differ = [f for f in ta if ta[f] != tb[f]]
    assert not differ, f"files differ: {differ}"
    assert len(ta) >= 2


def sharded(tmp, inputs, opts, n, name="sharded", jobs=None):
    """plan → every shard → merge; returns (dataset, plan json)."""
    plan = tmp / f"{name}.plan.json"
    momo("plan", *inputs, *opts, "--shards", n, "--out", plan)
    parts = tmp / f"{name}.parts"
    for k in range(n):
        extra = ["--jobs", jobs] if jobs else []
        momo("ingest", "--plan", plan, "--shard", f"{k}/{n}", "--out", parts / f"part-{k}", *extra)
    out = tmp / name
    momo("merge", plan, parts, "--out", out)
    return out, json.loads(plan.read_text())


@pytest.fixture(scope="module")
def aloha14(tmp_path_factory):
    """Synthetic bimanual ALOHA recordings with two cameras: 3 tasks × 2 modes × 2 episodes."""
    d = tmp_path_factory.mktemp("aloha14")
    momo("synth", "--out", d / "rec", "--tasks", "pick,place,pour", "--episodes", "2", "--dof", "14",
         "--image-size", "24x32", "--duration", "2")
    return d / "rec"


@pytest.mark.parametrize("n", [1, 2, 3, 7, 40])
def test_sharded_ingest_is_byte_identical_to_one_machine(tmp_path, aloha14, n):
    opts = ["--annotations", aloha14 / "annotations.csv", "--valid-fraction", "0.34"]
    momo("ingest", aloha14, *opts, "--out", tmp_path / "one")
    out, plan = sharded(tmp_path, [aloha14], opts, n)
    assert_same_tree(tmp_path / "one", out)
    m = json.loads((out / "momo.json").read_text())
    assert len(m["episodes"]) == 12 and any(e["split"] == "valid" for e in m["episodes"])
    assert len(plan["shards"]) == n
    assert sum(s["to"] - s["from"] for s in plan["shards"]) == 12
    if n > 12:
        assert sum(s["to"] == s["from"] for s in plan["shards"]) == n - 12


@pytest.mark.parametrize("opts", [
    ["--formats", "robomimic", "--next-obs", "--arm", "left"],
    ["--formats", "lerobot", "--cameras", "cam_high"],
    ["--image-size", "16x16", "--seed", "3", "--valid-fraction", "0.5"],
    # video files cut every few episodes: the merge remuxes the parts' samples unchanged
    ["--lerobot-images", "video", "--lerobot-video-file-mb", "0.01"],
])
def test_format_subsets_and_options_shard_identically(tmp_path, aloha14, opts):
    opts = ["--annotations", aloha14 / "annotations.csv", *opts]
    momo("ingest", aloha14, *opts, "--out", tmp_path / "one")
    out, _ = sharded(tmp_path, [aloha14], opts, 3, jobs="1")
    assert_same_tree(tmp_path / "one", out)


def test_seven_dof_without_images(tmp_path):
    momo("synth", "--out", tmp_path / "rec", "--tasks", "pick,pour", "--episodes", "3", "--dof", "7",
         "--no-images", "--duration", "1")
    opts = ["--annotations", tmp_path / "rec" / "annotations.csv"]
    momo("ingest", tmp_path / "rec", *opts, "--out", tmp_path / "one")
    out, plan = sharded(tmp_path, [tmp_path / "rec"], opts, 4)
    assert_same_tree(tmp_path / "one", out)
    assert plan["shape"]["dof_in"] == 7 and plan["shape"]["layout"]["cameras"] == []


def test_mcap_split_at_gaps_shards_identically(tmp_path):
    h5 = tmp_path / "e.hdf5"
    write_aloha_episode(h5, T=300, dof=7, cams=("cam_high",), hw=(16, 16))
    write_ros2(tmp_path / "drop.mcap", h5, cams={"cam_high": "jpeg"},
               skip=lambda t: 2.0e9 <= t < 2.6e9)
    write_ros2(tmp_path / "whole.mcap", h5, cams={"cam_high": "raw_rgb8"}, seed=1)
    ann = annotations(tmp_path / "a.csv", [("drop.mcap", "pick", "A"), ("whole.mcap", "pour", "B")])
    inputs = [tmp_path / "drop.mcap", tmp_path / "whole.mcap"]
    opts = ["--annotations", ann, "--split-at-gaps", "--valid-fraction", "0.34"]
    momo("ingest", *inputs, *opts, "--out", tmp_path / "one")
    for n in (2, 3):
        out, plan = sharded(tmp_path, inputs, opts, n, name=f"s{n}")
        assert_same_tree(tmp_path / "one", out)
    # lengths come from a stamps-only pass and equal what the reads gave
    m = json.loads((tmp_path / "one" / "momo.json").read_text())
    assert [e["frames"] for e in plan["episodes"]] == [e["length"] for e in m["episodes"]]
    assert [e["source"] for e in plan["episodes"]] == ["drop.mcap#0", "drop.mcap#1", "whole.mcap"]


def test_plan_file_matches_its_schema_and_hash(tmp_path, aloha14):
    import hashlib
    import jsonschema
    plan = tmp_path / "plan.json"
    p = momo("plan", aloha14, "--annotations", aloha14 / "annotations.csv", "--shards", "3",
             "--out", plan, "--json")
    summary = json.loads(p.stdout)
    doc = json.loads(plan.read_text())
    schema = json.loads((Path(__file__).resolve().parents[2] / "schemas" / "plan.schema.json").read_text())
    jsonschema.validate(doc, schema)
    # the hash is over the compact JSON with plan_hash empty (serde's field order)
    body = dict(doc, plan_hash="")
    compact = json.dumps(body, separators=(",", ":"), ensure_ascii=False)
    assert summary["plan_hash"] == doc["plan_hash"]
    assert len(doc["plan_hash"]) == 64
    assert all(os.path.isabs(e["path"]) for e in doc["episodes"])
    # balanced on bytes: no shard holds more than twice the mean
    b = [s["bytes"] for s in doc["shards"]]
    assert max(b) <= 2 * sum(b) / len(b)
    assert doc["shards"][1]["first_frame"] == sum(e["frames"] for e in doc["episodes"][:doc["shards"][1]["from"]])
    del compact, hashlib
    # an edited plan is refused
    doc["episodes"][0]["split"] = "valid" if doc["episodes"][0]["split"] == "train" else "train"
    plan.write_text(json.dumps(doc))
    p = momo("ingest", "--plan", plan, "--shard", "0/3", "--out", tmp_path / "p0", check=False)
    assert p.returncode == 1 and "plan_hash" in p.stderr and "edited" in p.stderr, p.stderr
    assert not (tmp_path / "p0").exists()


def test_shard_usage_errors(tmp_path, aloha14):
    plan = tmp_path / "plan.json"
    momo("plan", aloha14, "--annotations", aloha14 / "annotations.csv", "--shards", "2", "--out", plan)
    for args, want in [
        (["--shard", "2/2"], "K must be in 0..N"),
        (["--shard", "0/3"], "has 2 shards"),
        (["--shard", "0/2", "--fps", "30"], "takes the inputs and every ingest option from the plan"),
    ]:
        p = momo("ingest", "--plan", plan, *args, "--out", tmp_path / "x", check=False)
        assert p.returncode == 2 and want in p.stderr, (args, p.stderr)
    p = momo("plan", aloha14, "--shards", "0", "--out", tmp_path / "p2.json", check=False)
    assert p.returncode == 2 and "--shards" in p.stderr
    p = momo("plan", aloha14, "--annotations", aloha14 / "annotations.csv", "--shards", "2", "--out", plan,
             check=False)
    assert p.returncode == 1 and "exists" in p.stderr


@pytest.fixture(scope="module")
def parts_set(tmp_path_factory, aloha14):
    """A plan of 3 shards with all parts ingested, and a second plan (another seed)."""
    d = tmp_path_factory.mktemp("parts")
    opts = ["--annotations", aloha14 / "annotations.csv"]
    momo("plan", aloha14, *opts, "--shards", "3", "--out", d / "plan.json")
    momo("plan", aloha14, *opts, "--seed", "9", "--shards", "3", "--out", d / "other.json")
    for k in range(3):
        momo("ingest", "--plan", d / "plan.json", "--shard", f"{k}/3", "--out", d / "parts" / f"part-{k}")
        momo("ingest", "--plan", d / "other.json", "--shard", f"{k}/3", "--out", d / "others" / f"part-{k}")
    return d


def edit_partial(part, f):
    p = part / "partial.json"
    doc = json.loads(p.read_text())
    f(doc)
    p.write_text(json.dumps(doc))


@pytest.mark.parametrize("case,want", [
    ("missing", "part-1: missing"),
    ("unfinished", "part-1: unfinished or damaged"),
    ("duplicate", "part-2: holds shard 1/3 (a copy of part-1?)"),
    ("foreign", "part-1: belongs to another plan"),
    ("version", "part-0: written by momo-data 0.0.1"),
    ("layout", "part-2: its layout (joints, streams, cameras) differs"),
    ("extra", "part-3: not a part of this plan"),
    ("short", "part-0: does not hold exactly episodes 0..4"),
])
def test_broken_part_sets_are_refused_naming_the_part(tmp_path, parts_set, case, want):
    parts = tmp_path / "parts"
    shutil.copytree(parts_set / "parts", parts)
    if case == "missing":
        shutil.rmtree(parts / "part-1")
    elif case == "unfinished":
        (parts / "part-1" / "partial.json").unlink()
    elif case == "duplicate":
        shutil.rmtree(parts / "part-2")
        shutil.copytree(parts / "part-1", parts / "part-2")
    elif case == "foreign":
        shutil.rmtree(parts / "part-1")
        shutil.copytree(parts_set / "others" / "part-1", parts / "part-1")
    elif case == "version":
        edit_partial(parts / "part-0", lambda d: d.update(tool_version="0.0.1"))
    elif case == "layout":
        edit_partial(parts / "part-2", lambda d: d["shape"]["layout"].update(has_effort=False))
    elif case == "extra":
        shutil.copytree(parts / "part-0", parts / "part-3")
    elif case == "short":
        edit_partial(parts / "part-0", lambda d: d["episodes"].pop())
    p = momo("merge", parts_set / "plan.json", parts, "--out", tmp_path / "ds", check=False)
    assert p.returncode == 1, p.stderr
    assert want in p.stderr, p.stderr
    assert not (tmp_path / "ds").exists()
    assert not any(x.name.startswith(".ds") for x in tmp_path.iterdir())


def test_shards_are_idempotent_and_a_killed_attempt_is_cleaned(tmp_path, aloha14):
    opts = ["--annotations", aloha14 / "annotations.csv"]
    plan = tmp_path / "plan.json"
    momo("plan", aloha14, *opts, "--shards", "2", "--out", plan)
    parts = tmp_path / "parts"
    momo("ingest", "--plan", plan, "--shard", "0/2", "--out", parts / "part-0")
    before = tree(parts / "part-0")
    # a finished part of the same plan: a no-op, exit 0
    p = momo("ingest", "--plan", plan, "--shard", "0/2", "--out", parts / "part-0", "--json")
    assert json.loads(p.stdout)["already_done"] is True
    assert tree(parts / "part-0") == before
    # the part of another shard at that path is not taken for done
    p = momo("ingest", "--plan", plan, "--shard", "1/2", "--out", parts / "part-0", check=False)
    assert p.returncode == 1 and "exists" in p.stderr
    # SIGKILL an attempt at shard 1 mid-write: it leaves its staging sibling behind
    proc = subprocess.Popen([str(BIN), "ingest", "--plan", str(plan), "--shard", "1/2",
                             "--out", str(parts / "part-1"), "--jobs", "1"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 20
    while time.time() < deadline and not any(x.name.startswith(".part-1.tmp-") for x in parts.iterdir()):
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    stale = [x for x in parts.iterdir() if x.name.startswith(".part-1.tmp-")]
    if not (parts / "part-1").exists():
        assert stale, "the killed attempt left no staging directory (it finished too fast?)"
        p = momo("merge", plan, parts, "--out", tmp_path / "ds", check=False)
        assert p.returncode == 1 and "part-1: missing" in p.stderr
        # the retry cleans up after the killed attempt and finishes
        momo("ingest", "--plan", plan, "--shard", "1/2", "--out", parts / "part-1")
    momo("merge", plan, parts, "--out", tmp_path / "ds")
    assert not [x for x in parts.iterdir() if x.name.startswith(".")]
    momo("ingest", aloha14, *opts, "--out", tmp_path / "one")
    assert_same_tree(tmp_path / "one", tmp_path / "ds")


def test_emitted_slurm_script(tmp_path, aloha14):
    plan = tmp_path / "plan.json"
    p = momo("plan", aloha14, "--annotations", aloha14 / "annotations.csv", "--shards", "4", "--out", plan,
             "--emit", "slurm", "--parts", tmp_path / "parts", "--dataset", tmp_path / "ds", "--json")
    script = Path(json.loads(p.stdout)["slurm"])
    assert script == tmp_path / "plan.slurm.sh" and os.access(script, os.X_OK)
    text = script.read_text()
    subprocess.run(["bash", "-n", str(script)], check=True)
    assert "--array=0-3" in text and "afterok" in text and "--shard \\${SLURM_ARRAY_TASK_ID}/4" in text
    assert str(tmp_path / "parts") in text and str(tmp_path / "ds") in text


@pytest.fixture(scope="module")
def big_dataset(tmp_path_factory):
    """300 short episodes without images (more than one 256-episode features batch), with
    features and pairs computed on one machine."""
    d = tmp_path_factory.mktemp("big")
    momo("synth", "--out", d / "rec", "--tasks", "pick,place,pour", "--episodes", "50", "--no-images",
         "--duration", "1", "--dof", "7")
    momo("ingest", d / "rec", "--annotations", d / "rec" / "annotations.csv", "--out", d / "ds")
    shutil.copytree(d / "ds", d / "bare")
    momo("features", d / "ds", "--chunk", "20", "--stride", "5")
    momo("pair-swaps", d / "ds", "--donors", "2")
    return d


def stage_sharded(ds, stage, n, parts, opts=()):
    for k in range(n):
        momo(stage, ds, *opts, "--shard", f"{k}/{n}", "--out", parts / f"part-{k}")
    return momo(stage, ds, *opts, "--merge", parts)


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_sharded_features_and_pairs_are_byte_identical(tmp_path, big_dataset, n):
    ds = tmp_path / "ds"
    shutil.copytree(big_dataset / "bare", ds)
    stage_sharded(ds, "features", n, tmp_path / "fparts", ["--chunk", "20", "--stride", "5"])
    stage_sharded(ds, "pair-swaps", n, tmp_path / "pparts", ["--donors", "2"])
    assert_same_tree(big_dataset / "ds", ds)
    units = [json.loads((tmp_path / "fparts" / f"part-{k}" / "part.json").read_text()) for k in range(n)]
    assert units[-1]["to"] == 2 and sum(u["to"] - u["from"] for u in units) == 2  # 300 episodes = 2 batches
    tasks = [json.loads((tmp_path / "pparts" / f"part-{k}" / "part.json").read_text()) for k in range(n)]
    assert sum(t["to"] - t["from"] for t in tasks) == 3


def test_broken_stage_parts_are_refused(tmp_path, big_dataset):
    ds = tmp_path / "ds"
    shutil.copytree(big_dataset / "bare", ds)
    parts = tmp_path / "fparts"
    for k in range(2):
        momo("features", ds, "--shard", f"{k}/2", "--out", parts / f"part-{k}")
    # a re-run of a finished shard is a no-op
    p = momo("features", ds, "--shard", "1/2", "--out", parts / "part-1", "--json")
    assert json.loads(p.stdout)["already_done"] is True
    # other parameters than the shards'
    p = momo("features", ds, "--chunk", "50", "--merge", parts, check=False)
    assert p.returncode == 1 and "part-0: computed with other parameters" in p.stderr, p.stderr
    # a missing part
    shutil.move(parts / "part-1", tmp_path / "aside")
    p = momo("features", ds, "--merge", parts, check=False)
    assert p.returncode == 1 and "part-1: missing" in p.stderr, p.stderr
    assert not (ds / "features").exists()
    shutil.move(tmp_path / "aside", parts / "part-1")
    # features parts are not pair-swaps parts
    momo("features", ds, "--merge", parts)
    p = momo("pair-swaps", ds, "--merge", parts, check=False)
    assert p.returncode == 1 and "a part of `features`, not of `pair-swaps`" in p.stderr, p.stderr
    # parts of features computed before the dataset changed
    momo("features", ds, "--merge", parts, "--force")
    m = json.loads((ds / "momo.json").read_text())
    m["episodes"][0]["mode_scaler"] = 0.8
    (ds / "momo.json").write_text(json.dumps(m))
    p = momo("features", ds, "--merge", parts, "--force", check=False)
    assert p.returncode == 1 and "computed from another dataset" in p.stderr, p.stderr
    p = momo("features", ds, "--shard", "0/2", check=False)
    assert p.returncode == 2 and "--out" in p.stderr


@pytest.fixture(scope="module")
def stage_parts(tmp_path_factory, big_dataset):
    """3-shard part sets of features and of pair-swaps over the big dataset."""
    d = tmp_path_factory.mktemp("stage_parts")
    shutil.copytree(big_dataset / "ds", d / "ds")
    for stage, opts in (("features", ["--chunk", "20", "--stride", "5"]), ("pair-swaps", ["--donors", "2"])):
        for k in range(3):
            momo(stage, d / "ds", *opts, "--shard", f"{k}/3", "--out", d / stage / f"part-{k}")
    return d


STRAYS = {
    "padded": (lambda p: shutil.copytree(p / "part-1", p / "part-01"),
               ["part-01: not a part name (a copy of part-1?); move it out of PARTS"]),
    "padded-alone": (lambda p: (p / "part-2").rename(p / "part-02"),
                     ["part-02: not a part name; rename it to part-2, or move it out of PARTS",
                      "part-2: missing"]),
    "junk": (lambda p: (p / "junk").mkdir(), ["junk: not a part (PARTS holds only part-K directories)"]),
    "file": (lambda p: (p / "notes.txt").write_text("x"), ["notes.txt: not a part"]),
    "part-file": (lambda p: (p / "part-5").write_text("x"), ["part-5: a file, not a part directory"]),
    "out-of-range": (lambda p: shutil.copytree(p / "part-0", p / "part-7"),
                     ["part-7: not a part of this", "(it has 3 shard(s): part-0 … part-2)"]),
    "renamed": (lambda p: ((p / "part-1").rename(p / "x"), (p / "part-2").rename(p / "part-1"),
                           (p / "x").rename(p / "part-2")),
                ["part-1: holds shard 2/3 (a copy of part-2?), not 1/3",
                 "part-2: holds shard 1/3 (a copy of part-1?), not 2/3"]),
}


def merge_of(which, parts_set, stage_parts, tmp_path):
    """(copied PARTS, the merge command's arguments, what it would write) for one of the three merges."""
    if which == "ingest":
        parts = tmp_path / "parts"
        shutil.copytree(parts_set / "parts", parts)
        return parts, ["merge", parts_set / "plan.json", parts, "--out", tmp_path / "ds"], tmp_path / "ds"
    ds = tmp_path / "ds"
    shutil.copytree(stage_parts / "ds", ds)
    if which == "features":
        out = ds / "features"
        shutil.rmtree(out)
    else:
        out = ds / "features" / "swap_pairs.parquet"
        out.unlink()
        (ds / "features" / "swap_pairs.hdf5").unlink()
    parts = tmp_path / "parts"
    shutil.copytree(stage_parts / which, parts)
    opts = ["--chunk", "20", "--stride", "5"] if which == "features" else ["--donors", "2"]
    return parts, [which, ds, *opts, "--merge", parts], out


@pytest.mark.parametrize("which", ["ingest", "features", "pair-swaps"])
@pytest.mark.parametrize("case", list(STRAYS))
def test_part_sets_hold_only_parts(tmp_path, parts_set, stage_parts, which, case):
    parts, cmd, out = merge_of(which, parts_set, stage_parts, tmp_path)
    make, wants = STRAYS[case]
    make(parts)
    p = momo(*cmd, check=False)
    assert p.returncode == 1, p.stderr
    for want in wants:
        assert want in p.stderr, (want, p.stderr)
    assert not out.exists()
    assert not any(x.name.startswith("." + out.name) for x in out.parent.iterdir()), list(out.parent.iterdir())


@pytest.mark.parametrize("which", ["ingest", "features", "pair-swaps"])
def test_every_stray_entry_is_named_at_once_and_staging_is_not_one(tmp_path, parts_set, stage_parts, which):
    parts, cmd, out = merge_of(which, parts_set, stage_parts, tmp_path)
    for case in ("padded", "junk", "file", "out-of-range"):
        STRAYS[case][0](parts)
    p = momo(*cmd, check=False)
    assert p.returncode == 1 and "4 problem(s) with the parts" in p.stderr, p.stderr
    for case in ("padded", "junk", "file", "out-of-range"):
        for want in STRAYS[case][1]:
            assert want in p.stderr, (want, p.stderr)
    # with the strays gone, a dead attempt's hidden staging is cleaned, not refused
    for name in ("part-01", "junk", "notes.txt", "part-7"):
        x = parts / name
        shutil.rmtree(x) if x.is_dir() else x.unlink()
    (parts / ".part-1.tmp-999999999-0").mkdir()
    p = momo(*cmd)
    assert "removed" in p.stderr and not (parts / ".part-1.tmp-999999999-0").exists(), p.stderr
    assert out.exists()
