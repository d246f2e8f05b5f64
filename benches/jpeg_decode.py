"""Benchmark: the camera path's JPEG shrink per frame, against its floor, in one run. For two
kinds of 480x640 frame — `momo-data synth` camera frames (ALOHA recordings as the benches ingest
them), the saturated, textured frames of tests/python/test_jpeg_resize.py at quality 50 and
4:2:0, and textured frames in muted colours with sensor noise at quality 75 (OpenCV's 4:2:0, the
bit rate of a real camera more than the synth frames' smooth shading) — it times, on one thread, per frame to 128x128:

- entropy (Huffman) decoding only: the floor under any decode;
- the full decode (zune-jpeg) + the RGB area resampler (the default before issue 24, forced by
  `MOMO_JPEG_FULL=1`);
- the default planes path (src/imaging/jpeg_planes.rs: planes shrunk before colour conversion);
- OpenCV: `cv2.resize(cv2.imdecode(...), INTER_AREA)`, what a Python converter runs.

    python benches/jpeg_decode.py [--work /tmp/jpeg-bench] [--repeats 30]
"""

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import cv2
import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BIN = ROOT / "target" / "release" / "momo-data"
sys.path.insert(0, str(ROOT / "tests" / "python"))


def synth_frames(work, n):
    rec = work / "rec"
    if not rec.exists():
        subprocess.run([BIN, "synth", "--out", rec, "--tasks", "pick", "--episodes", "1", "--duration", "18",
                        "--image-size", "480x640", "--seed", "5"], check=True, stdout=subprocess.DEVNULL)
    ep = sorted(rec.rglob("*.hdf5"))[0]
    out = []
    with h5py.File(ep, "r") as f:
        for cam in f["observations/images"]:
            rows = f[f"observations/images/{cam}"]
            for t in range(0, len(rows), max(1, len(rows) // (n // 2))):
                out.append(rows[t].tobytes())
    return out[:n]


def saturated_frames(n):
    from test_jpeg_resize import encode, scene
    return [encode(scene(480, 640, seed), "420", 50).tobytes() for seed in range(n)]


def textured_frames(n):
    """Muted shading, flat-coloured discs, a fine grain and sensor noise, quality 75."""
    rng = np.random.default_rng(3)
    y, x = np.mgrid[0:480, 0:640].astype(np.float32)
    out = []
    for k in range(n):
        img = np.stack([90 + 40 * np.sin(x / 37 + k) + 20 * np.cos(y / 23),
                        110 + 30 * np.sin((x + y) / 51),
                        100 + 35 * np.cos(y / 29 - k)], axis=-1)
        for _ in range(12):
            cx, cy, r = rng.integers(0, 640), rng.integers(0, 480), rng.integers(15, 80)
            img[(x - cx) ** 2 + (y - cy) ** 2 < r * r] = rng.integers(40, 200, 3)
        img += 8 * np.sin(x / 3.1 + y / 7.3)[..., None] + rng.normal(0, 4, img.shape)
        ok, buf = cv2.imencode(".jpg", np.clip(img, 0, 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 75])
        out.append(buf.tobytes())
    return out


def opencv_ms(frames, repeats):
    arrs = [np.frombuffer(f, np.uint8) for f in frames]
    best = []
    for _ in range(repeats):
        t = time.perf_counter()
        for a in arrs:
            cv2.resize(cv2.imdecode(a, cv2.IMREAD_COLOR), (128, 128), interpolation=cv2.INTER_AREA)
        best.append((time.perf_counter() - t) / len(arrs) * 1e3)
    return min(best)  # the fastest pass, as the Rust harness reports


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", type=Path, default=Path("/tmp/jpeg-bench"))
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--frames", type=int, default=40)
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    cv2.setNumThreads(1)
    subprocess.run(["cargo", "build", "--release", "--bench", "jpeg_decode", "-q"], cwd=ROOT, check=True)
    print("| frames | entropy only ms | full decode + resample ms | planes path ms | OpenCV ms | full / floor | planes / floor |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, frames in [("synth camera frames", synth_frames(args.work, args.frames)),
                         ("saturated test scenes, q50 4:2:0", saturated_frames(args.frames // 4)),
                         ("textured muted frames, q75 4:2:0", textured_frames(args.frames // 4))]:
        d = args.work / name.split()[0]
        d.mkdir(exist_ok=True)
        paths = []
        for i, f in enumerate(frames):
            p = d / f"{i:04}.jpg"
            p.write_bytes(f)
            paths.append(str(p))
        r = subprocess.run(["cargo", "bench", "-q", "--bench", "jpeg_decode", "--", "128x128", str(args.repeats),
                            *paths], cwd=ROOT, check=True, capture_output=True, text=True)
        j = json.loads(r.stdout.strip().splitlines()[-1])
        cv = opencv_ms(frames, args.repeats)
        print(f"| {name} ({j['frames']}) | {j['entropy_ms']:.3f} | {j['full_ms']:.3f} | {j['planes_ms']:.3f} | "
              f"{cv:.3f} | {j['full_ms'] / j['entropy_ms']:.2f}x | {j['planes_ms'] / j['entropy_ms']:.2f}x |")


if __name__ == "__main__":
    main()
