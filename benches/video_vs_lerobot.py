"""Benchmark: camera frames as video. momo-data's H.264 encoder against LeRobot 0.4.4's own
encoder (`encode_video_frames`, PyAV: its default libsvtav1 AV1 with g=2 crf=30, and libx264
H.264 with the same g and crf) on the same frames, with bytes and PSNR of each against PNG; and
`ingest --lerobot-images video` against `png` on the same recordings, interleaved.

    $LEROBOT_VENV/bin/python benches/video_vs_lerobot.py [--work /tmp/bench-video] [--duration 6]

Runs in the LeRobot venv (tests/run.sh makes it: lerobot, av, PIL). Input: `momo-data synth`
JPEG ALOHA episodes, 2 cameras at 480x640, one task x 2 modes.
"""

import argparse
import io
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import av
import numpy as np
import pyarrow.parquet as pq
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
BIN = ROOT / "target" / "release" / "momo-data"


def momo(*args):
    t0 = time.perf_counter()
    p = subprocess.run([str(BIN), *map(str, args)], capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"momo-data {args} failed: {p.stderr}")
    subprocess.run(["sync"], check=True)
    return time.perf_counter() - t0


def du(path):
    return sum(p.stat().st_size for p in Path(path).rglob("*") if p.is_file())


def psnr_of(mp4, frames):
    with av.open(str(mp4)) as c:
        got = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    assert len(got) == len(frames), (mp4, len(got), len(frames))
    mse = np.mean([((g.astype(np.float64) - s) ** 2).mean() for g, s in zip(got, frames)])
    return 10 * np.log10(255.0 ** 2 / mse)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", type=Path, default=Path("/tmp/bench-video"))
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--rounds", type=int, default=2)
    a = ap.parse_args()
    shutil.rmtree(a.work, ignore_errors=True)
    a.work.mkdir(parents=True)
    rec = a.work / "rec"
    momo("synth", "--out", rec, "--tasks", "pick", "--episodes", "1", "--duration", a.duration,
         "--image-size", "480x640")
    opts = ["--annotations", rec / "annotations.csv", "--formats", "lerobot"]

    print("## ingest, LeRobot only, interleaved\n")
    print("| run | wall s | lerobot/ bytes |\n|---|---:|---:|")
    for r in range(a.rounds):
        for how in ("png", "video"):
            out = a.work / f"ds_{how}"
            shutil.rmtree(out, ignore_errors=True)
            t = momo("ingest", rec, *opts, "--lerobot-images", how, "--out", out)
            print(f"| round {r + 1}: --lerobot-images {how} | {t:.2f} | {du(out / 'lerobot'):,} |")

    # The frames of one episode's camera, as the PNG dataset holds them (= the video's source).
    data = a.work / "ds_png" / "lerobot" / "data" / "chunk-000" / "file-000.parquet"
    t = pq.read_table(data, columns=["episode_index", "observation.images.cam_high"])
    cells = [c["bytes"] for c, e in zip(t.column(1).to_pylist(), t.column(0).to_pylist()) if e == 0]
    frames = [np.array(Image.open(io.BytesIO(b)).convert("RGB")) for b in cells]
    n, (h, w) = len(frames), frames[0].shape[:2]
    raw = a.work / "frames.rgb"
    raw.write_bytes(np.stack(frames).tobytes())
    imgs = a.work / "imgs"
    imgs.mkdir()
    for i, b in enumerate(cells):
        (imgs / f"frame-{i:06d}.png").write_bytes(b)

    p = subprocess.run(["cargo", "bench", "-q", "--bench", "video", "--", str(raw), str(n), str(h), str(w),
                        str(a.work / "momo.mp4")], cwd=ROOT, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(p.stderr)
    m = json.loads(p.stdout.strip().splitlines()[-1])

    from lerobot.datasets.video_utils import encode_video_frames
    rows = [("momo-data H.264 (OpenH264, QP 26, g=2, 1 thread)", m["h264_ms_per_frame"], m["h264_bytes"],
             psnr_of(a.work / "momo.mp4", frames))]
    for codec in ("libsvtav1", "h264"):
        out = a.work / f"lerobot_{codec}.mp4"
        t0 = time.perf_counter()
        encode_video_frames(imgs, out, fps=50, vcodec=codec, overwrite=True)
        ms = (time.perf_counter() - t0) * 1e3 / n
        rows.append((f"LeRobot encode_video_frames vcodec={codec} (g=2, crf=30; reads its PNGs)", ms,
                     out.stat().st_size, psnr_of(out, frames)))
    rows.append(("PNG cells (--lerobot-images png; momo-data, 1 thread)", m["png_ms_per_frame"], m["png_bytes"],
                 float("inf")))

    print(f"\n## one camera, {n} frames of {h}x{w}\n")
    print("| encoder | ms / frame | bytes | bytes vs PNG | PSNR dB |\n|---|---:|---:|---:|---:|")
    for name, ms, size, q in rows:
        print(f"| {name} | {ms:.2f} | {size:,} | {size / m['png_bytes']:.3f} | {q:.1f} |")


if __name__ == "__main__":
    main()
