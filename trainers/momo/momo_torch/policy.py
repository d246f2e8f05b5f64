"""The MoMo policy behind `momo-data rollout --policy momo --model RUN`: the policy protocol's
child (README, "rollout"). Reads JSON header lines (and their binary payloads) on stdin,
answers on stdout:

    → {"type":"reset", "model": RUN, "task": ..., "mode_scaler": s, "cameras": [...], "image_shape": [H, W, 3], ...}
    ← {"type":"ready"}
    → {"type":"observe", "frame": f, "qpos": [...], "qvel": [...], "payload_bytes": n, "images": [...]} + n bytes
    ← {"type":"chunk", "actions": [[...], ...], "codes_sp": [...], "codes_te": [...]}
    → {"type":"close"}

Each chunk is `Momo.act` of the observation (argmax codes → decode → + offset); the predicted
codes and their quantized latents (z_sp^q, z_te^q) go back with it, flattened position-major
as in latents.parquet (momo-data writes them to ROLLOUTS/latents.parquet for the report's PCA).
"""
from __future__ import annotations

import json
import os
import sys

import numpy as np


def main():
    import torch
    torch.set_num_threads(int(os.environ.get("MOMO_POLICY_THREADS", "1")))
    from . import load
    inp, out = sys.stdin.buffer, sys.stdout
    model, run, info = None, None, None
    while True:
        line = inp.readline()
        if not line:
            return
        msg = json.loads(line)
        kind = msg.get("type")
        if kind == "close":
            return
        if kind == "reset":
            want = msg.get("model")
            if not want:
                sys.exit("momo policy: no training run (pass `momo-data rollout --policy momo --model RUN`)")
            if want != run:
                model, run = load(want), want
            info = msg
            if msg["task"] not in model.cfg.tasks:
                sys.exit(f"momo policy: task {msg['task']!r} is not one the run was trained on ({model.cfg.tasks})")
            out.write(json.dumps({"type": "ready", "chunk": model.cfg.T}) + "\n")
            out.flush()
            continue
        if kind != "observe":
            sys.exit(f"momo policy: unexpected message {kind!r}")
        payload = inp.read(int(msg.get("payload_bytes", 0)))
        obs = {"qpos": np.asarray(msg["qpos"], dtype=np.float32)}
        for im in msg.get("images", []):
            h, w, c = im["shape"]
            obs[f"{im['camera']}_image"] = np.frombuffer(payload, dtype=np.uint8, count=h * w * c,
                                                         offset=im["offset"]).reshape(h, w, c)
        chunk, cs, ct = model.act(obs, info["task"], info["mode_scaler"], return_codes=True)
        zs, zt = model.latents(cs, ct)
        out.write(json.dumps({"type": "chunk", "actions": chunk.astype(float).round(7).tolist(),
                              "codes_sp": cs.flatten().tolist(), "codes_te": ct.flatten().tolist(),
                              "z_sp": zs.flatten().round(6).tolist(), "z_te": zt.flatten().round(6).tolist()}) + "\n")
        out.flush()


if __name__ == "__main__":
    main()
