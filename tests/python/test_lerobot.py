"""momo-data's LeRobot v3 datasets in the real LeRobot (with torch), both the 0.4.4 release and
the current 0.6.1, and next to the same episodes written by LeRobot's own writer: load, a
DataLoader epoch with action chunks, delete_episodes, split_dataset, add_frame + save_episode +
finalize, aggregate_datasets (of ours with LeRobot's own too) — each reloads, keeps every
camera's statistics, and gives the same on-disk schema (data and meta/episodes, column by
column, child names included) as the LeRobot-written twin. info.json parses into 0.6's
DatasetInfo with no dropped key. ACT trained by lerobot-train rolls out in the simulation.

The two versions' own writers differ in two ways: 0.6 stores the int64 columns' per-episode
min and max as doubles (its statistics promote integers to float64), 0.4.4 as int64; and 0.6
writes info.json's keys in its DatasetInfo's field order. momo-data writes as the current
release does; 0.4.4 reads, edits and aggregates that with its own files (tested below), and its
layout check allows exactly those two differences.

Also robomimic 0.3.0's own train() with real torch (BC, validate=True) on a default ingest.

Each LeRobot runs in its own venv (tests/run.sh creates them: `MOMO_LEROBOT_PYTHON` for 0.4.4,
`MOMO_LEROBOT06_PYTHON` for 0.6.1); without one, its tests are skipped, unless
MOMO_REQUIRE_LEROBOT=1 (CI)."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pyarrow.parquet as pq
import pytest

from conftest import lerobot_python, momo

HERE = Path(__file__).resolve().parent
# (tested version, the variable naming its venv's Python)
VENVS = {"0.4.4": "MOMO_LEROBOT_PYTHON", "0.6.1": "MOMO_LEROBOT06_PYTHON"}
INT_COLUMNS = ("frame_index", "episode_index", "index", "task_index")


def python_or_skip(version):
    return lerobot_python(VENVS[version], version)


class LeRobot:
    """One installed LeRobot: runs lerobot_ops.py OPs in its venv."""

    def __init__(self, version):
        self.version, self.py = version, python_or_skip(version)

    def __call__(self, *args):
        env = dict(os.environ, HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1", TOKENIZERS_PARALLELISM="false")
        p = subprocess.run([self.py, str(HERE / "lerobot_ops.py"), *map(str, args)], capture_output=True,
                           text=True, env=env)
        assert p.returncode == 0, f"lerobot {self.version} {args}:\n{p.stderr[-4000:]}"
        return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module", params=list(VENVS))
def lerobot(request):
    lr = LeRobot(request.param)
    got = lr("version")["version"]
    assert got == request.param, f"{VENVS[request.param]} has lerobot {got}, not {request.param}"
    return lr


def schema(path):
    """[(name, type with child names, nullable)] of a Parquet file."""
    s = pq.ParquetFile(path).schema_arrow
    return [(f.name, str(f.type), f.nullable) for f in s]


def assert_same_layout(ours, theirs, lerobot):
    """`ours` (momo-data's, or LeRobot's edit of it) against `theirs` (LeRobot's own writer):
    the same columns, types and metadata. With 0.4.4 two differences are allowed: the int64
    columns' per-episode min and max (0.4.4 writes int64 there, 0.6 and momo-data double) and
    the order of info.json's keys."""
    def allowed(row):
        name, typ, nullable = row
        extreme = any(name == f"stats/{c}/{s}" for c in INT_COLUMNS for s in ("min", "max"))
        if lerobot.version.startswith("0.4.") and extreme and typ == "list<element: int64>":
            return (name, "list<element: double>", nullable)
        return row
    for rel in ("data/chunk-000/file-000.parquet", "meta/episodes/chunk-000/file-000.parquet"):
        a, b = schema(ours / rel), [allowed(r) for r in schema(theirs / rel)]
        assert a == b, f"{rel}:\n ours   {[x for x in a if x not in b]}\n theirs {[x for x in b if x not in a]}"
    hf = lambda p: json.loads(pq.ParquetFile(p / "data/chunk-000/file-000.parquet").schema_arrow.metadata[b"huggingface"])["info"]
    assert hf(ours) == hf(theirs)
    ia, ib = (json.loads((p / "meta/info.json").read_text()) for p in (ours, theirs))
    # info.json's keys in 0.6's order (0.4.4 had robot_type second and features last)
    order = (lambda d: sorted(d)) if lerobot.version.startswith("0.4.") else list
    assert order(ia) == order(ib) and list(ia["features"]) == list(ib["features"])


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    d = tmp_path_factory.mktemp("lerobot")
    momo("synth", "--out", d / "rec", "--tasks", "pick,pour", "--episodes", "2", "--image-size", "24x32",
         "--duration", "1.5")
    momo("ingest", d / "rec", "--annotations", d / "rec" / "annotations.csv", "--out", d / "ds")
    return d / "ds" / "lerobot"


@pytest.fixture(scope="module")
def twin(ds, lerobot, tmp_path_factory):
    out = tmp_path_factory.mktemp("twin") / "twin"
    lerobot("twin", ds, out)
    return out


def test_info_json_parses_into_the_current_dataset_info_with_no_dropped_key(ds, lerobot):
    i = lerobot("info", ds)
    if lerobot.version.startswith("0.4."):
        assert i == {"dataclass": False}  # 0.4 reads info.json as a dict
        return
    assert i["dataclass"] and i["warnings"] == [], i
    info = json.loads((ds / "meta/info.json").read_text())
    assert set(info) <= set(i["fields"]) and i["total_frames"] == info["total_frames"]
    assert i["features"] == sorted(info["features"])


def test_load_and_a_dataloader_epoch(ds, lerobot):
    s = lerobot("load", ds)
    info = json.loads((ds / "meta/info.json").read_text())
    assert s["episodes"] == info["total_episodes"] == 8 and s["len"] == info["total_frames"]
    assert s["camera_stats"] == ["observation.images.cam_high", "observation.images.cam_left_wrist"]
    t = pq.read_table(ds / "data/chunk-000/file-000.parquet", columns=["observation.state"])
    assert np.allclose(s["state0"], t["observation.state"][0].as_py())
    e = lerobot("epoch", ds)
    assert e["samples"] == e["len"] == s["len"]
    assert e["shapes"]["action"][1:] == [10, 7] and e["shapes"]["observation.images.cam_high"][1:] == [3, 24, 32]


def test_the_twin_written_by_lerobot_has_our_layout(ds, twin, lerobot):
    assert_same_layout(ds, twin, lerobot)
    # the statistics' values agree too (min and max of every non-image column, within 1e-6)
    ours, theirs = (pq.read_table(p / "meta/episodes/chunk-000/file-000.parquet").to_pylist() for p in (ds, twin))
    for a, b in zip(ours, theirs):
        for k in a:
            if k.startswith("stats/") and k.endswith(("/min", "/max")) and "images" not in k:
                assert np.allclose(a[k], b[k], atol=1e-6), (k, a[k], b[k])


@pytest.mark.parametrize("root", ["ours", "twin"])
def test_delete_and_split_keep_every_camera_stat(ds, twin, lerobot, tmp_path, root):
    src = ds if root == "ours" else twin
    d = lerobot("delete", src, tmp_path / "deleted")
    assert d["episodes"] == 6 and d["camera_stats"] == ["observation.images.cam_high", "observation.images.cam_left_wrist"]
    sp = lerobot("split", src, tmp_path / "split")
    assert sp["train"]["episodes"] + sp["val"]["episodes"] == 8
    for part in sp.values():
        assert len(part["camera_stats"]) == 2, part
    if root == "ours":
        # the edited copies keep the layout LeRobot's own edit gives its own dataset
        lerobot("delete", twin, tmp_path / "twin_deleted")
        assert_same_layout(tmp_path / "deleted", tmp_path / "twin_deleted", lerobot)


def test_append_and_aggregate_reload(ds, twin, lerobot, tmp_path):
    mine = tmp_path / "mine"
    shutil.copytree(ds, mine)
    a = lerobot("append", mine)
    assert a["before"] == 8 and a["episodes"] == 9 and len(a["camera_stats"]) == 2
    # the appended episodes file keeps one schema for old and new rows
    eps = pq.read_table(sorted((mine / "meta/episodes").rglob("*.parquet")))
    assert eps.num_rows == 9
    other = tmp_path / "other"
    shutil.copytree(ds, other)
    g = lerobot("aggregate", ds, other, tmp_path / "ab")
    assert g["episodes"] == 16 and g["frames"] == 2 * lerobot("load", ds)["frames"]
    assert len(g["camera_stats"]) == 2
    lerobot("aggregate", twin, twin, tmp_path / "twin_ab")
    assert_same_layout(tmp_path / "ab", tmp_path / "twin_ab", lerobot)
    # ours with LeRobot's own in one dataset (with 0.4.4: double extremes beside int64 ones)
    m = lerobot("aggregate", ds, twin, tmp_path / "mixed")
    assert m["episodes"] == 16 and len(m["camera_stats"]) == 2
    assert lerobot("load", tmp_path / "mixed")["len"] == m["frames"]
    lerobot("epoch", tmp_path / "mixed")


def test_robomimic_trains_bc_with_validation_on_a_default_ingest(tmp_path):
    """robomimic 0.3.0's train() with real torch: BC, validate=True on the `valid` filter key of a
    default ingest of a small synthetic set (no empty validation set). In the 0.4.4 venv, which
    has robomimic's training modules."""
    py = python_or_skip("0.4.4")
    momo("synth", "--out", tmp_path / "rec", "--tasks", "pick,pour", "--episodes", "2", "--no-images",
         "--duration", "1")
    momo("ingest", tmp_path / "rec", "--annotations", tmp_path / "rec" / "annotations.csv", "--out", tmp_path / "ds")
    p = subprocess.run([py, str(HERE / "robomimic_train.py"), str(tmp_path / "ds" / "robomimic.hdf5"),
                        str(tmp_path / "run")], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-4000:]
    assert "Validation Epoch 2" in p.stdout and "filter_key=valid" in p.stdout, p.stdout[-3000:]


# --- cameras as video (`--lerobot-images video`) ---------------------------------------------

# PSNR of every decoded frame against the Robomimic file's (the same source frames). H.264 at
# momo-data's constant QP 26, 4:2:0, measured on these synthetic 48x64 scenes: min ~32 dB,
# mean ~37 dB (~42 dB at 480x640, BENCHMARKS.md). The floor leaves 2 dB for other encoder
# builds; that a frame is the one of its timestamp is checked apart ("misplaced": a neighbour
# frame matching better).
PSNR_FLOOR_DB = 30.0


@pytest.fixture(scope="module")
def vds(tmp_path_factory):
    d = tmp_path_factory.mktemp("lerobot_video")
    momo("synth", "--out", d / "rec", "--tasks", "pick,pour", "--episodes", "2", "--image-size", "48x64",
         "--duration", "1.5")
    # small video files, so episodes spread over several files per camera
    momo("ingest", d / "rec", "--annotations", d / "rec" / "annotations.csv", "--out", d / "ds",
         "--lerobot-images", "video", "--lerobot-video-file-mb", "0.03")
    return d / "ds"


def test_video_frames_decode_at_every_timestamp_close_to_the_source(vds, lerobot):
    root = vds / "lerobot"
    info = json.loads((root / "meta/info.json").read_text())
    cam = info["features"]["observation.images.cam_high"]
    assert cam["dtype"] == "video" and cam["info"]["video.codec"] == "h264"
    assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    s = lerobot("frames", root, vds / "robomimic.hdf5")
    assert s["len"] == info["total_frames"] and s["frames"] == s["len"] * 2 * 5
    assert all(n >= 2 for n in s["files"].values()), s["files"]
    print(f"\nvideo PSNR vs source over {s['frames']} decoded frames: min {s['min_psnr']:.2f} dB, "
          f"mean {s['mean_psnr']:.2f} dB (floor {PSNR_FLOOR_DB} dB)")
    assert s["min_psnr"] >= PSNR_FLOOR_DB, s
    assert s["misplaced"] == 0 and s["timing_checked"] > s["frames"] / 4, s
    momo("validate", vds)


def test_validate_catches_a_video_file_whose_timing_or_frames_are_wrong(vds, tmp_path):
    bad = tmp_path / "ds"
    shutil.copytree(vds, bad)
    mp4 = sorted((bad / "lerobot/videos/observation.images.cam_high").rglob("*.mp4"))[0]
    b = bytearray(mp4.read_bytes())
    i = b.rfind(b"stts")
    b[i + 16:i + 20] = (512).to_bytes(4, "big")  # 2 frames' worth of ticks per frame
    mp4.write_bytes(bytes(b))
    p = momo("validate", bad, check=False)
    assert p.returncode == 1 and f"{mp4}: a frame lasts 512/" in p.stdout, p.stdout
    mp4.write_bytes(mp4.read_bytes()[:len(b) // 2])
    p = momo("validate", bad, check=False)
    assert p.returncode == 1 and f"{mp4}: mp4: no moov box" in p.stdout, p.stdout


def test_video_dataset_loads_trains_and_has_lerobots_layout(vds, lerobot, tmp_path):
    root = vds / "lerobot"
    s = lerobot("load", root)
    assert s["episodes"] == 8 and s["camera_stats"] == ["observation.images.cam_high",
                                                       "observation.images.cam_left_wrist"]
    e = lerobot("epoch", root)
    assert e["samples"] == s["len"] and e["shapes"]["observation.images.cam_high"][1:] == [3, 48, 64]
    lerobot("twin", root, tmp_path / "twin")
    assert_same_layout(root, tmp_path / "twin", lerobot)
    # LeRobot's own edit re-cuts the videos and keeps every camera's statistics
    d = lerobot("delete", root, tmp_path / "deleted")
    assert d["episodes"] == 6 and len(d["camera_stats"]) == 2
    assert lerobot("load", tmp_path / "deleted")["len"] == d["frames"]  # ds[0] decodes a frame


@pytest.fixture(scope="module")
def act_run(lerobot, tmp_path_factory):
    """A tiny ACT trained by the real lerobot-train through `train --trainer lerobot-act`."""
    env = dict(os.environ, MOMO_LEROBOT_PYTHON=lerobot.py, HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1")
    d = tmp_path_factory.mktemp("act")
    momo("synth", "--out", d / "rec", "--tasks", "pick,look", "--episodes", "1", "--image-size", "32x32",
         "--cameras", "cam_high", "--duration", "3")
    momo("ingest", d / "rec", "--annotations", d / "rec" / "annotations.csv", "--out", d / "ds",
         "--formats", "robomimic,lerobot")
    momo("features", d / "ds")
    p = momo("train", d / "ds", "--trainer", "lerobot-act", "--out", d / "run", "--json",
                 "--set", "steps=3", "--set", "batch_size=4", "--set", "log_freq=1",
                 "--set", "policy.dim_model=32", "--set", "policy.dim_feedforward=64",
                 "--set", "policy.chunk_size=20", "--set", "policy.n_action_steps=20", env=env, check=False)
    assert p.returncode == 0, p.stderr[-3000:]
    return d, env


def test_act_trained_by_lerobot_train_rolls_out_in_the_simulation(act_run, tmp_path):
    """`rollout --policy lerobot --model RUN`: LeRobot's factory and processors load the
    checkpoint lerobot-train saved, and its predict_action_chunk answers every query (20-row
    chunks, no codes); LeRobot's prints while loading do not reach the protocol's stdout."""
    d, env = act_run
    st = json.loads((d / "run" / "status.json").read_text())
    assert st["state"] == "succeeded" and {a["kind"] for a in st["artifacts"]} == {"checkpoint", "metrics"}
    assert (d / "run" / "checkpoint" / "config.json").is_file()
    p = momo("rollout", "--policy", "lerobot", "--model", d / "run", "--tasks", "pick,look",
                 "--mode-scaler", "0.1,0.9", "--episodes", "1", "--cameras", "cam_high", "--image-size", "32x32",
                 "--duration", "1", "--query-every", "10", "--out", tmp_path / "r", "--json", env=env, check=False)
    assert p.returncode == 0, p.stderr[-3000:]
    rows = pq.read_table(tmp_path / "r" / "rollouts.parquet").to_pylist()
    assert len(rows) == 4
    for r in rows:
        assert r["query_frames"] == list(range(0, 50, 10)) and r["codes_sp"] is None
    with h5py.File(tmp_path / "r" / "pick/s_0.10/episode_0.hdf5", "r") as f:
        a = f["action"][:]
    assert a.shape == (50, 7) and np.isfinite(a).all() and np.abs(a - a[0]).max() > 0
    # a deterministic policy: the same rollout again gives the same bytes
    p = momo("rollout", "--policy", "lerobot", "--model", d / "run" / "checkpoint", "--tasks", "pick,look",
                 "--mode-scaler", "0.1,0.9", "--episodes", "1", "--cameras", "cam_high", "--image-size", "32x32",
                 "--duration", "1", "--query-every", "10", "--out", tmp_path / "r2", env=env, check=False)
    assert p.returncode == 0, p.stderr[-3000:]
    assert (tmp_path / "r" / "rollouts.parquet").read_bytes() == (tmp_path / "r2" / "rollouts.parquet").read_bytes()


def test_a_policy_the_simulation_cannot_serve_is_refused_naming_the_feature(act_run, tmp_path):
    d, env = act_run
    base = ["rollout", "--policy", "lerobot", "--tasks", "pick", "--mode-scaler", "0.5", "--episodes", "1",
            "--duration", "1", "--out", tmp_path / "r"]
    bad_type = tmp_path / "bad_type"
    shutil.copytree(d / "run" / "checkpoint", bad_type)
    cfg = json.loads((bad_type / "config.json").read_text())
    cfg["type"] = "no_such_policy"
    (bad_type / "config.json").write_text(json.dumps(cfg))
    empty = tmp_path / "empty"
    empty.mkdir()
    cases = [
        (["--model", empty, "--cameras", "cam_high", "--image-size", "32x32"], f"{empty}/config.json: missing"),
        (["--model", bad_type, "--cameras", "cam_high", "--image-size", "32x32"], "type 'no_such_policy'"),
        (["--model", d / "run", "--cameras", "cam_left_wrist", "--image-size", "32x32"],
         "input feature observation.images.cam_high has no camera 'cam_high'"),
        (["--model", d / "run", "--cameras", "cam_high", "--image-size", "24x32"],
         "input feature observation.images.cam_high has shape [3, 32, 32], the rollout's images [3, 24, 32]"),
    ]
    for extra, want in cases:
        p = momo(*base, *extra, env=env, check=False)
        assert p.returncode == 1 and want in p.stderr, (extra, p.stderr[-2000:])
        assert "episode pick/s_0.50/episode_0.hdf5" in p.stderr
        assert not (tmp_path / "r").exists() and not any(x.name.startswith(".r.") for x in tmp_path.iterdir())
