"""Benchmark: `momo-data ingest` of ROS 2 MCAP recordings against the Python route
(benches/mcap_python_converter.py: mcap + mcap-ros2-support decoding, numpy interpolation,
the same h5py / pyarrow writers) on the same files, in one run; wall time and peak RSS.

    python benches/mcap_vs_python.py [--work /tmp/mcapbench --episodes 10]

Recordings: `momo-data synth --format mcap` — bimanual (4 JointState topics at 100 Hz with
jittered stamps), 2 cameras at 30 Hz, 480×640, 18 s each; written to 128×128 images.
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = ROOT / "target" / "release" / "momo-data"
sys.path.insert(0, str(ROOT / "benches"))
from ingest_vs_python import measure  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", type=Path, default=Path("/tmp/mcapbench"))
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--compress", default="jpeg", choices=["jpeg", "none", "noimages"])
    a = ap.parse_args()
    a.work.mkdir(parents=True, exist_ok=True)
    rec = a.work / f"rec_{a.compress}_{a.episodes}"
    if not rec.exists():
        images = ["--no-images"] if a.compress == "noimages" else ["--image-size", "480x640", "--compress", a.compress]
        subprocess.run([BIN, "synth", "--out", rec, "--format", "mcap", "--tasks", "pick", "--dof", "14",
                        "--episodes", str(a.episodes // 2), "--duration", "18", "--seed", "5", *images],
                       check=True, stdout=subprocess.DEVNULL)
    size = sum(p.stat().st_size for p in rec.rglob("*.mcap"))
    ours, ours_rss = measure([str(BIN), "ingest", str(rec), "--annotations", str(rec / "annotations.csv"),
                              "--out", str(a.work / "ds"), "--image-size", "128x128", "--force"])
    py, py_rss = measure([sys.executable, str(ROOT / "benches" / "mcap_python_converter.py"), str(rec),
                          str(a.work / "py"), "--image-size", "128x128"])
    print(json.dumps({"episodes": a.episodes, "compress": a.compress, "input_bytes": size,
                      "momo_data_s": ours, "momo_data_rss_mib": ours_rss,
                      "python_s": py, "python_rss_mib": py_rss, "speedup": py / ours}, indent=2))


if __name__ == "__main__":
    main()
