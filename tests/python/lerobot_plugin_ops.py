"""Checks of the lerobot_policy_momo plugin run inside the lerobot 0.6 venv (test_lerobot_plugin.py
calls `python lerobot_plugin_ops.py OP ARGS...`; the last stdout line is the JSON answer).

  load RUN             momo_torch.load on a run lerobot-train trained: what it holds
  scalers PRETRAINED   s from the batch's observation.mode_scaler against --policy.mode_scaler
  schedule             the two stages' learning rates step by step, and the --steps refusal
"""
import contextlib
import json
import sys


def op_load(run):
    import momo_torch
    m = momo_torch.load(run)
    return dict(stage2=m.policy is not None, T=m.cfg.T, tasks=m.cfg.tasks, cameras=m.cfg.cameras,
                chunk_params=m.chunk_params, joint_names=m.joint_names)


def policy_from(path, **overrides):
    import lerobot.policies  # noqa: F401
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class
    from lerobot.utils.import_utils import register_third_party_plugins
    register_third_party_plugins()
    cfg = PreTrainedConfig.from_pretrained(path)
    cfg.device = "cpu"
    for k, v in overrides.items():
        setattr(cfg, k, v)
    return get_policy_class(cfg.type).from_pretrained(path, config=cfg)


def op_scalers(path):
    import torch
    pol = policy_from(path)
    c = pol.config
    h, w = c.image_hw
    torch.manual_seed(0)
    base = {"observation.state": torch.zeros(2, c.J), "task": [c.tasks[0]] * 2,
            **{k: torch.rand(2, 3, h, w) for k in c.image_keys}}
    out = {}
    for s in (0.1, 0.9):
        b = dict(base, **{"observation.mode_scaler": torch.full((2, 1), s)})
        out[f"batch_{s}"] = pol.predict_action_chunk(b)
    pol.config.mode_scaler = 0.1
    out["config_0.1"] = pol.predict_action_chunk(dict(base))
    pol.config.mode_scaler = None
    try:
        pol.predict_action_chunk(dict(base))
        missing = None
    except ValueError as e:
        missing = str(e)
    pol.reset()
    first = pol.select_action(dict(base, **{"observation.mode_scaler": torch.full((2, 1), 0.1)}))
    return dict(shape=list(out["batch_0.1"].shape),
                config_equals_batch=bool(torch.equal(out["config_0.1"], out["batch_0.1"])),
                s_changes_chunk=float((out["batch_0.1"] - out["batch_0.9"]).abs().max()),
                select_is_first=bool(torch.equal(first, out["batch_0.1"][:, 0])),
                no_s=missing)


def op_schedule():
    import torch
    from lerobot_policy_momo import MomoStagesSchedulerConfig
    groups = [dict(params=[torch.nn.Parameter(torch.zeros(1))], lr=1e-3, momo_stage=1),
              dict(params=[torch.nn.Parameter(torch.zeros(1))], lr=5e-4, momo_stage=2)]
    opt = torch.optim.AdamW(groups)
    sch = MomoStagesSchedulerConfig(stage1_steps=4, num_warmup_steps=2).build(opt, 10)
    lrs = []
    for _ in range(10):
        lrs.append([g["lr"] for g in opt.param_groups])
        opt.step()
        sch.step()
    try:
        MomoStagesSchedulerConfig(stage1_steps=4).build(torch.optim.AdamW(groups), 4)
        refusal = None
    except ValueError as e:
        refusal = str(e)
    return dict(lrs=lrs, refusal=refusal)


def main():
    op, args = sys.argv[1], sys.argv[2:]
    with contextlib.redirect_stdout(sys.stderr):    # LeRobot prints while loading
        res = globals()[f"op_{op}"](*args)
    print(json.dumps(res))


if __name__ == "__main__":
    main()
