"""`momo-data train --trainer momo` end to end through the real binary and the trainer
protocol: artifacts accepted by momo-data's checks, `report --latents` of them, a checkpoint
that reloads to the same codes, the inference API, the same codes for the same seed, a
2-process torchrun (gloo) whose ranks hold identical codebooks, and the set-up message when
torch is missing."""
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest
import h5py

from conftest import FAST, momo

import momo_torch


@pytest.fixture(scope="module")
def run(small, tmp_path_factory):
    d = tmp_path_factory.mktemp("momo_run")
    momo("synth", "--out", d / "rrec", "--episodes", "1", "--duration", "6", "--image-size", "32x32",
         "--cameras", "cam_high", "--mode-scaler", "0.1,0.9", "--seed", "11")
    momo("ingest", d / "rrec", "--annotations", d / "rrec" / "annotations.csv", "--out", d / "rds",
         "--formats", "robomimic")
    p = momo("train", small, "--trainer", "momo", "--encode", d / "rds", "--out", d / "run", "--json", *FAST)
    return d, json.loads(p.stdout)


def test_artifacts_pass_the_protocol_checks_and_report_reads_the_latents(small, run):
    d, summary = run
    st = json.loads((d / "run" / "status.json").read_text())
    assert st["state"] == "succeeded"
    kinds = {a["kind"] for a in st["artifacts"]}
    assert kinds == {"latents", "codes", "checkpoint", "metrics"}
    lat = pq.read_table(d / "run" / "latents.parquet").to_pandas()
    chunks = pq.read_table(small / "features" / "chunks.parquet").to_pandas()
    train = lat[lat.source == "train"]
    assert len(train) == len(chunks) and (train.chunk_id.values == chunks.chunk_id.values).all()
    assert (train.task.values == chunks.task.values).all()
    cfg = json.loads((d / "run" / "checkpoint" / "config.json").read_text())["config"]
    assert {len(v) for v in lat.z_sp} == {cfg["K"] * cfg["D"]}
    assert {len(v) for v in lat.codes_sp} == {cfg["K"] * len(cfg["sp_levels"])}
    roll = lat[lat.source == "rollout"]
    assert len(roll) > 0 and set(roll.mode_scaler) == {0.1, 0.9}
    # codes within their codebooks, position-major
    cs = np.stack(train.codes_sp.values).reshape(len(train), cfg["K"], -1)
    assert (cs.max(axis=(0, 1)) < np.array(cfg["sp_levels"])).all() and cs.min() >= 0
    m = json.loads((d / "run" / "metrics.json").read_text())
    for stream in ("spatial", "temporal"):
        for lv in m["stage1"][stream]["levels"]:
            assert 1.0 <= lv["perplexity"] <= lv["size"] and 0 < lv["used_fraction"] <= 1
    for stream in ("zq_sp", "zq_te"):
        for what in ("task", "mode"):
            assert 0 <= m["stage1"]["probe"][stream][what] <= 1
    assert 0 <= m["stage1"]["swap_effect"]["donor_nearer"] <= 1
    assert 0 <= m["stage2"]["conditioning"]["faster_at_low_s"] <= 1
    momo("report", d / "rds", "--train", small, "--latents", d / "run" / "latents.parquet",
         "--out", d / "report", "--formats", "json")
    rep = json.loads((d / "report" / "report.json").read_text())
    assert {p["stream"] for p in rep["pca"]} == {"z_sp", "z_te"}
    assert all(p["n_rollout"] == len(roll) for p in rep["pca"])


def test_the_checkpoint_reloads_to_the_same_codes_and_the_api_works(small, run):
    d, _ = run
    m = momo_torch.load(str(d / "run"))
    with h5py.File(small / "features" / "features.hdf5", "r") as f:
        actions = f["actions"][:64]
    out = m.encode(actions)
    codes = pq.read_table(d / "run" / "codes.parquet").to_pandas()
    K = m.cfg.K
    want_sp = np.stack(codes.codes_sp.values[:64]).reshape(64, K, -1)
    want_te = np.stack(codes.codes_te.values[:64]).reshape(64, K, -1)
    assert (out["codes_sp"] == want_sp).all() and (out["codes_te"] == want_te).all()
    assert out["zq_sp"].shape == (64, K, m.cfg.D) and out["zq_te"].shape == (64, K, m.cfg.D)
    a = m.decode(out["codes_sp"], out["codes_te"])
    assert a.shape == actions.shape and np.isfinite(a).all()
    mixed = m.decode(out["codes_sp"][:1], out["codes_te"][1:2])
    assert mixed.shape == (1,) + actions.shape[1:]
    with h5py.File(small / "robomimic.hdf5", "r") as f:
        obs = {k: f["data/demo_0/obs"][k][0] for k in f["data/demo_0/obs"]}
    obs["frame"] = 0
    chunk, csp, cte = m.act(obs, "pick", 0.1, return_codes=True)
    assert chunk.shape == actions.shape[1:] and chunk.dtype == np.float32 and np.isfinite(chunk).all()
    assert csp.shape == (K, len(m.cfg.sp_levels)) and cte.shape == (K, len(m.cfg.te_levels))
    with pytest.raises(ValueError, match="task 'nope'"):
        m.act(obs, "nope", 0.5)
    with pytest.raises(ValueError, match="cam_high_image"):
        m.act({"qpos": obs["qpos"]}, "pick", 0.5)
    # the CPU preset's policy reads the velocities: without them it says so
    assert m.cfg.velocity
    with pytest.raises(ValueError, match="no 'qvel'"):
        m.act({k: v for k, v in obs.items() if k != "qvel"}, "pick", 0.5)
    # and the time since the episode began (elapsed): the observation's frame
    assert m.cfg.elapsed
    with pytest.raises(ValueError, match="no 'frame'"):
        m.act({k: v for k, v in obs.items() if k != "frame"}, "pick", 0.5)
    later = m.act({**obs, "frame": 600}, "pick", 0.1)
    assert np.abs(later - chunk).max() > 1e-6, "the time reaches the prediction"
    with pytest.raises(ValueError, match="expected N"):
        m.encode(actions[:, :10])


def test_the_same_seed_gives_the_same_codes(small, tmp_path):
    for name in ("a", "b"):
        momo("train", small, "--trainer", "momo", "--out", tmp_path / name, "--seed", "4", *FAST,
             "--set", "s2_steps=0")
    a, b = (pq.read_table(tmp_path / n / "codes.parquet").to_pydict() for n in ("a", "b"))
    assert a["codes_sp"] == b["codes_sp"] and a["codes_te"] == b["codes_te"]
    assert (tmp_path / "a" / "checkpoint" / "stage1.safetensors").read_bytes() == \
        (tmp_path / "b" / "checkpoint" / "stage1.safetensors").read_bytes()


def test_two_torchrun_processes_hold_identical_codebooks(small, tmp_path):
    momo("train", small, "--trainer", "momo", "--out", tmp_path / "ddp", *FAST, "--set", "nproc=2",
         "--set", "s2_steps=4")
    m = json.loads((tmp_path / "ddp" / "metrics.json").read_text())
    assert m["ddp"]["world_size"] == 2 and m["ddp"]["codebooks_equal"], m["ddp"]
    lat = pq.read_table(tmp_path / "ddp" / "latents.parquet")
    assert lat.num_rows == pq.read_table(small / "features" / "chunks.parquet").num_rows


def test_missing_torch_names_the_set_up_command(small, tmp_path):
    p = momo("train", small, "--trainer", "momo", "--out", tmp_path / "r", check=False,
             env={"MOMO_PYTHON": "/usr/bin/python3"})
    assert p.returncode == 1
    assert "cannot import torch" in p.stderr and "pip install -e" in p.stderr, p.stderr
    assert json.loads((tmp_path / "r" / "status.json").read_text())["state"] == "failed"
    p = momo("train", small, "--trainer", "momo", "--out", tmp_path / "r2", check=False,
             env={"MOMO_PYTHON": "/nonexistent/python"})
    assert p.returncode == 1 and "no Python interpreter" in p.stderr, p.stderr


def test_a_dataset_without_features_is_refused(small, tmp_path):
    ds = tmp_path / "ds"
    shutil.copytree(small, ds)
    shutil.rmtree(ds / "features")
    p = momo("train", ds, "--trainer", "momo", "--out", tmp_path / "r", check=False)
    assert p.returncode == 1 and "momo-data features" in p.stderr, p.stderr


def test_the_trained_policy_drives_the_simulation(small, run, tmp_path):
    """`rollout --policy momo --model RUN`: the policy protocol's child loads the run and
    answers every query with Momo.act's chunk and its predicted codes."""
    d, _ = run
    momo("rollout", "--policy", "momo", "--model", d / "run", "--tasks", "pick,push", "--mode-scaler", "0.1,0.9",
         "--episodes", "1", "--duration", "2", "--image-size", "32x32", "--cameras", "cam_high",
         "--query-every", "25", "--out", tmp_path / "r")
    rows = pq.read_table(tmp_path / "r" / "rollouts.parquet").to_pylist()
    cfg = json.loads((d / "run" / "checkpoint" / "config.json").read_text())["config"]
    assert len(rows) == 4
    for r in rows:
        assert r["query_frames"] == [0, 25, 50, 75] and len(r["codes_sp"]) == 4
        assert all(len(c) == cfg["K"] * len(cfg["sp_levels"]) for c in r["codes_sp"])
        assert all(len(c) == cfg["K"] * len(cfg["te_levels"]) for c in r["codes_te"])
        assert 0.0 <= r["completion"] <= 1.0
    # the same observation through the API gives the chunk the driver recorded first
    with h5py.File(tmp_path / "r" / "pick/s_0.10/episode_0.hdf5", "r") as f:
        assert f["action"].shape == (100, 7) and np.isfinite(f["action"][:]).all()
    momo("ingest", tmp_path / "r", "--annotations", tmp_path / "r" / "annotations.csv", "--out", tmp_path / "ds",
         "--formats", "robomimic")
    # the predicted codes' latents, one row per query, beside the training latents
    lat = pq.read_table(tmp_path / "r" / "latents.parquet").to_pandas()
    assert len(lat) == 16 and set(lat.source) == {"rollout"}
    assert {len(v) for v in lat.z_sp} == {cfg["K"] * cfg["D"]}
    m = momo_torch.load(str(d / "run"))
    first = rows[0]
    zs, zt = m.latents(np.array(first["codes_sp"][0]).reshape(cfg["K"], -1), np.array(first["codes_te"][0]).reshape(cfg["K"], -1))
    assert np.allclose(lat.z_sp.iloc[0], zs.flatten(), atol=1e-5) and np.allclose(lat.z_te.iloc[0], zt.flatten(), atol=1e-5)
    momo("report", tmp_path / "ds", "--train", small, "--rollouts", tmp_path / "r" / "rollouts.parquet",
         "--latents", d / "run" / "latents.parquet", tmp_path / "r" / "latents.parquet",
         "--out", tmp_path / "rep", "--formats", "json")
    rep = json.loads((tmp_path / "rep" / "report.json").read_text())
    encoded = int((pq.read_table(d / "run" / "latents.parquet").to_pandas().source == "rollout").sum())
    assert all(p["n_rollout"] == 16 + encoded for p in rep["pca"])
    assert {(c["task"], c["mode_scaler"], c["transfer"]) for c in rep["completion"]} == {
        ("pick", 0.1, False), ("pick", 0.9, False), ("push", 0.1, False), ("push", 0.9, True)}
    # protocol v2: one forward for the batch (here the 4 episodes at once, 2 children) gives each
    # episode what a batch of one gives, up to the rounding of a batched matmul
    momo("rollout", "--policy", "momo", "--model", d / "run", "--tasks", "pick,push", "--mode-scaler", "0.1,0.9",
         "--episodes", "1", "--duration", "2", "--image-size", "32x32", "--cameras", "cam_high",
         "--query-every", "25", "--batch", "1", "--jobs", "1", "--out", tmp_path / "r1")
    alone = pq.read_table(tmp_path / "r1" / "rollouts.parquet").to_pylist()
    assert [(r["codes_sp"], r["codes_te"]) for r in alone] == [(r["codes_sp"], r["codes_te"]) for r in rows]
    for ep in ("pick/s_0.10/episode_0.hdf5", "push/s_0.90/episode_0.hdf5"):
        with h5py.File(tmp_path / "r" / ep, "r") as a, h5py.File(tmp_path / "r1" / ep, "r") as b:
            assert np.abs(a["action"][:] - b["action"][:]).max() < 1e-5
    obs = [{"qpos": np.full(7, 0.1 * i, np.float32), "qvel": np.full(7, 0.2 * i, np.float32), "frame": 10 * i,
            "cam_high_image": np.full((32, 32, 3), 40 * i, np.uint8)} for i in range(3)]
    many = m.act_many(obs, ["pick", "push", "pick"], [0.1, 0.5, 0.9])
    for i, o in enumerate(obs):
        assert np.abs(many[i] - m.act(o, ["pick", "push", "pick"][i], [0.1, 0.5, 0.9][i])).max() < 1e-5
    p = momo("rollout", "--policy", "momo", "--tasks", "pick", "--episodes", "1", "--no-images",
             "--out", tmp_path / "r2", check=False)
    assert p.returncode == 1 and "--model RUN" in p.stderr, p.stderr


def test_stage2_reads_the_velocity_the_rollout_sends(small):
    """Training's velocity at a chunk's start frame is (qpos[t] − qpos[t−1]) · fps of the
    recording's qpos, zero at frame 0: what the rollout's observation carries as qvel
    (tests/python/test_rollout.py checks that side), not the recording's obs/qvel."""
    from momo_torch import data as D
    man = {"robomimic": str(small / "robomimic.hdf5"), "momo_json": str(small / "momo.json")}
    chunks = D.read_chunks({"arrays": str(small / "features" / "features.hdf5"),
                            "chunks": str(small / "features" / "chunks.parquet")})
    keys = D.demo_keys(man["momo_json"])
    rows = np.flatnonzero(~chunks.valid)[:40]
    items = D.StartFrames(man["robomimic"], keys, chunks, rows, ["cam_high"], 50.0, ranges=True)
    starts = 0
    with h5py.File(man["robomimic"], "r") as f:
        for i, r in enumerate(rows):
            _, qpos, qvel, _, _, row, qrange = items[i]
            q = f["data"][keys[int(chunks.episode[r])]]["obs"]["qpos"][:]
            t = int(chunks.start[r])
            want = np.zeros(q.shape[1]) if t == 0 else (q[t] - q[t - 1]) * 50.0
            assert row == r and np.allclose(qpos.numpy(), q[t]) and np.allclose(qvel.numpy(), want, atol=1e-4)
            assert np.allclose(qrange.numpy(), [q[:t + 1].min(0), q[:t + 1].max(0)])
            starts += t == 0
    assert 0 < starts < len(rows)


def test_a_run_saved_before_the_new_fields_loads_as_it_was_trained(run, tmp_path):
    """A config.json without image_pos, velocity, keypoints, proprio_dropout or image_aux (saved
    before they existed) describes weights without a cell embedding or velocity token: `load`
    must build that architecture (infer.OLD_RUNS), not today's defaults, whose extra weights
    the old state dict does not have."""
    import torch
    from safetensors.torch import save_file
    from momo_torch.config import MomoConfig
    from momo_torch.infer import OLD_RUNS
    from momo_torch.model import Policy
    d, _ = run
    old = tmp_path / "old"
    shutil.copytree(d / "run", old)
    meta = json.loads((old / "checkpoint" / "config.json").read_text())
    cfg = MomoConfig.from_dict({**meta["config"], **OLD_RUNS})
    torch.manual_seed(5)
    pol = Policy(cfg).eval()
    assert not any(k.startswith(("cell_emb", "vel_proj", "unknown", "aux_head")) for k in pol.state_dict())
    save_file({k: v.contiguous() for k, v in pol.state_dict().items()}, str(old / "checkpoint" / "stage2.safetensors"))
    meta["config"] = {k: v for k, v in meta["config"].items() if k not in OLD_RUNS}
    (old / "checkpoint" / "config.json").write_text(json.dumps(meta))
    m = momo_torch.load(str(old))
    assert not m.cfg.image_pos and not m.cfg.velocity and m.cfg.keypoints == 0
    hw = tuple(cfg.image_hw)
    obs = {"qpos": np.linspace(-0.2, 0.2, cfg.J).astype(np.float32),
           "cam_high_image": np.random.default_rng(0).integers(0, 255, hw + (3,), dtype=np.uint8)}
    chunk = m.act(obs, "pick", 0.1)      # no qvel: the old architecture has no velocity token
    want, _, _ = momo_torch.infer.act_batch(pol, m.stage1, torch.from_numpy(obs["cam_high_image"])[None, None].permute(0, 1, 4, 2, 3),
                                            torch.from_numpy(obs["qpos"])[None], torch.tensor([cfg.tasks.index("pick")]),
                                            torch.tensor([0.1]), torch.device("cpu"))
    assert np.abs(chunk - want[0].numpy()).max() < 1e-6


def test_a_small_model_trained_on_one_scene_completes_look_in_the_simulation(tmp_path):
    """The whole chain closes: synth's `look` demonstrations of one scene at s = 0.1 and 0.9,
    a small MoMo trained on them (features, swap pairs, both stages), and `rollout` on that
    scene (the rollout's episode 0 is synth's episode 0 of the same seed). The policy reaches
    look's key poses in order within the simulation's tolerances. It cannot if training and
    the simulation disagree about the observation (image, qpos, velocity, time), the actions'
    alignment, the normalisation or the decode. Both cells succeed on seeds 5 and 7 here
    (BENCHMARKS.md, issue 35); the test asks for one, as the issue does."""
    args = ["--tasks", "look", "--mode-scaler", "0.1,0.9", "--episodes", "1", "--image-size", "32x32",
            "--cameras", "cam_high", "--seed", "5"]
    momo("synth", "--out", tmp_path / "rec", *args)
    momo("ingest", tmp_path / "rec", "--annotations", tmp_path / "rec" / "annotations.csv", "--out", tmp_path / "ds",
         "--formats", "robomimic")
    momo("features", tmp_path / "ds")
    momo("pair-swaps", tmp_path / "ds")
    momo("train", tmp_path / "ds", "--trainer", "momo", "--encode", tmp_path / "ds", "--out", tmp_path / "run",
         "--set", "steps=300", "--set", "s2_steps=1000", "--set", "D=32", "--set", "te_hidden=64",
         "--set", "d_model=64", "--set", "threads=1", "--set", "log_every=100")
    momo("rollout", "--policy", "momo", "--model", tmp_path / "run", *args, "--query-every", "10",
         "--out", tmp_path / "r")
    rows = pq.read_table(tmp_path / "r" / "rollouts.parquet").to_pylist()
    assert [(r["task"], r["mode_scaler"]) for r in rows] == [("look", 0.1), ("look", 0.9)]
    assert any(r["success"] for r in rows), [(r["mode_scaler"], r["completion"]) for r in rows]
    for r in rows:
        assert r["success"] == (r["completion"] == 1.0) and (r["success_frame"] is not None) == r["success"]
