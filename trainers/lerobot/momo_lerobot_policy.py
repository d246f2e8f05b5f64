"""A policy that `lerobot-train` saved (ACT, Diffusion, or any LeRobot policy with
`predict_action_chunk`), answering momo-data's policy protocol (README, "rollout") behind
`momo-data rollout --policy lerobot --model PRETRAINED_DIR`.

    → {"type":"reset", "model": PRETRAINED_DIR, "task": ..., "joint_names": [...], "cameras": [...], "image_shape": [H, W, 3], ...}
    ← {"type":"ready", "protocol_version": 2, "chunk": T}
    → {"type":"observe_batch", "observations": [{"episode_index": i, "qpos": [...], "images": [...]}, ...], "payload_bytes": n} + n bytes
    ← {"type":"chunk_batch", "chunks": [{"episode_index": i, "actions": [[...], ...]}, ...]}

A policy without an observation history (ACT) answers v2, one forward per batch. One with a
history (Diffusion's queues) keeps one episode at a time, v1:

    → {"type":"observe", "frame": f, "qpos": [...], "images": [...], "payload_bytes": n} + n bytes
    ← {"type":"chunk", "actions": [[...], ...]}

PRETRAINED_DIR is what `lerobot-train` writes under `checkpoints/<step>/pretrained_model`
(`config.json`, `model.safetensors`, the processors' JSON and state files), or a `momo-data
train --trainer lerobot-act` run, whose `checkpoint/` is that directory. It is loaded with
LeRobot's own factory and processors, as `lerobot-eval` loads it; the observation is mapped
onto the policy's input features the way LeRobot's recorder builds one (qpos →
`observation.state`, each camera → `observation.images.<cam>` as float C × H × W in [0, 1], the
task string → `task`), run through the preprocessor, `predict_action_chunk`, and the
postprocessor. momo-data's temporal ensembling then applies unchanged.

LeRobot prints to stdout while it loads; the protocol owns stdout, so file descriptor 1 is
pointed at stderr before anything is imported and the answers go to a private copy of it.
"""
from __future__ import annotations

import json
import os
import sys


def protocol_stdout():
    """A private handle on the real stdout; fd 1 (and sys.stdout) then write to stderr."""
    out = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    return out


def fail(msg):
    sys.stderr.write(f"lerobot policy: {msg}\n")
    sys.stderr.flush()
    sys.exit(1)


def load(path):
    """(policy, preprocessor, postprocessor) of a pretrained directory (or of a momo-data run
    whose checkpoint is one), or exit naming the file and the cause."""
    run_ckpt = os.path.join(path, "checkpoint")
    if not os.path.isfile(os.path.join(path, "config.json")) and os.path.isfile(os.path.join(run_ckpt, "config.json")):
        path = run_ckpt         # a `momo-data train --trainer lerobot-act` run: its checkpoint
    cfg_file = os.path.join(path, "config.json")
    if not os.path.isfile(cfg_file):
        fail(f"{cfg_file}: missing (--model names a directory lerobot-train saved: "
             f"checkpoints/<step>/pretrained_model)")
    try:
        with open(cfg_file) as f:
            kind = json.load(f).get("type")
    except (OSError, ValueError) as e:
        fail(f"{cfg_file}: not a JSON policy config ({e})")
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors
    from momo_lerobot_types import known_policy_types, plugin_hint
    known = known_policy_types()
    if kind not in known:
        fail(f"{cfg_file}: type {kind!r} is not a policy LeRobot knows; {plugin_hint(kind)} "
             f"(known: {', '.join(known)})")
    cfg = PreTrainedConfig.from_pretrained(path)
    cfg.device = "cpu"
    policy = get_policy_class(cfg.type).from_pretrained(path, config=cfg)
    policy.eval()
    pre, post = make_pre_post_processors(cfg, pretrained_path=path,
                                         preprocessor_overrides={"device_processor": {"device": "cpu"}})
    return policy, pre, post


# What the simulation observes besides the cameras, by LeRobot feature name.
PROVIDED = ("observation.state", "observation.velocity", "observation.mode_scaler")


WARNED = set()     # features already noted as left out (once a run, not once an episode)


def check_features(policy, path, reset):
    """The observation must give every input the policy's model reads — its state, its
    cameras, its environment state — with their shapes; other state features of the dataset
    (effort, ...) that the model ignores are left out with a note."""
    cfg = policy.config
    joints = len(reset["joint_names"])
    cams = reset.get("cameras") or []
    shape = reset.get("image_shape")
    sizes = {"observation.state": joints, "observation.velocity": joints, "observation.mode_scaler": 1}
    for key, feat in cfg.input_features.items():
        want = tuple(feat.shape)
        if key in sizes:
            if want != (sizes[key],):
                fail(f"{path}: input feature {key} has shape {list(want)}, the rollout gives {sizes[key]} "
                     f"(joints: {', '.join(reset['joint_names'])})")
        elif key.startswith("observation.images."):
            cam = key[len("observation.images."):]
            if cam not in cams:
                fail(f"{path}: input feature {key} has no camera {cam!r} in this rollout "
                     f"(cameras: {cams or 'none'}; pass --cameras {cam})")
            have = (3, shape[0], shape[1])
            if want != have:
                fail(f"{path}: input feature {key} has shape {list(want)}, the rollout's images "
                     f"{list(have)} (pass --image-size {want[1]}x{want[2]})")
        elif key == "observation.environment_state":
            fail(f"{path}: input feature {key} is not one the simulation observes "
                 f"(it gives {', '.join(PROVIDED)} and observation.images.<camera>)")
        elif key not in WARNED:
            WARNED.add(key)
            sys.stderr.write(f"lerobot policy: input feature {key} is not observed in the simulation; "
                             f"left out (the model reads {', '.join(PROVIDED[:1])} and its cameras)\n")
    act = cfg.output_features.get("action")
    if act is None or tuple(act.shape) != (joints,):
        fail(f"{path}: output feature action has shape {None if act is None else list(act.shape)}, "
             f"the simulation takes {joints} joints")


def chunk_of(policy, pre, post, batch):
    """The policy's action chunks (B × T × J, raw units) for a batch of observations."""
    import torch
    from lerobot.policies.utils import populate_queues
    batch = pre(batch)
    with torch.no_grad():
        if hasattr(policy, "_queues"):
            # policies with an observation history (Diffusion): what select_action does before
            # it predicts, without its action queue (the chunk goes back whole)
            b = dict(batch)
            if policy.config.image_features:
                b["observation.images"] = torch.stack([b[k] for k in policy.config.image_features], dim=-4)
            policy._queues = populate_queues(policy._queues, b)
            actions = policy.predict_action_chunk(b)
        else:
            actions = policy.predict_action_chunk(batch)
    actions = post(actions)
    return actions.float().cpu().numpy()


def batch_of(policy, observations, payload, resets):
    """Protocol observations (and the payload their images sit in) → LeRobot's batch, as its
    recorder builds one: qpos → observation.state, each camera → observation.images.<cam>
    (float C × H × W in [0, 1]), the task string → task."""
    import numpy as np
    import torch
    feats = policy.config.input_features
    batch = {}
    for key, col in (("observation.state", lambda o, r: o["qpos"]),
                     ("observation.velocity", lambda o, r: o.get("qvel")),
                     ("observation.mode_scaler", lambda o, r: [r["mode_scaler"]])):
        if key in feats:
            batch[key] = torch.tensor([col(o, r) for o, r in zip(observations, resets)], dtype=torch.float32)
    for key in feats:
        if not key.startswith("observation.images."):
            continue
        cam, ims = key[len("observation.images."):], []
        for o in observations:
            im = next(i for i in o["images"] if i["camera"] == cam)
            h, w, c = im["shape"]
            ims.append(np.frombuffer(payload, dtype=np.uint8, count=h * w * c, offset=im["offset"]).reshape(h, w, c))
        batch[key] = torch.from_numpy(np.stack(ims)).permute(0, 3, 1, 2).float().div(255.0)
    batch["task"] = [r["task"] for r in resets]
    return batch


def main():
    out = protocol_stdout()
    import torch
    torch.set_num_threads(int(os.environ.get("MOMO_POLICY_THREADS", "1")))
    inp = sys.stdin.buffer
    loaded, path = None, None
    resets, batch_open, last = {}, False, None   # v2: this batch's episodes; v1: the last one

    def answer(d):
        out.write(json.dumps(d) + "\n")
        out.flush()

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
                fail("no pretrained directory (pass `momo-data rollout --policy lerobot --model PRETRAINED_DIR`)")
            if want != path:
                loaded, path = load(want), want
            policy = loaded[0]
            check_features(policy, path, msg)
            history = hasattr(policy, "_queues")
            version = 2 if 2 in msg.get("protocol_versions", []) and not history else 1
            if batch_open or version == 1:      # a reset after a query starts a new batch
                resets, batch_open = {}, False
            resets[msg["episode_index"]] = last = msg
            policy.reset()
            # a policy that samples (Diffusion's noise) draws the same per episode
            torch.manual_seed(int(msg.get("episode_index", 0)))
            chunk = getattr(policy.config, "n_action_steps", None) or getattr(policy.config, "chunk_size", None)
            answer({"type": "ready", "protocol_version": version, "chunk": chunk})
            continue
        payload = inp.read(int(msg.get("payload_bytes", 0)))
        policy, pre, post = loaded
        if kind == "observe_batch":
            batch_open = True
            obs = msg["observations"]
            rs = [resets[o["episode_index"]] for o in obs]
            actions = chunk_of(policy, pre, post, batch_of(policy, obs, payload, rs))
            answer({"type": "chunk_batch", "chunks": [
                {"episode_index": r["episode_index"], "actions": a.astype(float).round(7).tolist()}
                for r, a in zip(rs, actions)]})
        elif kind == "observe":
            actions = chunk_of(policy, pre, post, batch_of(policy, [msg], payload, [last]))
            answer({"type": "chunk", "actions": actions[0].astype(float).round(7).tolist()})
        else:
            fail(f"unexpected message {kind!r}")


if __name__ == "__main__":
    main()
