"""MoMo as a LeRobot policy plugin (trainers/momo/lerobot_plugin, distribution
`lerobot_policy_momo`) in the real lerobot 0.6.1: LeRobot discovers it, `lerobot-train
--policy.type=momo` (through `momo-data train --trainer lerobot-momo`, and directly) trains both
stages on a momo-data dataset, and the checkpoint it saves loads with `momo_torch.load` and rolls
out through both `rollout --policy lerobot` and `--policy momo` with the same actions (one model
implementation behind both routes). A dataset without swap pairs, and a LeRobot without the
plugin, are refused naming the fix.

tests/run.sh installs momo_torch and the plugin into the lerobot 0.6.1 venv (MOMO_LEROBOT06_PYTHON);
without it these tests are skipped, unless MOMO_REQUIRE_LEROBOT=1 (CI)."""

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
OFFLINE = {"HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1", "TOKENIZERS_PARALLELISM": "false"}


@pytest.fixture(scope="module")
def py06():
    return lerobot_python("MOMO_LEROBOT06_PYTHON", "0.6.1")


def ops(py, *args):
    p = subprocess.run([py, str(HERE / "lerobot_plugin_ops.py"), *map(str, args)], capture_output=True,
                       text=True, env=dict(os.environ, **OFFLINE))
    assert p.returncode == 0, f"{args}:\n{p.stderr[-4000:]}"
    return json.loads(p.stdout.strip().splitlines()[-1])


# a small model: the CPU preset's structure, narrower
SMALL = ["--set", "policy.d_model=32", "--set", "policy.heads=2", "--set", "policy.layers=1",
         "--set", "policy.D=32", "--set", "policy.te_hidden=64"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    d = tmp_path_factory.mktemp("plugin")
    momo("synth", "--out", d / "rec", "--tasks", "pick,look", "--episodes", "2", "--image-size", "32x32",
         "--cameras", "cam_high", "--duration", "3")
    momo("ingest", d / "rec", "--annotations", d / "rec" / "annotations.csv", "--out", d / "ds",
         "--formats", "robomimic,lerobot")
    momo("features", d / "ds")
    shutil.copytree(d / "ds", d / "nopairs")
    momo("pair-swaps", d / "ds")
    return d


@pytest.fixture(scope="module")
def run(dataset, py06):
    """Both stages trained by lerobot-train: 3 Stage 1 steps, then 3 of Stage 2."""
    env = dict(os.environ, MOMO_LEROBOT_PYTHON=py06, MOMO_PYTHON=py06, **OFFLINE)
    p = momo("train", dataset / "ds", "--trainer", "lerobot-momo", "--out", dataset / "run", "--json",
             "--set", "steps=6", "--set", "policy.steps=3", "--set", "batch_size=4", "--set", "log_freq=1",
             *SMALL, env=env, check=False)
    assert p.returncode == 0, p.stderr[-4000:]
    return dataset / "run", env


def test_lerobot_train_trains_both_stages_to_a_checkpoint_momo_torch_loads(run, py06):
    r, _ = run
    st = json.loads((r / "status.json").read_text())
    assert st["state"] == "succeeded" and {a["kind"] for a in st["artifacts"]} == {"checkpoint", "metrics"}
    cfg = json.loads((r / "checkpoint" / "config.json").read_text())
    assert cfg["type"] == "momo" and cfg["tasks"] == ["look", "pick"] and cfg["cameras"] == ["cam_high"]
    assert cfg["image_hw"] == [32, 32] and cfg["d_model"] == 32
    # the features' cut and joints went into the config, so the checkpoint stands alone
    assert cfg["joint_names"][0] == "waist" and cfg["stride"] >= 1
    # both stages logged: Stage 1's loss terms, then Stage 2's
    log = (r / "stderr.log").read_text()
    assert "stage1/recon" in log and "stage2/ce" in log
    got = ops(py06, "load", r)
    assert got["stage2"] and got["T"] == 100 and got["tasks"] == ["look", "pick"]
    assert got["chunk_params"]["chunk"] == 100 and got["chunk_params"]["stride"] == cfg["stride"]
    # lerobot-train's own output directory loads the same way
    assert ops(py06, "load", r / "lerobot")["stage2"]


def test_both_rollout_routes_give_the_same_actions(run, tmp_path):
    """`rollout --policy lerobot` (LeRobot's factory and processors, the plugin's
    predict_action_chunk) and `rollout --policy momo` (momo_torch.load) on the same checkpoint:
    one model, so the same commands (within the adapters' JSON rounding)."""
    r, env = run
    common = ["--tasks", "pick,look", "--mode-scaler", "0.1,0.9", "--episodes", "1", "--cameras", "cam_high",
              "--image-size", "32x32", "--duration", "1", "--query-every", "10"]
    for policy in ("lerobot", "momo"):
        p = momo("rollout", "--policy", policy, "--model", r, *common, "--out", tmp_path / policy, env=env,
                 check=False)
        assert p.returncode == 0, p.stderr[-3000:]
    rows = pq.read_table(tmp_path / "lerobot" / "rollouts.parquet").to_pylist()
    assert len(rows) == 4 and all(x["query_frames"] == list(range(0, 50, 10)) for x in rows)
    for ep in ("pick/s_0.10", "pick/s_0.90", "look/s_0.10", "look/s_0.90"):
        with h5py.File(tmp_path / "lerobot" / ep / "episode_0.hdf5", "r") as a, \
                h5py.File(tmp_path / "momo" / ep / "episode_0.hdf5", "r") as b:
            x, y = a["action"][:], b["action"][:]
        assert x.shape == (50, 7) and np.isfinite(x).all() and np.abs(x - x[0]).max() > 0
        np.testing.assert_allclose(x, y, atol=1e-4, err_msg=ep)


def test_s_comes_from_the_batch_or_the_config(run, py06):
    r, _ = run
    got = ops(py06, "scalers", r / "checkpoint")
    assert got["shape"] == [2, 100, 7]
    assert got["config_equals_batch"] and got["select_is_first"]
    assert got["s_changes_chunk"] > 0
    assert "no observation.mode_scaler and --policy.mode_scaler is not set" in got["no_s"]


def test_the_stage_schedule_gives_stage1_its_steps_then_stage2_the_rest(py06):
    """MomoStagesSchedulerConfig on an optimizer of one Stage 1 and one Stage 2 group."""
    got = ops(py06, "schedule")
    lrs = np.array(got["lrs"])
    assert (lrs[:4, 0] > 0).all() and (lrs[4:, 0] == 0).all()      # Stage 1: its 4 steps, then still
    assert (lrs[:4, 1] == 0).all() and (lrs[4:, 1] > 0).all()      # Stage 2: still, then the other 6
    assert lrs[0, 0] == pytest.approx(0.5e-3) and lrs[1, 0] == pytest.approx(1e-3)   # warm-up of 2
    assert lrs[4, 1] == pytest.approx(0.25e-3)
    assert "--steps=4 leaves no Stage 2 steps after --policy.steps=4" in got["refusal"]


def test_a_dataset_without_swap_pairs_is_refused_naming_pair_swaps(dataset, py06, tmp_path):
    env = dict(os.environ, MOMO_LEROBOT_PYTHON=py06, **OFFLINE)
    p = momo("train", dataset / "nopairs", "--trainer", "lerobot-momo", "--out", tmp_path / "r",
             "--set", "steps=4", "--set", "policy.steps=2", env=env, check=False)
    assert p.returncode == 1 and "momo-data pair-swaps" in p.stderr, p.stderr[-2000:]
    assert not (tmp_path / "r" / "checkpoint").exists()
    # lerobot-train itself, with the plugin: the policy refuses before the first step
    p = subprocess.run([py06, "-m", "lerobot.scripts.lerobot_train", "--dataset.repo_id=momo-data/nopairs",
                        f"--dataset.root={dataset / 'nopairs' / 'lerobot'}", "--policy.type=momo",
                        "--policy.device=cpu", "--policy.push_to_hub=false", f"--output_dir={tmp_path / 'lr'}",
                        "--steps=4", "--batch_size=2", "--wandb.enable=false", "--env_eval_freq=0"],
                       capture_output=True, text=True, env=env)
    assert p.returncode != 0
    assert f"{dataset / 'nopairs' / 'features' / 'swap_pairs.parquet'}: missing" in p.stderr
    assert "momo-data pair-swaps" in p.stderr
    assert not (tmp_path / "lr" / "checkpoints").exists()


def test_a_lerobot_without_the_plugin_is_refused_naming_it(run, dataset, tmp_path):
    """LeRobot 0.4.4's venv has no lerobot_policy_momo: training is refused before lerobot-train
    starts, and the adapter refuses the checkpoint, each naming the plugin."""
    py04 = lerobot_python("MOMO_LEROBOT_PYTHON", "0.4.4")
    r, _ = run
    env = dict(os.environ, MOMO_LEROBOT_PYTHON=py04, **OFFLINE)
    p = momo("train", dataset / "ds", "--trainer", "lerobot-momo", "--out", tmp_path / "t",
             "--set", "steps=4", "--set", "policy.steps=2", env=env, check=False)
    assert p.returncode == 1 and "policy type 'momo' is not one LeRobot knows" in p.stderr, p.stderr[-2000:]
    assert "trainers/momo/lerobot_plugin" in p.stderr
    p = momo("rollout", "--policy", "lerobot", "--model", r, "--tasks", "pick", "--mode-scaler", "0.5",
             "--episodes", "1", "--cameras", "cam_high", "--image-size", "32x32", "--duration", "1",
             "--out", tmp_path / "r", env=env, check=False)
    assert p.returncode == 1 and "type 'momo' is not a policy LeRobot knows" in p.stderr, p.stderr[-2000:]
    assert "lerobot_policy_momo" in p.stderr
    assert not (tmp_path / "r").exists()
