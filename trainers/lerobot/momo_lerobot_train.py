"""`lerobot-train` as a momo-data trainer (README, "train"): `momo-data train DATASET --trainer
lerobot --out RUN` (or a pipeline's train stage) runs LeRobot's own training script on the
dataset's `lerobot/` directory and collects the policy it saves as the run's checkpoint, which
`momo-data rollout --policy lerobot --model RUN` loads.

Reads $MOMO_MANIFEST (the trainer protocol, v1): `params.policy` is the policy type (act,
diffusion, ...), `params.steps`, `params.batch_size`, `params.lr`, `params.num_workers`, and
every `policy.<field>` key is passed to lerobot-train as `--policy.<field>=VALUE` (TOML arrays and
`null` as LeRobot's command line spells them). Prints progress events from lerobot-train's log
lines (`step:…  loss:…`), and artifact events for RUN/checkpoint (LeRobot's
`pretrained_model`: config.json, model.safetensors, the processors) and RUN/metrics.json.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys

RUN_KEYS = {"policy", "steps", "batch_size", "lr", "num_workers", "log_freq"}


def emit(**event):
    print(json.dumps(event), flush=True)


def big(s):
    """LeRobot's format_big_number back to a number (200, 1K, 2.5M)."""
    m = re.fullmatch(r"([0-9.]+)([KMBTQ]?)", s)
    if not m:
        return None
    return float(m.group(1)) * 1000 ** " KMBTQ".index(m.group(2) or " ")


def arg(v):
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list):
        return "[" + ",".join(arg(x) for x in v) + "]"
    return str(v)


def no_env_eval():
    """The flag that turns lerobot-train's simulator evaluation off: `--eval_freq=0` in lerobot
    0.4, `--env_eval_freq=0` in 0.6 (it renamed the field), read from its config's fields."""
    import contextlib
    import dataclasses
    with contextlib.redirect_stdout(sys.stderr):  # stdout is the event stream
        from lerobot.configs.train import TrainPipelineConfig
    names = {f.name for f in dataclasses.fields(TrainPipelineConfig)}
    return "--env_eval_freq=0" if "env_eval_freq" in names else "--eval_freq=0"


def check_policy_type(kind):
    """Exit naming the fix when `kind` is not a policy type LeRobot knows in this Python."""
    from momo_lerobot_types import known_policy_types, plugin_hint
    known = known_policy_types()
    if kind not in known:
        sys.exit(f"policy type {kind!r} is not one LeRobot knows in {sys.executable}; {plugin_hint(kind)} "
                 f"(known: {', '.join(known)})")


def main():
    path = os.environ.get("MOMO_MANIFEST")
    if not path:
        sys.exit("MOMO_MANIFEST is not set: run me through `momo-data train DATASET --trainer lerobot`")
    with open(path) as f:
        m = json.load(f)
    if m.get("protocol_version") != 1:
        sys.exit(f"{path}: protocol_version {m.get('protocol_version')}, this trainer speaks 1")
    ds = m["dataset"]
    root = ds.get("lerobot")
    if not root:
        sys.exit(f"{ds['dir']}: no lerobot/ dataset (ingest with --formats robomimic,lerobot or --formats lerobot)")
    p = dict(m["params"])
    run = m["output_dir"]
    steps = int(p.get("steps", 1000))
    check_policy_type(p.get("policy", "act"))
    if p.get("policy") == "momo" and not (m.get("features") or {}).get("swap_pairs"):
        sys.exit(f"{ds['dir']}: no swap pairs in features/ — MoMo's Stage 1 trains on same-task, opposite-mode "
                 f"pairs (run `momo-data features` and `momo-data pair-swaps` on it first)")
    out_dir = os.path.join(run, "lerobot")
    cmd = [sys.executable, "-m", "lerobot.scripts.lerobot_train",
           f"--dataset.repo_id=momo-data/{os.path.basename(os.path.normpath(ds['dir']))}",
           f"--dataset.root={root}",
           f"--policy.type={p.get('policy', 'act')}",
           "--policy.device=cpu", "--policy.push_to_hub=false",
           f"--output_dir={out_dir}", f"--steps={steps}", f"--save_freq={steps}",
           f"--batch_size={int(p.get('batch_size', 8))}", f"--num_workers={int(p.get('num_workers', 0))}",
           f"--log_freq={int(p.get('log_freq', 50))}", f"--seed={int(m['seed'])}",
           "--wandb.enable=false", no_env_eval()]
    if "lr" in p:
        cmd.append(f"--policy.optimizer_lr={p['lr']}")
    for k, v in sorted(p.items()):
        if k.startswith("policy."):
            cmd.append(f"--{k}={arg(v)}")
        elif k not in RUN_KEYS:
            sys.exit(f"{path}: parameter {k!r} is neither a run parameter ({', '.join(sorted(RUN_KEYS))}) "
                     f"nor a policy field (policy.<field>)")
    emit(type="log", message="lerobot-train " + " ".join(cmd[3:]))
    env = dict(os.environ, HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1", TOKENIZERS_PARALLELISM="false",
               WANDB_MODE="disabled")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=run)
    last = {}
    for line in proc.stdout:
        sys.stderr.write(line)
        st, loss = re.search(r"\bstep:(\S+)", line), re.search(r"\bloss:(\S+)", line)
        if st and loss:
            step = big(st.group(1))
            try:
                last = {"loss": float(loss.group(1))}
            except ValueError:
                continue
            if step is not None:
                emit(type="progress", step=int(step), total=steps, metrics=last)
    code = proc.wait()
    if code != 0:
        sys.exit(f"lerobot-train exited with code {code} (its log is in this run's stderr.log)")
    saved = os.path.join(out_dir, "checkpoints", "last", "pretrained_model")
    if not os.path.isfile(os.path.join(saved, "config.json")):
        sys.exit(f"lerobot-train finished but wrote no {saved}/config.json")
    ckpt = os.path.join(run, "checkpoint")
    shutil.copytree(saved, ckpt)
    emit(type="artifact", kind="checkpoint", path="checkpoint")
    with open(os.path.join(run, "metrics.json"), "w") as f:
        json.dump(dict(policy=p.get("policy", "act"), steps=steps, final=last), f, indent=2)
    emit(type="artifact", kind="metrics", path="metrics.json")


if __name__ == "__main__":
    main()
