"""The Python route a user would take for ROS 2 MCAP recordings instead of `momo-data ingest`:
the official reader with mcap-ros2-support's CDR decoder (`make_reader(...,
decoder_factories=[DecoderFactory()]).iter_decoded_messages()`), joints taken by name with the
ALOHA 2 gripper normalization, numpy interpolation onto the 50 Hz grid, the latest image at or
before each grid time (each used image decoded once with OpenCV and resized), then the same
writers as `python_converter.py` (h5py Robomimic + pyarrow LeRobot-style Parquet).

    python benches/mcap_python_converter.py RECORDINGS_DIR OUT_DIR --image-size 128x128
"""

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

sys.path.insert(0, str(Path(__file__).resolve().parent))
from python_converter import write_dataset  # noqa: E402

ARM = ["waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate"]
LEADER_OPEN, LEADER_CLOSE = 0.8298, -0.0552
FPOS_OPEN, FPOS_CLOSE = 0.0579, 0.0440


def stamp(msg, log_time):
    s = msg.header.stamp
    t = s.sec * 1_000_000_000 + s.nanosec
    return t if t else log_time


def load_episode(path, size, fps=50.0):
    joints, images = {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, m in reader.iter_decoded_messages():
            topic = channel.topic
            t = stamp(m, message.log_time)
            if topic.endswith("/joint_states"):
                idx = {n: i for i, n in enumerate(m.name)}
                pos = [m.position[idx[j]] for j in ARM]
                vel = [m.velocity[idx[j]] for j in ARM]
                eff = [m.effort[idx[j]] for j in ARM]
                if topic.startswith("/leader"):
                    pos.append((m.position[idx["gripper"]] - LEADER_CLOSE) / (LEADER_OPEN - LEADER_CLOSE))
                    vel.append(m.velocity[idx["gripper"]])
                    eff.append(m.effort[idx["gripper"]])
                else:
                    fi = idx["left_finger"]
                    pos.append((m.position[fi] - FPOS_CLOSE) / (FPOS_OPEN - FPOS_CLOSE))
                    vel.append(m.velocity[fi] / (FPOS_OPEN - FPOS_CLOSE))
                    eff.append(m.effort[idx["gripper"]])
                joints.setdefault(topic, []).append((t, pos, vel, eff))
            elif "image" in topic:
                cam = topic.strip("/").split("/")[0]
                images.setdefault(cam, []).append((t, m))
    streams = {k: np.array([s[0] for s in v]) for k, v in joints.items()}
    streams.update({f"cam:{k}": np.array([s[0] for s in v]) for k, v in images.items()})
    t0 = max(v[0] for v in streams.values())
    t1 = min(v[-1] for v in streams.values())
    grid = t0 + np.round(np.arange(int(np.floor((t1 - t0) * 1e-9 * fps + 1e-9)) + 1) * 1e9 / fps).astype(np.int64)
    sides = [s for s in ("left", "right") if f"/follower_{s}/joint_states" in joints]

    def interp(topic, k):
        t = streams[topic]
        vals = np.array([s[k] for s in joints[topic]])
        return np.stack([np.interp(grid, t, vals[:, c]) for c in range(vals.shape[1])], 1)

    low = {
        "observations/qpos": np.concatenate([interp(f"/follower_{s}/joint_states", 1) for s in sides], 1).astype(np.float32),
        "observations/qvel": np.concatenate([interp(f"/follower_{s}/joint_states", 2) for s in sides], 1).astype(np.float32),
        "observations/effort": np.concatenate([interp(f"/follower_{s}/joint_states", 3) for s in sides], 1).astype(np.float32),
        "action": np.concatenate([interp(f"/leader_{s}/joint_states", 1) for s in sides], 1).astype(np.float32),
    }
    h, w = size
    out = {}
    for cam, msgs in sorted(images.items()):
        pick = np.searchsorted(streams[f"cam:{cam}"], grid, side="right") - 1
        cache = {}
        frames = []
        for i in pick:
            if i not in cache:
                m = msgs[i][1]
                if hasattr(m, "format"):
                    img = cv2.imdecode(np.frombuffer(m.data, np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
                else:
                    img = np.frombuffer(m.data, np.uint8).reshape(m.height, m.step)[:, : m.width * 3].reshape(m.height, m.width, 3)
                cache = {i: cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)}
            frames.append(cache[i])
        out[cam] = np.stack(frames)
    return low, out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("recordings", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--image-size", default="128x128")
    args = ap.parse_args()
    size = tuple(int(x) for x in args.image_size.split("x"))
    files = sorted(args.recordings.rglob("episode_*.mcap"))
    n = write_dataset((load_episode(p, size) for p in files), args.out)
    print(f"converted {n} episodes")


if __name__ == "__main__":
    main()
