"""Benchmark: momo-data's PCA (randomized subspace iteration, f64 arithmetic on float32 rows)
against sklearn's PCA (svd_solver='auto' → randomized for this shape) on the same
50 000 × 5120 float32 latent matrix, in one run, at equal accuracy: both are scored against a
converged reference (sklearn randomized, float64, 40 power iterations).

    python benches/pca_vs_sklearn.py [--rows 50000 --cols 5120 --work /tmp/pcabench]

The Rust side is `benches/pca.rs` (`cargo bench --bench pca` builds and runs it).
"""

import argparse
import json
import subprocess
import time
from pathlib import Path

import numpy as np
from sklearn.decomposition import PCA

ROOT = Path(__file__).resolve().parents[1]


def latents(n, d, seed=0):
    """Latent-like rows: two dominant directions, a decaying spectrum of 14 more, noise, offset."""
    rng = np.random.default_rng(seed)
    k = 16
    basis = np.linalg.qr(rng.standard_normal((d, k)))[0]
    scales = np.array([12, 8] + list(np.geomspace(3, 0.5, k - 2)))
    x = (rng.standard_normal((n, k)) * scales) @ basis.T
    x += 0.3 * rng.standard_normal((n, d))
    x += 0.5
    return x.astype(np.float32)


def errors(components, proj, ref_components, ref_proj):
    return {"components_max_abs": float(np.abs(components - ref_components).max()),
            "projection_max_abs": float(np.abs(proj - ref_proj).max()),
            "projection_scale": float(np.abs(ref_proj).max())}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rows", type=int, default=50_000)
    ap.add_argument("--cols", type=int, default=5120)
    ap.add_argument("--work", type=Path, default=Path("/tmp/pcabench"))
    a = ap.parse_args()
    a.work.mkdir(parents=True, exist_ok=True)
    x = latents(a.rows, a.cols)
    raw = a.work / "x.f32"
    x.tofile(raw)
    head = 1000  # projections compared on the first rows

    # momo-data (Rust): build once, then time the fit + transform inside the process
    subprocess.run(["cargo", "bench", "--bench", "pca", "--no-run"], cwd=ROOT, check=True,
                   capture_output=True)
    out = a.work / "ours.json"
    subprocess.run(["cargo", "bench", "--bench", "pca", "--", str(raw), str(a.rows), str(a.cols),
                    "auto", str(out)], cwd=ROOT, check=True, capture_output=True)
    ours = json.loads(out.read_text())

    results = {"shape": [a.rows, a.cols]}
    t = time.perf_counter()
    sk32 = PCA(n_components=2, random_state=0).fit(x)
    p32 = sk32.transform(x)[:head]
    sk32_s = time.perf_counter() - t
    x64 = x.astype(np.float64)
    t = time.perf_counter()
    sk64 = PCA(n_components=2, random_state=0).fit(x64)
    p64 = sk64.transform(x64)[:head]
    sk64_s = time.perf_counter() - t
    ref = PCA(n_components=2, svd_solver="randomized", iterated_power=40, random_state=1).fit(x64)
    rp = ref.transform(x64[:head])

    oc = np.array(ours["components"]).reshape(2, a.cols)
    op = np.array(ours["projection_head"]).reshape(-1, 2)[:head]
    results["momo_data"] = {"seconds": ours["seconds"], "solver": ours["solver"],
                            "iterations": ours["iterations"], **errors(oc, op, ref.components_, rp)}
    results["sklearn_float32"] = {"seconds": sk32_s, "solver": sk32._fit_svd_solver,
                                  **errors(sk32.components_, p32, ref.components_, rp)}
    results["sklearn_float64"] = {"seconds": sk64_s, "solver": sk64._fit_svd_solver,
                                  **errors(sk64.components_, p64, ref.components_, rp)}
    results["speedup_vs_sklearn_float32"] = sk32_s / ours["seconds"]
    results["speedup_vs_sklearn_float64"] = sk64_s / ours["seconds"]
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
