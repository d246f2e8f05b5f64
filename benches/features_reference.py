"""The vectorized numpy/scipy route a user would take instead of `momo-data features` +
`momo-data pair-swaps --strategy phase`: the same chunks (T=100, stride 10, padded), the same DCT
(scipy.fft.dct / 2), the same motion metrics (numpy, batched product-of-exponentials FK), the same
outputs (chunks.parquet via pyarrow, features.hdf5 via h5py), then nearest-phase donors from one
seeded opposite-mode episode per base episode with the same cost.

    python benches/features_reference.py DATASET OUT_DIR
"""

import argparse
import json
from pathlib import Path

import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import scipy.fft

T, STRIDE, C, FPS, PAUSE = 100, 10, 16, 50.0, 0.05
SLIST = np.array([
    [0, 0, 1, 0, 0, 0], [0, 1, 0, -0.12705, 0, 0], [0, 1, 0, -0.42705, 0, 0.05955],
    [1, 0, 0, 0, 0.42705, 0], [0, 1, 0, -0.42705, 0, 0.35955], [1, 0, 0, 0, 0.42705, 0]], float)
M = np.array([[1, 0, 0, 0.536494], [0, 1, 0, 0], [0, 0, 1, 0.42705], [0, 0, 0, 1]], float)


def exp6_batch(s, th):
    """exp([S]θ) for a batch of angles (Rodrigues), shape (n, 4, 4)."""
    w, v = s[:3], s[3:]
    W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    W2 = W @ W
    st, ct = np.sin(th)[:, None, None], np.cos(th)[:, None, None]
    R = np.eye(3) + st * W + (1 - ct) * W2
    G = np.eye(3) * th[:, None, None] + (1 - ct) * W + (th[:, None, None] - st) * W2
    out = np.zeros((len(th), 4, 4))
    out[:, :3, :3] = R
    out[:, :3, 3] = G @ v
    out[:, 3, 3] = 1
    return out


def fk_batch(q):
    Tm = np.broadcast_to(np.eye(4), (len(q), 4, 4))
    for j in range(6):
        Tm = Tm @ exp6_batch(SLIST[j], q[:, j])
    return Tm @ M


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset", type=Path)
    ap.add_argument("out", type=Path)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    m = json.loads((args.dataset / "momo.json").read_text())
    episodes = m["episodes"]
    writer = None
    cid = 0
    chunk_rows = []  # (chunk_id, episode, start, task, mode, len)
    with h5py.File(args.dataset / "robomimic.hdf5", "r") as f, h5py.File(args.out / "features.hdf5", "w") as h:
        J = f[f"data/{episodes[0]['demo_key']}/actions"].shape[1]
        ha = h.create_dataset("actions", (0, T, J), maxshape=(None, T, J), dtype="f4", chunks=(256, T, J))
        hd = h.create_dataset("dct", (0, C, J), maxshape=(None, C, J), dtype="f4", chunks=(256, C, J))
        for b0 in range(0, len(episodes), 256):
            batch = episodes[b0:b0 + 256]
            wins, ids, eps, starts, phases, pitches, positions = [], [], [], [], [], [], []
            for e in batch:
                a = f[f"data/{e['demo_key']}/actions"][:].astype(np.float64)
                n = len(a)
                st = np.arange(0, n, STRIDE)
                idx = np.minimum(st[:, None] + np.arange(T)[None, :], n - 1)
                wins.append(a[idx])
                # Kinematics once per frame, then gathered into the windows.
                poses = fk_batch(a[:, :6])
                R = poses[:, :3, :3]
                pitch = np.degrees(np.arctan2(-R[:, 2, 0], np.hypot(R[:, 0, 0], R[:, 1, 0])))
                pitches.append(pitch[idx])
                positions.append(poses[:, :3, 3][idx])
                eps += [e["index"]] * len(st)
                starts += list(st)
                phases += list(st / (n - 1))
                for s in st:
                    chunk_rows.append((cid, e["index"], int(s), e["task"], e["mode"], n))
                    ids.append(cid)
                    cid += 1
            w = np.concatenate(wins)                      # (N, T, J)
            d = scipy.fft.dct(np.diff(w, axis=1), type=2, axis=1)[:, :C] / 2
            arm = w[:, :, :6]
            d1 = np.linalg.norm(np.diff(arm, axis=1), axis=2)
            d2 = np.linalg.norm(np.diff(arm, n=2, axis=1), axis=2)
            d3 = np.linalg.norm(np.diff(arm, n=3, axis=1), axis=2)
            pitch = np.concatenate(pitches)
            pos = np.concatenate(positions)
            ee = np.linalg.norm(np.diff(pos, axis=1), axis=2)
            cols = {
                "chunk_id": pa.array(ids, pa.int64()), "episode_index": pa.array(eps, pa.int64()),
                "start_frame": pa.array(starts, pa.int64()), "phase": pa.array(phases),
                "dct": pa.FixedSizeListArray.from_arrays(pa.array(d.reshape(-1)), C * J),
                "speed_mean": d1.mean(1) * FPS, "accel_mean": d2.mean(1) * FPS ** 2,
                "jerk_mean": d3.mean(1) * FPS ** 3, "pause_fraction": (d1 * FPS < PAUSE).mean(1),
                "path_length": d1.sum(1), "pitch_mean": pitch.mean(1), "pitch_end": pitch[:, -1],
                "ee_speed_mean": ee.mean(1) * FPS,
            }
            table = pa.table(cols)
            if writer is None:
                writer = pq.ParquetWriter(args.out / "chunks.parquet", table.schema, compression="snappy")
            writer.write_table(table)
            n0 = ha.shape[0]
            ha.resize(n0 + len(w), axis=0)
            ha[n0:] = w.astype(np.float32)
            hd.resize(n0 + len(w), axis=0)
            hd[n0:] = d.astype(np.float32)
        writer.close()

        # pair-swaps --strategy phase: one seeded opposite-mode donor episode per base episode.
        rng = np.random.default_rng(0)
        by_ep = {}
        for r in chunk_rows:
            by_ep.setdefault(r[1], []).append(r)
        actions = {}
        pairs = []
        for task in m["coverage"]["both_modes"]:
            task_eps = [e for e in episodes if e["task"] == task and e["mode"] in ("A", "B")]
            for e in task_eps:
                actions[e["index"]] = f[f"data/{e['demo_key']}/actions"][:, :6].astype(np.float64)
            for e in task_eps:
                pool = [o for o in task_eps if o["mode"] != e["mode"]]
                donor = pool[rng.integers(len(pool))]
                base_rows, donor_rows = by_ep[e["index"]], by_ep[donor["index"]]
                b_start = np.array([r[2] for r in base_rows])
                d_start = np.array([r[2] for r in donor_rows])
                b_ph = b_start / (e["length"] - 1)
                d_ph = d_start / (donor["length"] - 1)
                k = np.clip(np.searchsorted(d_ph, b_ph), 1, len(d_ph) - 1)
                k = np.where(np.abs(d_ph[k - 1] - b_ph) <= np.abs(d_ph[k] - b_ph), k - 1, k)
                a, da = actions[e["index"]], actions[donor["index"]]
                bi = np.minimum(b_start[:, None] + np.arange(T), len(a) - 1)
                di = np.minimum(d_start[k][:, None] + np.arange(T), len(da) - 1)
                cost = np.linalg.norm(a[bi] - da[di], axis=2).mean(1)
                pairs.append(pa.table({
                    "base_chunk": pa.array([r[0] for r in base_rows], pa.int64()),
                    "donor_chunk": pa.array([donor_rows[j][0] for j in k], pa.int64()),
                    "cost": cost}))
            actions.clear()
        pq.write_table(pa.concat_tables(pairs), args.out / "swap_pairs.parquet", compression="snappy")
    print(f"{cid} chunks, {sum(t.num_rows for t in pairs)} pairs")


if __name__ == "__main__":
    main()
