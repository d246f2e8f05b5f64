"""The MoMo policy behind `momo-data rollout --policy momo --model RUN`: the policy protocol's
child (README, "rollout"). Reads JSON header lines (and their binary payloads) on stdin,
answers on stdout. It speaks v2 when the driver offers it, one forward per batch:

    → {"type":"reset", "model": RUN, "episode_index": i, "task": ..., "mode_scaler": s, "protocol_versions": [1, 2], ...}
    ← {"type":"ready", "protocol_version": 2, "chunk": T}
    ...                                         (one reset per episode of the batch)
    → {"type":"observe_batch", "observations": [{"episode_index": i, "qpos": [...], "images": [...]}, ...],
       "payload_bytes": n} + n bytes
    ← {"type":"chunk_batch", "chunks": [{"episode_index": i, "actions": [[...], ...], "codes_sp": [...], ...}, ...]}
    → {"type":"close"}

(v1, for a driver that offers only it: `observe` with one observation, answered by `chunk`.)
Each chunk is `Momo.act_many` of the batch (argmax codes → decode → + offset); the predicted
codes and their quantized latents (z_sp^q, z_te^q) go back with it, flattened position-major
as in latents.parquet (momo-data writes them to ROLLOUTS/latents.parquet for the report's PCA).
"""
from __future__ import annotations

import json
import os
import sys

import numpy as np


def observation_of(o, payload):
    """A protocol observation and its payload → arrays keyed as robomimic.hdf5's obs/."""
    obs = {"qpos": np.asarray(o["qpos"], dtype=np.float32)}
    if "frame" in o:
        obs["frame"] = int(o["frame"])
    if "qvel" in o:
        obs["qvel"] = np.asarray(o["qvel"], dtype=np.float32)
    for im in o.get("images", []):
        h, w, c = im["shape"]
        obs[f"{im['camera']}_image"] = np.frombuffer(payload, dtype=np.uint8, count=h * w * c,
                                                     offset=im["offset"]).reshape(h, w, c)
    return obs


def number_lists(x, row=None):
    """Each of x's B items (B × ... numbers) as its numbers' JSON text joined by commas, or
    with `row` as rows of `row` numbers joined by "],[" (the caller adds the outer brackets).
    Formatted by Arrow's C++ cast, floats as the shortest decimal that reads back as the same
    float32: an answer of 20 chunks carries 70 000 numbers, and one C-level % per array took
    a third of the policy's time (json.dumps of .tolist()s five times that)."""
    import pyarrow as pa
    import pyarrow.compute as pc
    x = np.ascontiguousarray(x)
    B = len(x)
    flat = x.reshape(-1)
    if flat.dtype.kind == "f":
        flat = flat.astype(np.float32, copy=False)
    n = flat.size // B if B else 0
    if n == 0:
        return [""] * B
    texts = pc.cast(pa.array(flat), pa.string())

    def joined(values, width, sep):
        offsets = pa.array(np.arange(0, len(values) + 1, width, dtype=np.int32))
        return pc.binary_join(pa.ListArray.from_arrays(offsets, values), sep)

    if row:
        texts = joined(texts, row, ",")
        n, sep = n // row, "],["
    else:
        sep = ","
    return joined(texts, n, sep).to_pylist()


def json_arrays(x, row=None):
    """Each of x's B items as the text of a flat JSON array, or with `row` of an array of
    rows (see `number_lists`)."""
    if row:
        return ["[[" + t + "]]" for t in number_lists(x, row)]
    return ["[" + t + "]" for t in number_lists(x)]


class LatentText:
    """The JSON text of quantized latents, kept by their codes: a position's latent is the sum
    of its codes' embeddings (the same codes, the same float32s, whatever the batch), so each
    code tuple's 64 numbers are formatted once. They were most of an answer's numbers (2 × K × D
    a chunk against T × J actions). At most `limit` tuples are kept; then it starts afresh."""

    def __init__(self, limit=200_000):
        self.seen, self.limit = {}, limit

    def arrays(self, codes, z):
        """codes B × K × L, z B × K × D (z[b, k] the latent of codes[b, k]) → B JSON arrays of
        the K × D numbers, position-major."""
        B, K = codes.shape[:2]
        codes = np.ascontiguousarray(codes)
        keys = [codes[b, k].tobytes() for b in range(B) for k in range(K)]
        miss = list({key: i for i, key in enumerate(keys) if key not in self.seen}.values())
        if miss:
            if len(self.seen) + len(miss) > self.limit:
                self.seen = {}
                miss = list({key: i for i, key in enumerate(keys)}.values())
            rows = np.asarray(z).reshape(B * K, -1)[miss]
            self.seen.update(zip((keys[i] for i in miss), number_lists(rows)))
        seen = self.seen
        return ["[" + ",".join([seen[key] for key in keys[b * K:(b + 1) * K]]) + "]" for b in range(B)]


def track_range(observations, resets):
    """Each episode's per-joint qpos minimum and maximum over the observations it has sent
    since its reset (kept in the reset message), into the observations as qpos_min / qpos_max:
    the `qpos_range` token's input. The policy sees the query frames only; training takes the
    range over every frame, which differs by what the arm moves between queries near an
    extreme, where it is slowest."""
    for o, r in zip(observations, resets):
        q = o["qpos"]
        lo, hi = r.get("_qpos_min", q), r.get("_qpos_max", q)
        r["_qpos_min"], r["_qpos_max"] = np.minimum(lo, q), np.maximum(hi, q)
        o["qpos_min"], o["qpos_max"] = r["_qpos_min"], r["_qpos_max"]


def chunk_answers(model, observations, resets, latent_text):
    """One forward for the batch → each chunk as a JSON object's text, in order: the actions,
    the codes and the latents (through `latent_text`, the two stacks' LatentText), each float
    the shortest decimal of its float32."""
    if model.cfg.qpos_range:
        track_range(observations, resets)
    chunks, cs, ct = model.act_many(observations, [r["task"] for r in resets],
                                    [r["mode_scaler"] for r in resets], return_codes=True)
    zs, zt = model.latents(cs, ct)
    z = [t.arrays(c, v) for t, c, v in zip(latent_text, (cs, ct), (zs, zt))]
    fields = zip(json_arrays(chunks, row=chunks.shape[-1]), json_arrays(cs), json_arrays(ct), *z)
    return ['{"episode_index":%d,"actions":%s,"codes_sp":%s,"codes_te":%s,"z_sp":%s,"z_te":%s}' % (r["episode_index"], *f)
            for r, f in zip(resets, fields)]


def main():
    import torch
    torch.set_num_threads(int(os.environ.get("MOMO_POLICY_THREADS", "1")))
    from . import load
    inp, out = sys.stdin.buffer, sys.stdout
    model, run, latent_text = None, None, None
    resets, batch_open = {}, False      # v2: the episodes of the current batch, by episode_index
    last = None                         # v1: the episode last reset

    def answer(d):
        out.write((d if isinstance(d, str) else json.dumps(d)) + "\n")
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
                sys.exit("momo policy: no training run (pass `momo-data rollout --policy momo --model RUN`)")
            if want != run:
                model, run = load(want), want
                latent_text = (LatentText(), LatentText())
            if msg["task"] not in model.cfg.tasks:
                sys.exit(f"momo policy: task {msg['task']!r} is not one the run was trained on ({model.cfg.tasks})")
            version = 2 if 2 in msg.get("protocol_versions", []) else 1
            if batch_open or version == 1:  # a reset after a query starts a new batch
                resets, batch_open = {}, False
            resets[msg["episode_index"]] = last = msg
            answer({"type": "ready", "protocol_version": version, "chunk": model.cfg.T})
            continue
        payload = inp.read(int(msg.get("payload_bytes", 0)))
        if kind == "observe_batch":
            batch_open = True
            obs = msg["observations"]
            chunks = chunk_answers(model, [observation_of(o, payload) for o in obs],
                                   [resets[o["episode_index"]] for o in obs], latent_text)
            answer('{"type":"chunk_batch","chunks":[%s]}' % ",".join(chunks))
        elif kind == "observe":             # v1: the one episode last reset
            c = chunk_answers(model, [observation_of(msg, payload)], [last], latent_text)[0]
            answer('{"type":"chunk",' + c[1:])
        else:
            sys.exit(f"momo policy: unexpected message {kind!r}")


if __name__ == "__main__":
    main()
