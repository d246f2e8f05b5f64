#!/usr/bin/env python3
"""An example external trainer for `momo-data train --trainer pipelines/trainers/example.toml`.

It follows the momo-data trainer protocol (README, "Trainers"):
  * read the run manifest named by $MOMO_MANIFEST (dataset, features and pairs paths, params,
    seed, output_dir);
  * print JSON lines on stdout: progress, log and artifact events;
  * write artifacts into output_dir: here latents.parquet (schemas/latents.table.json) and
    metrics.json.

The model is deliberately small and numpy-only (h5py and pyarrow only read and write the
contracts): a spatial stream (each chunk's action waveform average-pooled to `pool` positions)
and a temporal stream (the chunk's DCT features), each projected by PCA to `dim` components and
quantized by plain k-means with `codebook` centroids. Swap in PyTorch, JAX, ... the protocol
stays the same.
"""
import json
import os
import sys

import numpy as np


def emit(**event):
    print(json.dumps(event), flush=True)


def pca(x, dim):
    mean = x.mean(axis=0)
    _, _, vt = np.linalg.svd(x - mean, full_matrices=False)
    return mean, vt[: min(dim, vt.shape[0])]


def kmeans(x, k, iters, rng):
    k = min(k, len(x))
    cent = x[rng.choice(len(x), size=k, replace=False)].copy()
    for _ in range(iters):
        d = ((x[:, None, :] - cent[None, :, :]) ** 2).sum(-1)
        codes = d.argmin(1)
        for c in range(k):
            members = x[codes == c]
            if len(members):
                cent[c] = members.mean(0)
    d = ((x[:, None, :] - cent[None, :, :]) ** 2).sum(-1)
    return cent, d.argmin(1)


def main():
    import h5py
    import pyarrow as pa
    import pyarrow.parquet as pq

    manifest_path = os.environ.get("MOMO_MANIFEST")
    if not manifest_path:
        sys.exit("MOMO_MANIFEST is not set: run me through `momo-data train --trainer example.toml`")
    with open(manifest_path) as f:
        m = json.load(f)
    if m["protocol_version"] != 1:
        sys.exit(f"unsupported protocol version {m['protocol_version']}")
    if not m.get("features"):
        sys.exit("the dataset has no features/: run `momo-data features` first")
    params = m["params"]
    rng = np.random.default_rng(m["seed"])
    out = m["output_dir"]

    with h5py.File(m["features"]["arrays"], "r") as f:
        # one-dimensional datasets of array elements: ds[:] is N x T x J / N x C x J
        actions = f["actions"][:].astype(np.float64)
        dct = f["dct"][:].astype(np.float64)
        chunk_id = f["chunk_id"][:]
        episode = f["episode_index"][:]
        start = f["start_frame"][:]
        task_index = f["task_index"][:]
        scaler = f["mode_scaler"][:]
        tasks = [t.decode() if isinstance(t, bytes) else t for t in f.attrs["tasks"]]
    n, t_len, joints = actions.shape
    emit(type="log", message=f"{n} chunks of {t_len} x {joints}")

    pool = int(params["pool"])
    bins = [(i * t_len // pool, max((i + 1) * t_len // pool, i * t_len // pool + 1)) for i in range(pool)]
    spatial = np.stack([actions[:, a:b, :].mean(1) for a, b in bins], axis=1).reshape(n, -1)
    temporal = dct.reshape(n, -1)

    steps = 2 * int(params["iterations"])
    rows = {}
    metrics = {}
    for si, (name, x) in enumerate((("sp", spatial), ("te", temporal))):
        mean, comps = pca(x, int(params["dim"]))
        z = (x - mean) @ comps.T
        cent, codes = kmeans(z, int(params["codebook"]), int(params["iterations"]), rng)
        err = float(((z - cent[codes]) ** 2).sum() / max(((z - z.mean(0)) ** 2).sum(), 1e-12))
        metrics[f"{name}_relative_error"] = err
        rows[name] = (z.astype(np.float32), codes.astype(np.int64))
        emit(type="progress", step=(si + 1) * int(params["iterations"]), total=steps,
             metrics={f"{name}_relative_error": err})

    table = pa.table({
        "id": [f"train/{e}/{s}" for e, s in zip(episode, start)],
        "source": ["train"] * n,
        "task": [tasks[i] for i in task_index],
        "mode_scaler": scaler.astype(np.float64),
        "z_sp": pa.array(list(rows["sp"][0]), type=pa.list_(pa.float32())),
        "z_te": pa.array(list(rows["te"][0]), type=pa.list_(pa.float32())),
        "episode_index": episode.astype(np.int64),
        "chunk_id": chunk_id.astype(np.int64),
        "codes_sp": pa.array([[int(c)] for c in rows["sp"][1]], type=pa.list_(pa.int64())),
        "codes_te": pa.array([[int(c)] for c in rows["te"][1]], type=pa.list_(pa.int64())),
    })
    pq.write_table(table, os.path.join(out, "latents.parquet"))
    emit(type="artifact", kind="latents", path="latents.parquet")
    with open(os.path.join(out, "metrics.json"), "w") as f:
        json.dump(metrics, f, indent=2)
    emit(type="artifact", kind="metrics", path="metrics.json")
    if m.get("encode"):
        emit(type="log", message="this example does not encode rollouts (manifest.encode ignored)")
    print("example trainer done", file=sys.stderr)


if __name__ == "__main__":
    main()
