"""The converter a user would write instead of `momo-data ingest`: h5py + OpenCV + pyarrow,
shaped like openpi's `port_aloha` (one episode at a time, every frame of every camera decoded
into memory, then written). Produces the same two outputs: a Robomimic HDF5 with resized
images and a LeRobot-style Parquet data file with PNG frames and stats.

    python benches/python_converter.py RECORDINGS_DIR OUT_DIR --image-size 128x128
"""

import argparse
import json
from pathlib import Path

import cv2
import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq


def load_episode(path, size):
    with h5py.File(path, "r") as ep:
        out = {k: ep[k][:] for k in ["observations/qpos", "observations/qvel", "observations/effort", "action"] if k in ep}
        cams = sorted(ep["observations/images"].keys())
        images = {}
        for cam in cams:
            raw = ep[f"observations/images/{cam}"]
            frames = []
            for t in range(raw.shape[0]):
                img = cv2.imdecode(raw[t], 1) if raw.ndim == 2 else raw[t]
                frames.append(img)
            frames = np.stack(frames)  # the whole decoded episode, as port_aloha holds it
            h, w = size
            images[cam] = np.stack([cv2.resize(f, (w, h), interpolation=cv2.INTER_AREA) for f in frames])
    return out, images


def write_dataset(episodes, out):
    """Write (low-dim arrays, resized images) episodes as Robomimic HDF5 + a LeRobot-style
    Parquet file with PNG frames and per-episode stats; returns the episode count."""
    out.mkdir(parents=True, exist_ok=True)
    writer = None
    index = 0
    stats = []
    count = 0
    with h5py.File(out / "robomimic.hdf5", "w") as rm:
        data = rm.create_group("data")
        total = 0
        for i, (low, images) in enumerate(episodes):
            count += 1
            n = len(low["action"])
            g = data.create_group(f"demo_{i}")
            g.attrs["num_samples"] = n
            g.create_dataset("actions", data=low["action"])
            g.create_dataset("rewards", data=np.zeros(n, np.float32))
            dones = np.zeros(n, np.int64)
            dones[-1] = 1
            g.create_dataset("dones", data=dones)
            g.create_dataset("obs/qpos", data=low["observations/qpos"])
            g.create_dataset("obs/qvel", data=low["observations/qvel"])
            if "observations/effort" in low:
                g.create_dataset("obs/effort", data=low["observations/effort"])
            for cam, frames in images.items():
                g.create_dataset(f"obs/{cam}_image", data=frames, chunks=(1, *frames.shape[1:]))
            total += n
            # LeRobot-style frames table with PNG images.
            cols = {
                "observation.state": pa.FixedSizeListArray.from_arrays(pa.array(low["observations/qpos"].ravel()), low["observations/qpos"].shape[1]),
                "action": pa.FixedSizeListArray.from_arrays(pa.array(low["action"].ravel()), low["action"].shape[1]),
            }
            for cam, frames in images.items():
                pngs = [cv2.imencode(".png", f[..., ::-1])[1].tobytes() for f in frames]
                cols[f"observation.images.{cam}"] = pa.StructArray.from_arrays(
                    [pa.array(pngs, pa.binary()), pa.array([None] * n, pa.string())], ["bytes", "path"])
            cols["timestamp"] = pa.array(np.arange(n, dtype=np.float32) / 50)
            cols["frame_index"] = pa.array(np.arange(n, dtype=np.int64))
            cols["episode_index"] = pa.array(np.full(n, i, np.int64))
            cols["index"] = pa.array(np.arange(index, index + n, dtype=np.int64))
            index += n
            table = pa.table(cols)
            if writer is None:
                (out / "data").mkdir(exist_ok=True)
                writer = pq.ParquetWriter(out / "data" / "file-000.parquet", table.schema, compression="snappy")
            writer.write_table(table)
            q = low["observations/qpos"]
            stats.append({"mean": q.mean(0), "std": q.std(0), "min": q.min(0), "max": q.max(0),
                          "q": np.quantile(q, [0.01, 0.1, 0.5, 0.9, 0.99], axis=0)})
        data.attrs["total"] = total
        data.attrs["env_args"] = json.dumps({"env_name": "aloha", "type": 2, "env_kwargs": {}})
    if writer is not None:
        writer.close()
    return count


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("recordings", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--image-size", default="128x128")
    args = ap.parse_args()
    size = tuple(int(x) for x in args.image_size.split("x"))
    files = sorted(args.recordings.rglob("episode_*.hdf5"))
    n = write_dataset((load_episode(p, size) for p in files), args.out)
    print(f"converted {n} episodes")


if __name__ == "__main__":
    main()
