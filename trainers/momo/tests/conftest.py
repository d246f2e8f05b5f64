"""Fixtures of the MoMo model's tests: the momo-data binary and a small synthetic dataset
(synth → ingest → features → pair-swaps) made once per session. Run with a Python that has
torch (tests/run.sh uses the LeRobot test venv's): `python -m pytest trainers/momo/tests`."""
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
sys.path.insert(0, str(HERE.parent))
BIN = Path(os.environ.get("MOMO_BIN", ROOT / "target" / "release" / "momo-data"))

torch.set_num_threads(1)


def momo(*args, check=True, env=None):
    e = dict(os.environ, MOMO_PYTHON=sys.executable)
    e.update(env or {})
    p = subprocess.run([str(BIN), *map(str, args)], capture_output=True, text=True, env=e)
    if check and p.returncode != 0:
        raise AssertionError(f"momo-data {args} exited {p.returncode}:\n{p.stderr[-4000:]}")
    return p


@pytest.fixture(scope="session")
def small(tmp_path_factory):
    """Two episodes per task–mode cell of the paper's coverage, 6 s each, with cameras at
    32 × 32 (Stage 2 reads them), features and swap pairs."""
    assert BIN.exists(), f"{BIN} missing: cargo build --release first"
    d = tmp_path_factory.mktemp("momo_small")
    momo("synth", "--out", d / "rec", "--episodes", "2", "--duration", "6", "--image-size", "32x32",
         "--cameras", "cam_high", "--seed", "3")
    momo("ingest", d / "rec", "--annotations", d / "rec" / "annotations.csv", "--out", d / "ds",
         "--formats", "robomimic")
    momo("features", d / "ds")
    momo("pair-swaps", d / "ds")
    return d / "ds"


# A run small enough for a test: few steps, thin, one thread.
FAST = ["--set", "steps=40", "--set", "s2_steps=10", "--set", "D=32", "--set", "te_hidden=64",
        "--set", "d_model=32", "--set", "threads=1", "--set", "log_every=10"]
