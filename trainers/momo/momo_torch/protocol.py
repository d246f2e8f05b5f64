"""The trainer protocol's I/O (README, "train"), apart from the training loops in `train`:
the manifest momo-data hands the trainer, the JSON events on stdout, and the artifacts of a run
directory — latents.parquet, codes.parquet, checkpoint/ (safetensors + the resolved config),
metrics.json. (The policy protocol's side is `policy`, the child `rollout` starts.)
"""
from __future__ import annotations

import json
import os
import sys

import numpy as np

from . import data as D
from .infer import encode_all

RANK = int(os.environ.get("RANK", "0"))
WORLD = int(os.environ.get("WORLD_SIZE", "1"))


def emit(**event):
    if RANK == 0:
        print(json.dumps(event), flush=True)


def log(msg):
    emit(type="log", message=msg)


def read_manifest():
    """$MOMO_MANIFEST, the run's manifest (protocol version 1), or exit naming what is wrong."""
    path = os.environ.get("MOMO_MANIFEST")
    if not path:
        sys.exit("MOMO_MANIFEST is not set: run me through `momo-data train DATASET --trainer momo`")
    with open(path) as f:
        m = json.load(f)
    if m.get("protocol_version") != 1:
        sys.exit(f"{path}: protocol_version {m.get('protocol_version')}, this trainer speaks 1")
    return m


def check_inputs(m):
    """The dataset must carry what both stages read: features/ (and its swap pairs) and
    robomimic.hdf5's frames."""
    if not m.get("features"):
        sys.exit(f"{m['dataset']['dir']}: no features/ (run `momo-data features` and `momo-data pair-swaps` first)")
    if not m["dataset"].get("robomimic"):
        sys.exit(f"{m['dataset']['dir']}: no robomimic.hdf5 (Stage 2 reads its frames; ingest with --formats robomimic)")


def write_artifacts(run, encode, cfg, chunks, enc, stage1, pol, metrics, device):
    """Every artifact of a finished run, each announced with its event: the training chunks'
    codes and latents (and, with `--encode`, that dataset's chunks as rollout rows), the
    checkpoint and metrics.json."""
    rows = latent_rows("train", [chunks.tasks[i] for i in chunks.task], chunks.s, chunks.episode, chunks.chunk_id,
                       chunks.start, enc)
    write_codes(os.path.join(run, "codes.parquet"), rows, cfg)
    if encode:
        rows += encode_rollouts(stage1, encode, cfg, chunks.params, device)
    write_latents(os.path.join(run, "latents.parquet"), rows)
    emit(type="artifact", kind="latents", path="latents.parquet")
    emit(type="artifact", kind="codes", path="codes.parquet")
    save_checkpoint(run, cfg, chunks.params, chunks.joint_names, stage1, pol)
    emit(type="artifact", kind="checkpoint", path="checkpoint")
    with open(os.path.join(run, "metrics.json"), "w") as f:
        json.dump(metrics, f, indent=2)
    emit(type="artifact", kind="metrics", path="metrics.json")


def write_latents(path, rows):
    import pyarrow as pa
    import pyarrow.parquet as pq
    cols = {k: [r[k] for r in rows] for k in ("id", "source", "task", "mode_scaler")}
    t = pa.table({
        **{k: pa.array(v, type=pa.float64() if k == "mode_scaler" else pa.string()) for k, v in cols.items()},
        "z_sp": pa.array([r["z_sp"] for r in rows], type=pa.list_(pa.float32())),
        "z_te": pa.array([r["z_te"] for r in rows], type=pa.list_(pa.float32())),
        "episode_index": pa.array([r["episode_index"] for r in rows], type=pa.int64()),
        "chunk_id": pa.array([r["chunk_id"] for r in rows], type=pa.int64()),
        "codes_sp": pa.array([r["codes_sp"] for r in rows], type=pa.list_(pa.int64())),
        "codes_te": pa.array([r["codes_te"] for r in rows], type=pa.list_(pa.int64())),
    })
    pq.write_table(t, path)


def latent_rows(source, task_names, s, episode, chunk_id, start, enc):
    """Rows of latents.parquet: one per encoded chunk, `task_names[i]` its task."""
    rows = []
    for i, task in enumerate(task_names):
        rows.append(dict(
            id=f"{source}/{int(episode[i])}/{int(start[i])}", source=source, task=task,
            mode_scaler=float(s[i]), z_sp=enc["zq_sp"][i].flatten().numpy(), z_te=enc["zq_te"][i].flatten().numpy(),
            episode_index=int(episode[i]), chunk_id=None if chunk_id is None else int(chunk_id[i]),
            codes_sp=enc["codes_sp"][i].flatten().tolist(), codes_te=enc["codes_te"][i].flatten().tolist()))
    return rows


def write_codes(path, rows, cfg):
    import pyarrow as pa
    import pyarrow.parquet as pq
    t = pa.table({
        "id": pa.array([r["id"] for r in rows], type=pa.string()),
        "chunk_id": pa.array([r["chunk_id"] for r in rows], type=pa.int64()),
        "codes_sp": pa.array([r["codes_sp"] for r in rows], type=pa.list_(pa.int64())),
        "codes_te": pa.array([r["codes_te"] for r in rows], type=pa.list_(pa.int64())),
    })
    meta = {b"momo": json.dumps(dict(layout="position-major: index k * L + l", K=cfg.K,
                                     L_sp=len(cfg.sp_levels), L_te=len(cfg.te_levels))).encode()}
    pq.write_table(t.replace_schema_metadata(meta), path)


def encode_rollouts(model, ev, cfg, chunk_params, device):
    """The `--encode` dataset's chunks (cut and transformed as features does) as rollout rows."""
    import h5py
    m = D.dataset_episodes(ev["momo_json"])
    rows = []
    with h5py.File(ev["robomimic"], "r") as f:
        for e in m["episodes"]:
            a = f["data"][e["demo_key"]]["actions"][:].astype(np.float32)
            if a.shape[1] != cfg.J:
                raise ValueError(f"{ev['robomimic']}: {e['demo_key']} has {a.shape[1]} joints, the model {cfg.J}")
            starts, ch = D.cut_chunks(a, chunk_params["chunk"], chunk_params["stride"], chunk_params["pad"])
            if not starts:
                continue
            enc = encode_all(model, ch, D.dct_of(ch, cfg.C, cfg.dct_norm), device)
            n = len(starts)
            rows += latent_rows("rollout", [e["task"]] * n, [e["mode_scaler"]] * n,
                                [e["index"]] * n, None, starts, enc)
    return rows


def save_checkpoint(run, cfg, chunk_params, joint_names, stage1, pol):
    from safetensors.torch import save_file
    d = os.path.join(run, "checkpoint")
    os.makedirs(d, exist_ok=True)
    save_file({k: v.contiguous() for k, v in stage1.state_dict().items()}, os.path.join(d, "stage1.safetensors"))
    if pol is not None:
        save_file({k: v.contiguous() for k, v in pol.state_dict().items()}, os.path.join(d, "stage2.safetensors"))
    with open(os.path.join(d, "config.json"), "w") as f:
        json.dump(dict(format="momo_torch checkpoint", version=1, config=cfg.to_dict(),
                       chunk_params=chunk_params, joint_names=joint_names, stage2=pol is not None), f, indent=2)
    return d
