"""What the MoMo trainer reads, through momo-data's contracts only: `features/features.hdf5`
(chunk actions N × T × J and their DCT N × C × J, as `momo-data features` wrote them),
`features/chunks.parquet` (split, mode, metrics per chunk), `features/swap_pairs.parquet` (base,
donor), and `robomimic.hdf5` (the start frame of each chunk for Stage 2, read one item at a time).
"""
from __future__ import annotations

import json
from dataclasses import dataclass

import h5py
import numpy as np
import pyarrow.parquet as pq
import torch


def _s(x):
    return x.decode() if isinstance(x, bytes) else str(x)


@dataclass
class Chunks:
    """Every chunk of a dataset, in chunk order (row r of every array is chunk_id[r])."""
    actions: np.ndarray        # N × T × J float32, raw joint positions
    dct: np.ndarray            # N × C × J float32
    chunk_id: np.ndarray
    episode: np.ndarray
    start: np.ndarray
    task: np.ndarray           # task index into `tasks`
    s: np.ndarray              # mode scaler
    mode: np.ndarray           # 0 = A, 1 = B (from s when the mode is not annotated)
    valid: np.ndarray          # bool: the chunk's episode is in the valid split
    speed: np.ndarray          # speed_mean of the chunk (features' metric)
    tasks: list
    joint_names: list
    params: dict               # chunk, stride, dct_coeffs, dct_norm, fps, pad

    def __len__(self):
        return len(self.chunk_id)


def read_chunks(features):
    """Read `features.hdf5` and `chunks.parquet` of a manifest's `features` entry."""
    with h5py.File(features["arrays"], "r") as f:
        actions = f["actions"][:].astype(np.float32)
        dct = f["dct"][:].astype(np.float32)
        chunk_id = f["chunk_id"][:].astype(np.int64)
        episode = f["episode_index"][:].astype(np.int64)
        start = f["start_frame"][:].astype(np.int64)
        task = f["task_index"][:].astype(np.int64)
        s = f["mode_scaler"][:].astype(np.float64)
        a = f.attrs
        tasks = [_s(t) for t in a["tasks"]]
        joints = [_s(j) for j in a["joint_names"]]
        params = dict(chunk=int(a["chunk"]), stride=int(a["stride"]), dct_coeffs=int(a["dct_coeffs"]),
                      dct_norm=_s(a["dct_norm"]), fps=float(a["fps"]), pad=bool(a["pad"]))
    t = pq.read_table(features["chunks"], columns=["chunk_id", "mode", "split", "speed_mean"]).to_pydict()
    if t["chunk_id"] != chunk_id.tolist():
        raise ValueError(f"{features['chunks']}: chunk_id differs from {features['arrays']}'s")
    mode = np.array([(m == "B") if m in ("A", "B") else (sc < 0.5) for m, sc in zip(t["mode"], s)], dtype=np.int64)
    valid = np.array([sp == "valid" for sp in t["split"]])
    return Chunks(actions, dct, chunk_id, episode, start, task, s, mode, valid,
                  np.array(t["speed_mean"], dtype=np.float64), tasks, joints, params)


def read_pairs(path, chunks):
    """Swap pairs as rows of `chunks`: P × 2 (base, donor)."""
    if not path:
        return np.zeros((0, 2), dtype=np.int64)
    t = pq.read_table(path, columns=["base_chunk", "donor_chunk"]).to_pydict()
    row = {int(c): r for r, c in enumerate(chunks.chunk_id)}
    return np.array([[row[b], row[d]] for b, d in zip(t["base_chunk"], t["donor_chunk"])],
                    dtype=np.int64).reshape(-1, 2)


def cut_chunks(actions, chunk, stride, pad):
    """The chunks `momo-data features` cuts from one episode's T_e × J actions: a chunk every
    `stride` frames; with `pad`, chunks past the end repeat the last frame (robomimic's
    pad_seq_length), else only full chunks. Returns (starts, N × chunk × J)."""
    n = len(actions)
    if pad:
        starts = list(range(0, n, stride)) if n else []
    else:
        starts = list(range(0, n - chunk + 1, stride)) if n >= chunk else []
    out = np.empty((len(starts), chunk, actions.shape[1]), dtype=np.float32)
    for i, st in enumerate(starts):
        take = actions[st:st + chunk]
        out[i, :len(take)] = take
        out[i, len(take):] = actions[-1]
    return starts, out


def idle_tail(chunks, tol):
    """Rows in an episode's idle tail: its last chunks (by start frame), up to the first that
    moves, in which no joint leaves the chunk's first action by more than `tol`. Those chunks
    say "stay" from the pose the episode started in, so a policy trained on them is told both
    to go and to stay by one observation."""
    a = chunks.actions
    still = np.abs(a - a[:, :1]).max(axis=(1, 2)) <= tol
    out = np.zeros(len(a), dtype=bool)
    for e in np.unique(chunks.episode):
        rows = np.flatnonzero(chunks.episode == e)
        for r in rows[np.argsort(-chunks.start[rows], kind="stable")]:
            if not still[r]:
                break
            out[r] = True
    return out


def dct_of(actions, C, norm):
    """Eq. (1) on N × T × J actions in float64 (as features computes it) → N × C × J float32."""
    from .model import dct_matrix, delta_dct
    a = torch.as_tensor(actions, dtype=torch.float64)
    M = dct_matrix(a.shape[1], C, norm, dtype=torch.float64)
    return delta_dct(a, M).float().numpy()


def speed_mean(actions, fps):
    """features' speed_mean of N × T × J chunks: mean over steps of ‖Δq‖₂ of the six arm
    joints, × fps (rad/s)."""
    a = np.asarray(actions, dtype=np.float64)[:, :, :6]
    return np.linalg.norm(np.diff(a, axis=1), axis=2).mean(1) * fps


def dataset_episodes(momo_json):
    with open(momo_json) as f:
        m = json.load(f)
    return m


def velocity_of(qpos, t, fps):
    """The joint velocities at frame t of an episode's measured qpos (frames × J), as the
    rollout measures them: (qpos[t] − qpos[t−1]) · fps, zero at the first frame."""
    if t == 0:
        return np.zeros(qpos.shape[1], dtype=np.float32)
    return ((qpos[t] - qpos[t - 1]) * fps).astype(np.float32)


class StartFrames(torch.utils.data.Dataset):
    """Stage 2 items: the start frame of chunk rows `rows` from `robomimic.hdf5` — camera images
    (cams × 3 × H × W uint8), qpos, the joint velocities as the rollout measures them
    (`velocity_of`), task index, s, the chunk row, and with `ranges` the per-joint minimum and
    maximum of qpos over the episode's frames up to this one (2 × J; else 2 × 0, and only the
    two frames the velocity needs are read) — read from the file item by item (the file is
    opened lazily in each worker), so memory does not grow with the dataset."""

    def __init__(self, robomimic, demo_keys, chunks, rows, cameras, fps, ranges=False):
        self.path, self.demo_keys, self.c, self.rows, self.cameras = robomimic, demo_keys, chunks, rows, cameras
        self.fps, self.ranges = fps, ranges
        self.f = None

    def __len__(self):
        return len(self.rows)

    def __getitem__(self, i):
        if self.f is None:
            self.f = h5py.File(self.path, "r")
        r = int(self.rows[i])
        g = self.f["data"][self.demo_keys[int(self.c.episode[r])]]["obs"]
        t = int(self.c.start[r])
        past = g["qpos"][:t + 1] if self.ranges else g["qpos"][max(t - 1, 0):t + 1]
        q = past[-2:]
        qpos = torch.from_numpy(q[-1].astype(np.float32))
        qvel = torch.from_numpy(velocity_of(q, len(q) - 1, self.fps))
        qrange = (torch.from_numpy(np.stack([past.min(0), past.max(0)]).astype(np.float32)) if self.ranges
                  else torch.zeros(2, 0))
        if self.cameras:
            imgs = torch.from_numpy(np.stack([g[f"{cam}_image"][t] for cam in self.cameras])).permute(0, 3, 1, 2)
        else:
            imgs = torch.zeros(0, dtype=torch.uint8)
        return imgs, qpos, qvel, int(self.c.task[r]), float(self.c.s[r]), r, qrange


def cameras_of(robomimic):
    """Camera names (`<cam>_image` keys under the first demo's obs/) and the image H × W."""
    with h5py.File(robomimic, "r") as f:
        demos = list(f["data"])
        if not demos:
            return [], [0, 0]
        obs = f["data"][demos[0]]["obs"]
        cams = sorted(k[:-len("_image")] for k in obs if k.endswith("_image"))
        hw = list(obs[f"{cams[0]}_image"].shape[1:3]) if cams else [0, 0]
    return cams, hw


def demo_keys(momo_json):
    m = dataset_episodes(momo_json)
    return {int(e["index"]): e["demo_key"] for e in m["episodes"]}


def sample(rng, n, k):
    """k indices in [0, n), without replacement when possible."""
    return rng.choice(n, size=k, replace=k > n)
