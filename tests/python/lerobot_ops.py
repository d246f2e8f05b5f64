"""LeRobot's own operations on a momo-data LeRobot dataset, run with the real lerobot (0.4.4 or
0.6.x, whichever the venv has: the two differ in how a dataset is reopened for appending and how
a video codec is named) and torch (in their own venv: tests/run.sh makes it). Invoked by test_lerobot.py as

    python lerobot_ops.py OP ARGS…   → prints one JSON object on stdout

OPs: version; info ROOT (meta/info.json through 0.6's DatasetInfo); load ROOT; epoch ROOT; delete ROOT OUT; split ROOT OUT; append ROOT; aggregate ROOT1 ROOT2 OUT;
twin ROOT OUT (write the same episodes with LeRobotDataset.create + add_frame + save_episode +
finalize, so the test can compare the two on disk; video cameras encoded by LeRobot as H.264);
frames ROOT ROBOMIMIC (decode every camera frame at every timestamp, with a ±2-frame
delta_timestamps window, and compare it with the Robomimic file's frame: PSNR); digest ROOT (a
hash of every item, key by key, and the loaded statistics).

Videos decode with LeRobot's PyAV backend: its default, torchcodec, needs the system's FFmpeg
libraries, which this machine lacks.
"""

import io
import json
import sys
from pathlib import Path

import numpy as np

from lerobot.datasets.lerobot_dataset import LeRobotDataset


def open_ds(root, **kw):
    return LeRobotDataset(repo_id=f"momo/{Path(root).name}", root=root, video_backend="pyav", **kw)


def summary(ds):
    stats = ds.meta.stats
    return {
        "episodes": ds.meta.total_episodes,
        "frames": ds.meta.total_frames,
        "len": len(ds),
        "features": sorted(ds.features),
        "stats": sorted(stats),
        "camera_stats": sorted(k for k in stats if k.startswith("observation.images.")),
        "tasks": sorted(ds.meta.tasks.index.tolist()),
    }


def frame_of(item, features):
    """A frame for add_frame from a dataset item (images back to HWC uint8)."""
    out = {"task": item["task"]}
    for k, v in features.items():
        if k in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
            continue
        x = item[k].numpy()
        if v["dtype"] in ("image", "video"):
            x = (np.clip(x, 0, 1) * 255).round().astype(np.uint8).transpose(1, 2, 0)
        else:
            x = x.astype(np.float32).reshape(v["shape"])
        out[k] = x
    return out


def main():
    op, args = sys.argv[1], sys.argv[2:]
    if op == "load":
        ds = open_ds(args[0])
        item = ds[0]
        s = summary(ds)
        s["item_keys"] = sorted(item)
        s["state0"] = item["observation.state"].tolist()
        s["task0"] = item["task"]
    elif op == "epoch":
        import torch
        ds = open_ds(args[0])
        fps = ds.meta.fps
        ds = open_ds(args[0], delta_timestamps={"action": [t / fps for t in range(10)]})
        loader = torch.utils.data.DataLoader(ds, batch_size=16, shuffle=True, num_workers=0)
        n = 0
        shapes = None
        for batch in loader:
            n += batch["action"].shape[0]
            shapes = {k: list(v.shape) for k, v in batch.items() if hasattr(v, "shape")}
        s = {"samples": n, "len": len(ds), "shapes": shapes}
    elif op == "delete":
        from lerobot.datasets.dataset_tools import delete_episodes
        ds = open_ds(args[0])
        new = delete_episodes(ds, [0, 2], output_dir=args[1], repo_id="momo/deleted")
        s = summary(open_ds(args[1]))
        s["returned"] = new.meta.total_episodes
    elif op == "split":
        from lerobot.datasets.dataset_tools import split_dataset
        ds = open_ds(args[0])
        parts = split_dataset(ds, {"train": 0.75, "val": 0.25}, output_dir=args[1])
        s = {name: summary(open_ds(p.root)) for name, p in parts.items()}
    elif op == "append":
        ds = open_ds(args[0])
        before = ds.meta.total_episodes
        items = [ds[i] for i in range(ds.meta.episodes[0]["length"])]
        # lerobot 0.6 opens a finished dataset read-only; appending goes through resume()
        if hasattr(LeRobotDataset, "resume"):
            ds = LeRobotDataset.resume(repo_id=f"momo/{Path(args[0]).name}", root=args[0], video_backend="pyav")
        for it in items:
            ds.add_frame(frame_of(it, ds.features))
        ds.save_episode()
        ds.finalize()
        s = summary(open_ds(args[0]))
        s["before"] = before
    elif op == "aggregate":
        from lerobot.datasets.aggregate import aggregate_datasets
        a, b, out = args
        aggregate_datasets(repo_ids=["momo/a", "momo/b"], aggr_repo_id="momo/ab",
                           roots=[Path(a), Path(b)], aggr_root=Path(out))
        s = summary(open_ds(out))
    elif op == "twin":
        src = open_ds(args[0])
        feats = {k: dict(v) for k, v in src.features.items()
                 if k not in ("timestamp", "frame_index", "episode_index", "index", "task_index")}
        for v in feats.values():
            v["shape"] = tuple(v["shape"])
        video = any(v["dtype"] == "video" for v in feats.values())
        for v in feats.values():
            v.pop("info", None)
        try:                    # lerobot 0.6: the codec is an encoder config
            from lerobot.configs.video import RGBEncoderConfig
            codec = {"rgb_encoder": RGBEncoderConfig(vcodec="h264")}
        except ImportError:     # 0.4
            codec = {"vcodec": "h264"}
        twin = LeRobotDataset.create(repo_id="momo/twin", fps=src.meta.fps, features=feats, root=args[1],
                                     robot_type=src.meta.robot_type, use_videos=video,
                                     image_writer_threads=0, video_backend="pyav", **codec)
        ep = None
        for i in range(len(src)):
            it = src[i]
            if ep is not None and int(it["episode_index"]) != ep:
                twin.save_episode()
            ep = int(it["episode_index"])
            twin.add_frame(frame_of(it, src.features))
        twin.save_episode()
        twin.finalize()
        s = summary(open_ds(args[1]))
    elif op == "frames":
        import h5py
        root, rm = args
        base = open_ds(root)
        fps = base.meta.fps
        cams = base.meta.video_keys or base.meta.camera_keys
        window = [k / fps for k in (-2, -1, 0, 1, 2)]
        ds = open_ds(root, delta_timestamps={c: window for c in cams})
        f = h5py.File(rm, "r")
        psnr, misplaced, checked = [], 0, 0
        for i in range(len(ds)):
            it = ds[i]
            ep, fi = int(it["episode_index"]), int(it["frame_index"])
            n = f[f"data/demo_{ep}"].attrs["num_samples"]
            for c in cams:
                src = f[f"data/demo_{ep}/obs/{c.removeprefix('observation.images.')}_image"]
                got = it[c].numpy()  # (5, C, H, W) in [0, 1]
                for w, d in enumerate((-2, -1, 0, 1, 2)):
                    t = min(max(fi + d, 0), n - 1)
                    g = got[w].transpose(1, 2, 0) * 255.0
                    p = lambda k: 10 * np.log10(255.0 ** 2 / max(((g - src[k].astype(np.float64)) ** 2).mean(), 1e-10))
                    psnr.append(p(t))
                    # a timing error: where a neighbour source frame differs from this one by
                    # more than the coding noise, it must not match the decoded frame better
                    for k in (t - 1, t + 1):
                        if 0 <= k < n:
                            apart = 10 * np.log10(255.0 ** 2 / max(((src[k].astype(np.float64) - src[t]) ** 2).mean(), 1e-10))
                            if apart < psnr[-1] - 3 and p(k) >= psnr[-1]:
                                misplaced += 1
                            checked += apart < psnr[-1] - 3
        files = {c: sorted({(int(e[f"videos/{c}/chunk_index"]), int(e[f"videos/{c}/file_index"]))
                            for e in base.meta.episodes}) for c in base.meta.video_keys}
        s = {"frames": len(psnr), "misplaced": misplaced, "timing_checked": int(checked), "min_psnr": float(np.min(psnr)), "mean_psnr": float(np.mean(psnr)),
             "files": {c: len(v) for c, v in files.items()}, "len": len(ds)}
    elif op == "info":
        # meta/info.json through lerobot 0.6's DatasetInfo (a dataclass that drops unknown keys
        # with a warning); 0.4 reads info.json as a plain dict.
        import dataclasses
        import logging
        try:
            from lerobot.datasets.utils import DatasetInfo
        except ImportError:
            DatasetInfo = None
        info = json.loads((Path(args[0]) / "meta/info.json").read_text())
        if DatasetInfo is None or not dataclasses.is_dataclass(DatasetInfo):
            s = {"dataclass": False}
        else:
            warned = []
            handler = logging.Handler()
            handler.emit = lambda r: warned.append(r.getMessage())
            logging.getLogger().addHandler(handler)
            logging.getLogger("lerobot").setLevel(logging.DEBUG)
            parsed = DatasetInfo.from_dict(info)
            logging.getLogger().removeHandler(handler)
            s = {"dataclass": True, "warnings": warned,
                 "fields": sorted(f.name for f in dataclasses.fields(parsed)),
                 "total_frames": parsed.total_frames, "features": sorted(parsed.features)}
    elif op == "version":
        import lerobot
        s = {"version": lerobot.__version__}
    elif op == "digest":
        # Every item of the dataset (decoded images and videos included), hashed key by key in
        # order, with the dataset statistics LeRobot loaded: two datasets with equal digests
        # hold the same frames and values, whatever their file layout.
        import hashlib
        ds = open_ds(args[0])
        h = {}
        for i in range(len(ds)):
            item = ds[i]
            for k in sorted(item):
                v = item[k]
                b = v.numpy().tobytes() if hasattr(v, "numpy") else json.dumps(v).encode()
                h.setdefault(k, hashlib.sha256()).update(b)
        stats = {k: {s: np.asarray(v).tolist() for s, v in st.items()} for k, st in ds.meta.stats.items()}
        s = {"len": len(ds), "episodes": ds.meta.total_episodes,
             "digest": {k: d.hexdigest() for k, d in h.items()}, "stats": stats,
             "tasks": ds.meta.tasks.index.tolist()}
    else:
        sys.exit(f"unknown op {op}")
    print(json.dumps(s))


if __name__ == "__main__":
    main()
