"""Shared fixtures: the momo-data binary, and ALOHA episodes written with h5py exactly as the
ALOHA / Interbotix recorders write them (the real writer, not ours)."""

import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("MOMO_BIN", ROOT / "target" / "release" / "momo-data"))


def momo(*args, check=True, env=None):
    """Run momo-data (in `env` when given); returns CompletedProcess (text)."""
    p = subprocess.run([str(BIN), *map(str, args)], capture_output=True, text=True, env=env)
    if check and p.returncode != 0:
        raise AssertionError(f"momo-data {args} exited {p.returncode}:\n{p.stderr}")
    return p


def lerobot_python(var, version):
    """The Python of the lerobot `version` venv named by `var` (tests/run.sh makes them); the
    test is skipped without it, or fails under MOMO_REQUIRE_LEROBOT=1 (CI)."""
    py = os.environ.get(var)
    if not py or not Path(py).exists():
        if os.environ.get("MOMO_REQUIRE_LEROBOT") == "1":
            pytest.fail(f"{var}={py!r}: no lerobot {version} venv (tests/run.sh makes it)")
        pytest.skip(f"no lerobot {version} venv (set {var}; tests/run.sh makes one)")
    return py


def wait_for_file(path, timeout=20):
    """Wait until `path` exists (a child process announcing itself); True if it did."""
    import time
    deadline = time.time() + timeout
    while not path.exists() and time.time() < deadline:
        time.sleep(0.05)
    return path.exists()


@pytest.fixture(scope="session")
def bin_path():
    assert BIN.exists(), f"{BIN} missing: run `cargo build --release` first (tests/run.sh does)"
    return BIN


def write_aloha_episode(path, T=120, dof=14, cams=("cam_high", "cam_low"), hw=(48, 64),
                        compress=False, effort=True, seed=0, qpos_width=None, action_len=None,
                        nan_at=None, omit=None):
    """Write an episode the way aloha_scripts/record_episodes.py (raw) or Interbotix's
    record_episodes.py with COMPRESS=True (cv2 JPEG, zero-padded, /compress_len) does.
    The keyword arguments after `seed` make deliberately broken files."""
    rng = np.random.default_rng(seed)
    qpos = rng.uniform(-1, 1, (T, qpos_width or dof)).astype(np.float32)
    qvel = rng.normal(0, 0.1, (T, dof)).astype(np.float32)
    eff = rng.normal(0, 1, (T, dof)).astype(np.float32)
    action = rng.uniform(-1, 1, (action_len or T, dof)).astype(np.float32)
    if nan_at is not None:
        qpos[nan_at] = np.nan
    h, w = hw
    images = {}
    for i, c in enumerate(cams):
        yy, xx = np.mgrid[0:h, 0:w]
        base = np.stack([(xx * 4 + i * 40) % 256, (yy * 5) % 256, np.full_like(xx, 90 + 30 * i)], -1)
        frames = np.stack([np.roll(base, t, axis=1) for t in range(T)]).astype(np.uint8)
        images[c] = frames
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w", rdcc_nbytes=1024 ** 2 * 2) as root:
        root.attrs["sim"] = False
        root.attrs["compress"] = compress
        obs = root.create_group("observations")
        img = obs.create_group("images")
        if compress:
            import cv2
            enc = {c: [cv2.imencode(".jpg", f, [cv2.IMWRITE_JPEG_QUALITY, 50])[1] for f in fr]
                   for c, fr in images.items()}
            padded = max(len(e) for es in enc.values() for e in es)
            compress_len = np.zeros((len(cams), T), dtype=np.float32)
            for ci, c in enumerate(cams):
                arr = np.zeros((T, padded), dtype=np.uint8)
                for t, e in enumerate(enc[c]):
                    arr[t, :len(e)] = e.ravel()
                    compress_len[ci, t] = len(e)
                img.create_dataset(c, (T, padded), dtype="uint8", chunks=(1, padded))[...] = arr
            root.create_dataset("compress_len", (len(cams), T))[...] = compress_len
        else:
            for c, fr in images.items():
                img.create_dataset(c, (T, h, w, 3), dtype="uint8", chunks=(1, h, w, 3))[...] = fr
        obs.create_dataset("qpos", qpos.shape)[...] = qpos
        obs.create_dataset("qvel", (T, dof))[...] = qvel
        if effort:
            obs.create_dataset("effort", (T, dof))[...] = eff
        root.create_dataset("action", action.shape)[...] = action
        if omit:
            del root[omit]
    return {"qpos": qpos, "qvel": qvel, "effort": eff, "action": action, "images": images}


@pytest.fixture
def aloha():
    return write_aloha_episode


def pytest_configure(config):
    # robomimic imports torch at import time; use the stand-in when torch is absent.
    try:
        import torch  # noqa: F401
    except ImportError:
        sys.path.insert(0, str(Path(__file__).parent / "torch_stub"))
