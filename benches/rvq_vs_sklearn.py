"""The built-in rvq trainer against the route a user would take in Python: the same two streams
(waveform pooled to 20 positions, DCT features), each centred and scaled, residual k-means with
scikit-learn's KMeans (Lloyd, k-means++, one init) at the paper's stacks, then the latents
written with pyarrow. Same chunks, same number of Lloyd iterations, one run each.

    .venv/bin/python benches/rvq_vs_sklearn.py --episodes 10 --iterations 10
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from sklearn.cluster import KMeans

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(os.environ.get("MOMO_BIN", ROOT / "target" / "release" / "momo-data"))


def momo(*a):
    subprocess.run([str(BIN), *map(str, a)], check=True, capture_output=True)


def python_route(ds, out, iterations, seed):
    t0 = time.perf_counter()
    with h5py.File(ds / "features" / "features.hdf5") as f:
        actions = f["actions"][:].astype(np.float64)
        dct = f["dct"][:].astype(np.float64)
        ids = f["chunk_id"][:]
    n, t, j = actions.shape
    bins = [(i * t // 20, (i + 1) * t // 20) for i in range(20)]
    sp = np.stack([actions[:, a:b].mean(1) for a, b in bins], 1).reshape(n, -1)
    te = dct.reshape(n, -1)
    cols = {"chunk_id": ids}
    for name, x, ks in (("sp", sp, [64, 512, 512, 512]), ("te", te, [256] * 4)):
        r = x - x.mean(0)
        r /= np.sqrt((r ** 2).mean())
        z = np.zeros_like(r)
        codes = []
        for lv, k in enumerate(ks):
            km = KMeans(min(k, n), n_init=1, max_iter=iterations, tol=1e-4, random_state=seed + lv,
                        algorithm="lloyd").fit(r)
            c = km.predict(r)
            r = r - km.cluster_centers_[c]
            z += km.cluster_centers_[c]
            codes.append(c)
        cols["z_" + name] = pa.array(list(z.astype(np.float32)), type=pa.list_(pa.float32()))
        cols["codes_" + name] = pa.array(list(np.stack(codes, 1).astype(np.int64)),
                                         type=pa.list_(pa.int64()))
    pq.write_table(pa.table(cols), out)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--iterations", type=int, default=10)
    ap.add_argument("--work", default="bench-work/rvq")
    a = ap.parse_args()
    w = Path(a.work)
    shutil.rmtree(w, ignore_errors=True)
    w.mkdir(parents=True)
    momo("synth", "--out", w / "rec", "--episodes", a.episodes, "--no-images")
    momo("ingest", w / "rec", "--annotations", w / "rec" / "annotations.csv", "--out", w / "ds",
         "--formats", "robomimic")
    momo("features", w / "ds")
    momo("pair-swaps", w / "ds")
    n = pq.read_metadata(w / "ds" / "features" / "chunks.parquet").num_rows
    t0 = time.perf_counter()
    momo("train", w / "ds", "--out", w / "run", "--set", f"iterations={a.iterations}")
    ours = time.perf_counter() - t0
    py = python_route(w / "ds", w / "py_latents.parquet", a.iterations, 0)
    print(json.dumps({"chunks": n, "iterations": a.iterations, "momo_data_s": round(ours, 2),
                      "sklearn_s": round(py, 2), "speedup": round(py / ours, 2)}))


if __name__ == "__main__":
    sys.exit(main())
