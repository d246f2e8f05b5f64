"""Our output, read by the real readers: h5py, robomimic's SequenceDataset, pyarrow, polars,
pandas, jsonschema. Input: the bundled samples (synthetic) and h5py-written ALOHA files."""

import io
import json
import shutil
from pathlib import Path

import h5py
import jsonschema
import numpy as np
import pandas as pd
import polars as pl
import pyarrow.parquet as pq
import pytest

from conftest import ROOT, momo, write_aloha_episode

SAMPLES = ROOT / "samples"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, bin_path):
    tmp = tmp_path_factory.mktemp("ds")
    s = SAMPLES / "aloha_jpeg"
    # The samples' CSV plus an explicit split column: Mode B episodes of pick and pour go to valid.
    lines = (s / "annotations.csv").read_text().splitlines()
    rows = [lines[0] + ",split"]
    for line in lines[1:]:
        ep = line.split(",")[0]
        split = "valid" if ep in ("pick/mode_b/episode_0.hdf5", "pour/mode_b/episode_0.hdf5") else "train"
        rows.append(f"{s / ep},{','.join(line.split(',')[1:])},{split}")
    csv = tmp / "labels.csv"
    csv.write_text("\n".join(rows) + "\n")
    out = tmp / "ds"
    momo("ingest", s, "--annotations", csv, "--out", out, "--image-size", "20x28")
    return out


def test_h5py_reads_every_dataset_and_attribute_with_expected_dtypes(dataset):
    m = json.loads((dataset / "momo.json").read_text())
    with h5py.File(dataset / "robomimic.hdf5", "r") as f:
        data = f["data"]
        assert data.attrs["total"] == sum(e["length"] for e in m["episodes"])
        env = json.loads(data.attrs["env_args"])
        assert set(env) >= {"env_name", "type", "env_kwargs"}
        assert sorted(data.keys(), key=lambda k: int(k[5:])) == [e["demo_key"] for e in m["episodes"]]
        for e in m["episodes"]:
            d = data[e["demo_key"]]
            n = e["length"]
            assert d.attrs["num_samples"] == n
            assert d.attrs["task"] == e["task"] and isinstance(d.attrs["task"], str)
            assert d.attrs["mode"] == (e["mode"] or "")
            assert d.attrs["mode_scaler"] == pytest.approx(e["mode_scaler"])
            assert d.attrs["source"] == e["source"]
            assert d["actions"].dtype == np.float32 and d["actions"].shape == (n, 7)
            assert d["obs/qpos"].dtype == np.float32 and d["obs/qpos"].shape == (n, 7)
            assert d["obs/qvel"].shape == (n, 7) and d["obs/effort"].shape == (n, 7)
            assert d["obs/cam_high_image"].dtype == np.uint8
            assert d["obs/cam_high_image"].shape == (n, 20, 28, 3)
            assert d["rewards"].shape == (n,) and d["dones"].shape == (n,)
            assert d["dones"][-1] == 1 and d["dones"][:-1].sum() == 0
        masks = f["mask"]
        for key in ["train", "valid", "mode_a", "mode_b", "task_pick", "pick_mode_a", "push_mode_b"]:
            assert masks[key].dtype.kind == "S", key  # fixed-length bytes, as robomimic writes
        decoded = {k: [x.decode("utf-8") for x in masks[k][:]] for k in masks}
        assert sorted(decoded["train"] + decoded["valid"], key=lambda k: int(k[5:])) == [e["demo_key"] for e in m["episodes"]]
        assert "highfive_mode_b" not in decoded and "push_mode_a" not in decoded
        for e in m["episodes"]:
            assert e["demo_key"] in decoded[f"task_{e['task']}"]
            assert e["demo_key"] in decoded[e["split"]]


def test_robomimic_sequence_dataset_loads_it(dataset):
    import robomimic.utils.obs_utils as ObsUtils
    from robomimic.utils.dataset import SequenceDataset

    ObsUtils.initialize_obs_utils_with_obs_specs(
        {"obs": {"low_dim": ["qpos", "qvel", "effort"], "rgb": ["cam_high_image"]}})
    m = json.loads((dataset / "momo.json").read_text())
    keys = ("qpos", "qvel", "effort", "cam_high_image")
    for filt in (None, "train"):
        ds = SequenceDataset(hdf5_path=str(dataset / "robomimic.hdf5"), obs_keys=keys,
                             dataset_keys=("actions", "rewards", "dones"), seq_length=100,
                             hdf5_cache_mode=None, load_next_obs=False, filter_by_attribute=filt)
        eps = [e for e in m["episodes"] if filt is None or e["split"] == filt]
        assert len(ds) == sum(e["length"] for e in eps)  # pad_seq_length: one sequence per frame
        item = ds[len(ds) - 1]
        assert item["actions"].shape == (100, 7)
        assert item["obs"]["qpos"].shape == (100, 7)
        assert item["obs"]["cam_high_image"].shape[-3:] in [(20, 28, 3), (3, 20, 28)]
        ds.close_and_delete_hdf5_handle() if hasattr(ds, "close_and_delete_hdf5_handle") else None


def test_lerobot_files_read_in_pyarrow_polars_pandas_and_totals_match(dataset):
    lr = dataset / "lerobot"
    info = json.loads((lr / "meta/info.json").read_text())
    m = json.loads((dataset / "momo.json").read_text())
    assert info["codebase_version"] == "v3.0"
    assert info["fps"] == 50
    data_files = sorted((lr / "data").rglob("*.parquet"))
    assert data_files and all(f.name.startswith("file-") for f in data_files)
    t = pq.read_table(data_files)
    assert t.num_rows == info["total_frames"] == sum(e["length"] for e in m["episodes"])
    assert info["total_episodes"] == len(m["episodes"]) == len(set(t["episode_index"].to_pylist()))
    assert info["total_tasks"] == len({e["task"] for e in m["episodes"]})
    assert info["splits"] == {"train": f"0:{info['total_episodes']}"}
    assert t["index"].to_pylist() == list(range(t.num_rows))
    df = pl.read_parquet(data_files)
    assert df.schema["observation.state"] == pl.Array(pl.Float32, 7)
    pdf = pd.read_parquet(data_files[0])
    assert len(pdf) == t.num_rows
    for key, feat in info["features"].items():
        assert key in t.column_names, key
        if feat["dtype"] == "image":
            assert t.schema.field(key).type.names == ["bytes", "path"]
    # Episode metadata consistent with the frames.
    eps = pq.read_table(lr / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["episode_index"] for e in eps] == list(range(len(m["episodes"])))
    for e, me in zip(eps, m["episodes"]):
        assert e["length"] == me["length"]
        assert e["tasks"] == [me["task"]]
        assert e["dataset_to_index"] - e["dataset_from_index"] == e["length"]
        sub = t.filter(pq_eq(t, "episode_index", e["episode_index"]))
        assert sub["index"].to_pylist() == list(range(e["dataset_from_index"], e["dataset_to_index"]))
        assert sub["frame_index"].to_pylist() == list(range(e["length"]))
        assert np.allclose(sub["timestamp"].to_numpy(), np.arange(e["length"]) / 50, atol=1e-4)
        assert np.allclose(sub["observation.mode_scaler"].to_numpy(), me["mode_scaler"])
    tasks = pd.read_parquet(lr / "meta/tasks.parquet")
    assert tasks.index.name == "task"
    assert sorted(tasks.index) == sorted({e["task"] for e in m["episodes"]})
    assert list(tasks["task_index"]) == list(range(len(tasks)))


def pq_eq(t, col, v):
    import pyarrow.compute as pc
    return pc.equal(t[col], v)


def test_images_are_png_and_equal_robomimic_frames(dataset):
    import cv2
    lr = dataset / "lerobot"
    t = pq.read_table(sorted((lr / "data").rglob("*.parquet"))[0], columns=["observation.images.cam_high", "episode_index", "frame_index"])
    with h5py.File(dataset / "robomimic.hdf5", "r") as f:
        for row in [0, 7, t.num_rows - 1]:
            cell = t["observation.images.cam_high"][row].as_py()
            assert cell["bytes"][:8] == b"\x89PNG\r\n\x1a\n" and cell["path"] is None
            png = cv2.imdecode(np.frombuffer(cell["bytes"], np.uint8), cv2.IMREAD_UNCHANGED)
            ep, fr = t["episode_index"][row].as_py(), t["frame_index"][row].as_py()
            rgb = f[f"data/demo_{ep}/obs/cam_high_image"][fr]
            # cv2 decodes PNG as BGR; the PNG holds the same pixels as the HDF5 frame.
            assert np.array_equal(png[..., ::-1], rgb)


def test_stats_match_numpy(dataset):
    lr = dataset / "lerobot"
    stats = json.loads((lr / "meta/stats.json").read_text())
    t = pq.read_table(sorted((lr / "data").rglob("*.parquet")))
    state = np.stack(t["observation.state"].to_numpy(zero_copy_only=False)).astype(np.float64)
    s = stats["observation.state"]
    assert np.allclose(s["mean"], state.mean(0), atol=1e-6)
    assert np.allclose(s["std"], state.std(0), atol=1e-6)
    assert np.allclose(s["min"], state.min(0)) and np.allclose(s["max"], state.max(0))
    assert s["count"] == [len(state)]
    # quantiles are exact over every frame (numpy's linear method on the stored values), for
    # every non-image feature — not LeRobot's count-weighted mean of per-episode quantiles
    levels = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
    for feature, st in stats.items():
        if feature.startswith("observation.images."):
            continue
        col = t[feature].to_numpy(zero_copy_only=False)
        vals = (np.stack(col) if col.dtype == object else col[:, None]).astype(np.float64)
        for q, level in levels.items():
            assert st[q] == list(np.quantile(vals, level, axis=0)), (feature, q)
    # images: the count-weighted mean of the episodes' quantiles (LeRobot's aggregate)
    img = stats["observation.images.cam_high"]
    assert np.array(img["q50"]).shape == (3, 1, 1)
    assert np.array(img["mean"]).shape == (3, 1, 1)
    assert 0.0 <= np.array(img["min"]).min() <= np.array(img["max"]).max() <= 1.0


def test_manifest_matches_its_json_schema(dataset):
    schema = json.loads((ROOT / "schemas/momo.schema.json").read_text())
    m = json.loads((dataset / "momo.json").read_text())
    jsonschema.validate(m, schema)
    assert m["coverage"]["both_modes"] == ["avoid", "look", "pick", "pour"]
    assert m["coverage"]["single_mode"] == {"highfive": "A", "push": "B"}
    bad = dict(m, surprise=1)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


@pytest.mark.parametrize("dof", [7, 14])
@pytest.mark.parametrize("compress", [False, True])
def test_h5py_written_aloha_episodes_ingest_with_identical_values(tmp_path, bin_path, dof, compress):
    import cv2
    src = tmp_path / "rec"
    truth = {}
    for i, (task, mode) in enumerate([("pick", "mode_a"), ("pick", "mode_b"), ("pour", "mode_a")]):
        truth[f"{task}/{mode}/episode_{i}.hdf5"] = write_aloha_episode(
            src / task / mode / f"episode_{i}.hdf5", T=60 + i, dof=dof, compress=compress, seed=i)
    out = tmp_path / "ds"
    momo("ingest", src, "--out", out)
    m = json.loads((out / "momo.json").read_text())
    assert m["embodiment"]["dof"] == dof and len(m["joint_names"]) == dof
    with h5py.File(out / "robomimic.hdf5", "r") as f:
        for e in m["episodes"]:
            t = truth[e["source"]]
            d = f["data"][e["demo_key"]]
            for ours, theirs in [("obs/qpos", "qpos"), ("obs/qvel", "qvel"), ("obs/effort", "effort"), ("actions", "action")]:
                assert np.array_equal(d[ours][:], t[theirs]), ours
            for cam, frames in t["images"].items():
                got = d[f"obs/{cam}_image"][:]
                if compress:
                    # Decoded with a different JPEG decoder than OpenCV's: within a few levels.
                    with h5py.File(out.parent / "rec" / e["source"], "r") as s:
                        ref = np.stack([cv2.imdecode(s[f"observations/images/{cam}"][k], 1)
                                        for k in range(len(frames))])
                    assert got.shape == ref.shape
                    assert np.abs(got.astype(int) - ref.astype(int)).max() <= 8
                    assert np.abs(got.astype(int) - ref.astype(int)).mean() < 1.0
                else:
                    assert np.array_equal(got, frames)
    momo("validate", out)


def test_arm_selection_keeps_the_right_columns(tmp_path, bin_path):
    src = tmp_path / "rec"
    t = write_aloha_episode(src / "pick" / "mode_a" / "episode_0.hdf5", T=30, dof=14)
    for arm, cols in [("left", slice(0, 7)), ("right", slice(7, 14))]:
        out = tmp_path / arm
        momo("ingest", src, "--out", out, "--arm", arm, "--cameras", "cam_high", "--image-size", "8x8")
        m = json.loads((out / "momo.json").read_text())
        assert m["joint_names"][0] == f"{arm}_waist"
        with h5py.File(out / "robomimic.hdf5", "r") as f:
            assert np.array_equal(f["data/demo_0/obs/qpos"][:], t["qpos"][:, cols])
            assert list(f["data/demo_0/obs"].keys()) == ["cam_high_image", "effort", "qpos", "qvel"]
            assert f["data/demo_0/obs/cam_high_image"].shape == (30, 8, 8, 3)


def test_next_obs_is_obs_shifted_by_one(tmp_path, bin_path):
    src = tmp_path / "rec"
    write_aloha_episode(src / "look" / "mode_b" / "episode_0.hdf5", T=25, dof=7, cams=("cam_high",), hw=(8, 8))
    out = tmp_path / "ds"
    momo("ingest", src, "--out", out, "--next-obs", "--formats", "robomimic")
    assert not (out / "lerobot").exists()
    with h5py.File(out / "robomimic.hdf5", "r") as f:
        d = f["data/demo_0"]
        for k in ["qpos", "cam_high_image"]:
            assert np.array_equal(d["next_obs"][k][:-1], d["obs"][k][1:])
            assert np.array_equal(d["next_obs"][k][-1], d["obs"][k][-1])


@pytest.mark.parametrize("compress", [False, True])
@pytest.mark.parametrize("size", [(16, 16), (20, 28), (33, 47), (2, 1), (48, 64), (60, 90)])
def test_resized_frames_match_opencv(tmp_path, compress, size):
    """--image-size resamples like cv2.resize: INTER_AREA when shrinking (integer and
    fractional factors), bilinear when enlarging; JPEG frames are decoded first."""
    import cv2
    src = tmp_path / "rec"
    ep = src / "pick" / "mode_a" / "episode_0.hdf5"
    t = write_aloha_episode(ep, T=6, hw=(48, 64), compress=compress)
    h, w = size
    out = tmp_path / "ds"
    momo("ingest", src, "--out", out, "--image-size", f"{h}x{w}", "--formats", "robomimic")
    with h5py.File(out / "robomimic.hdf5", "r") as f, h5py.File(ep, "r") as s:
        for cam, frames in t["images"].items():
            if compress:
                frames = [cv2.imdecode(s[f"observations/images/{cam}"][k], 1) for k in range(len(frames))]
            shrink = h <= 48 and w <= 64
            ref = np.stack([cv2.resize(fr, (w, h), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
                            for fr in frames]).astype(int)
            got = f[f"data/demo_0/obs/{cam}_image"][:].astype(int)
            assert got.shape == ref.shape == (6, h, w, 3)
            diff = np.abs(got - ref)
            if compress:  # zune-jpeg against libjpeg-turbo, then the resample
                assert diff.max() <= 6 and diff.mean() < 0.6, (cam, diff.max(), diff.mean())
            else:  # weights quantized to 1/256: rounding only
                assert diff.max() <= 1 and diff.mean() < 0.2, (cam, diff.max(), diff.mean())


def test_default_ingest_gives_robomimic_a_validation_set(tmp_path, bin_path):
    """With the defaults (--valid-fraction 0.1), every task × mode cell of two or more episodes
    keeps one for validation, so robomimic's filter_by_attribute="valid" has data; a dataset
    where no cell can spare one says so."""
    import robomimic.utils.obs_utils as ObsUtils
    from robomimic.utils.dataset import SequenceDataset

    rec = tmp_path / "rec"
    momo("synth", "--out", rec, "--episodes", "2", "--duration", "3", "--no-images")
    ds = tmp_path / "ds"
    out = momo("ingest", rec, "--annotations", rec / "annotations.csv", "--out", ds)
    m = json.loads((ds / "momo.json").read_text())
    cells = {}
    for e in m["episodes"]:
        cells.setdefault((e["task"], e["mode"]), []).append(e["split"])
    assert all(s.count("valid") == 1 for s in cells.values() if len(s) >= 2), cells
    assert "no validation episode" not in out.stderr + out.stdout
    ObsUtils.initialize_obs_utils_with_obs_specs({"obs": {"low_dim": ["qpos"]}})
    sd = SequenceDataset(hdf5_path=str(ds / "robomimic.hdf5"), obs_keys=("qpos",),
                         dataset_keys=("actions",), seq_length=10, hdf5_cache_mode=None,
                         load_next_obs=False, filter_by_attribute="valid")
    assert len(sd) == sum(e["length"] for e in m["episodes"] if e["split"] == "valid") > 0
    # one episode per cell: nothing to spare, and ingest says so
    shutil.rmtree(rec)
    momo("synth", "--out", rec, "--episodes", "1", "--duration", "3", "--no-images")
    out = momo("ingest", rec, "--annotations", rec / "annotations.csv", "--out", tmp_path / "one")
    assert "no validation episode" in out.stderr + out.stdout


def test_validate_and_inspect_warn_when_actions_leave_robomimics_range(tmp_path, bin_path):
    rec = tmp_path / "rec"
    momo("synth", "--out", rec, "--episodes", "1", "--duration", "4", "--no-images", "--tasks", "pick")
    ds = tmp_path / "ds"
    momo("ingest", rec, "--annotations", rec / "annotations.csv", "--out", ds)
    with h5py.File(ds / "robomimic.hdf5", "r") as f:
        a = np.concatenate([f[f"data/{k}/actions"][:].ravel() for k in f["data"]])
    outside = int((np.abs(a) > 1).sum())
    assert outside > 0  # synth joint angles reach past 1 rad
    p = momo("validate", ds, "--json")
    w = json.loads(p.stdout)["warnings"]
    assert len(w) == 1 and f"{outside} of {a.size} entries" in w[0] and "tanh" in w[0], w
    # inspect says the same of the dataset
    assert json.loads(momo("inspect", ds, "--json").stdout)["warnings"] == w
    # the README's rescaling recipe, run on a copy, leaves nothing to warn about
    fixed = tmp_path / "fixed"
    shutil.copytree(ds, fixed)
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    recipe = readme.split("this recipe runs in the tests):\n\n```python\n")[1].split("```")[0]
    exec(recipe.replace("dataset/robomimic.hdf5", str(fixed / "robomimic.hdf5")), {})
    v = json.loads(momo("validate", fixed, "--json").stdout)
    assert v["violations"] == [] and v["warnings"] == [], v
    with h5py.File(fixed / "robomimic.hdf5", "r") as f:
        lo, hi = f["data"].attrs["action_min"], f["data"].attrs["action_max"]
        back = (f["data/demo_0/actions"][:] + 1) / 2 * (hi - lo) + lo
    with h5py.File(ds / "robomimic.hdf5", "r") as f:
        assert np.allclose(back, f["data/demo_0/actions"][:], atol=1e-5)
    # in range: no warning
    ep = tmp_path / "in" / "pick" / "mode_a" / "e.hdf5"
    write_aloha_episode(ep, T=30, dof=7, cams=())
    momo("ingest", tmp_path / "in", "--out", tmp_path / "ds2")
    assert json.loads(momo("validate", tmp_path / "ds2", "--json").stdout)["warnings"] == []
    assert json.loads(momo("inspect", tmp_path / "ds2", "--json").stdout)["warnings"] == []
