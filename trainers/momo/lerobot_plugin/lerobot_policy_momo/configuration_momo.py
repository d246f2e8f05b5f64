"""The "momo" policy type's configuration for LeRobot (`--policy.type=momo`): every field of
momo_torch's `MomoConfig`, with the CPU preset's values as defaults (the same sizes as
trainers/momo/momo.toml; the velocity token off, see NOT_ON_THIS_ROUTE), plus what LeRobot's route needs — the scaler s when the batch has
none, where the dataset's features/ are, and the schedule of the two stages.

The fields are generated from `momo_torch.MomoConfig`, so there is no second list of them to
keep equal: `--policy.K=20`, `--policy.sp_levels=[16,64,64,64]`, `--policy.steps=1000` set the
field of the same name. Under lerobot-train:

- Stage 1 runs for `--policy.steps` optimizer steps, then Stage 2 for the rest of
  lerobot-train's `--steps` (so `--steps` = Stage 1 + Stage 2 steps; `s2_steps` is not read).
- `--batch_size` is both stages' batch (`batch` and `s2_batch` are not read); Stage 1 adds
  `pair_batch` swap pairs from features/ to every batch.
- The learning rates follow momo_torch's schedule per stage (a 50-step warm-up, then a cosine
  to a tenth): `lr` for Stage 1, `s2_lr` for Stage 2.
"""
from __future__ import annotations

import dataclasses
from dataclasses import field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType
from lerobot.optim import AdamWConfig
from lerobot.optim.schedulers import LRSchedulerConfig

import momo_torch
from momo_torch.config import MomoConfig as ModelConfig, PRESETS

# The element types of MomoConfig's list fields (its annotations say only `list`; LeRobot's
# command-line parser needs the element type).
LIST_TYPES = {"tasks": list[str], "cameras": list[str], "image_hw": list[int],
              "sp_levels": list[int], "te_levels": list[int]}
SCALARS = {"int": int, "float": float, "str": str, "bool": bool}


# What this route cannot feed yet, off by default: the velocity token reads (qpos[t] −
# qpos[t−1]) · fps, which a LeRobot batch does not carry (its observation.velocity is the
# recording's own, a central difference); the time token reads the episode's elapsed time,
# which `rollout --policy lerobot` does not send, nor a LeRobot batch the qpos range so far.
NOT_ON_THIS_ROUTE = dict(velocity=False, elapsed=False, qpos_range=False)


def _model_fields():
    defaults = {**ModelConfig().to_dict(), **PRESETS["cpu"], **NOT_ON_THIS_ROUTE}
    out = []
    for f in dataclasses.fields(ModelConfig):
        typ = LIST_TYPES.get(f.name) or SCALARS.get(f.type if isinstance(f.type, str) else f.type.__name__)
        if typ is None:
            raise TypeError(f"momo_torch.MomoConfig.{f.name}: type {f.type!r} has no LeRobot mapping "
                            f"(add it to lerobot_policy_momo.configuration_momo.LIST_TYPES)")
        d = defaults[f.name]
        out.append((f.name, typ, field(default_factory=lambda d=d: list(d)) if isinstance(d, list)
                    else field(default=d)))
    return out


# What the LeRobot route adds to the model's fields.
_EXTRA = [
    # s for observations without `observation.mode_scaler` (momo-data's LeRobot datasets and
    # `rollout --policy lerobot` put it in every batch)
    ("mode_scaler", float | None, field(default=None)),
    # the dataset's features/ (`momo-data features` and `pair-swaps`); default: next to the
    # LeRobot root, DATASET/features for DATASET/lerobot
    ("features_dir", str | None, field(default=None)),
    # filled from features/ when training (the chunks' cut, the joints)
    ("stride", int, field(default=5)),
    ("pad", bool, field(default=True)),
    ("joint_names", list[str], field(default_factory=list)),
    # how many actions of a chunk select_action plays before it predicts again (None: all T)
    ("n_action_steps", int | None, field(default=None)),
    # the swap-pair sampler's seed
    ("seed", int, field(default=0)),
    ("warmup_steps", int, field(default=50)),
]


def _observation_delta_indices(self):
    return None


def _action_delta_indices(self):
    # the chunk that starts at the sampled frame: T actions (LeRobot pads past the episode's
    # end with its last frame, as `momo-data features --pad` cuts chunks)
    return list(range(self.T))


def _reward_delta_indices(self):
    return None


def _get_optimizer_preset(self):
    # momo_torch clips both stages at 1.0; the per-group learning rates and weight decay come
    # from MomoPolicy.get_optim_params
    return AdamWConfig(lr=self.lr, weight_decay=self.weight_decay, grad_clip_norm=1.0)


def _get_scheduler_preset(self):
    return MomoStagesSchedulerConfig(stage1_steps=self.steps, num_warmup_steps=self.warmup_steps)


def _validate_features(self):
    if "observation.state" not in self.input_features:
        raise ValueError("momo: the dataset has no observation.state (MoMo's Stage 2 reads the joint positions)")
    if self.output_features.get("action") is None:
        raise ValueError("momo: the dataset has no action feature")


def _image_keys(self):
    """The camera inputs, `observation.images.<cam>`, in the order of their camera names (as
    momo_torch orders robomimic's `<cam>_image` keys)."""
    return sorted(k for k, f in self.input_features.items() if f.type is FeatureType.VISUAL)


def _model_config(self):
    """The momo_torch.MomoConfig these fields describe."""
    names = {f.name for f in dataclasses.fields(ModelConfig)}
    return ModelConfig.from_dict({k: (list(v) if isinstance(v, list) else v)
                                  for k, v in dataclasses.asdict(self).items() if k in names})


def _post_init(self):
    PreTrainedConfig.__post_init__(self)
    if self.n_action_steps is not None and not 1 <= self.n_action_steps <= self.T:
        raise ValueError(f"momo: n_action_steps {self.n_action_steps} outside 1..T = {self.T}")
    if self.mode_scaler is not None and not 0.0 <= self.mode_scaler <= 1.0:
        raise ValueError(f"momo: mode_scaler {self.mode_scaler} outside [0, 1]")


MomoConfig = dataclasses.make_dataclass(
    "MomoConfig", _model_fields() + _EXTRA, bases=(PreTrainedConfig,), module=__name__,
    namespace={
        "__doc__": "LeRobot's configuration of the MoMo policy: momo_torch.MomoConfig's fields "
                   "(CPU preset defaults) and the LeRobot route's own (see the module's docstring).",
        "__post_init__": _post_init,
        "observation_delta_indices": property(_observation_delta_indices),
        "action_delta_indices": property(_action_delta_indices),
        "reward_delta_indices": property(_reward_delta_indices),
        "get_optimizer_preset": _get_optimizer_preset,
        "get_scheduler_preset": _get_scheduler_preset,
        "validate_features": _validate_features,
        "image_keys": property(_image_keys),
        # the length of the chunks predict_action_chunk returns, under ACT's name for it
        "chunk_size": property(lambda self: self.T),
        "model_config": _model_config,
        "momo_torch_version": momo_torch.__version__,
    })
MomoConfig.__qualname__ = "MomoConfig"
PreTrainedConfig.register_subclass("momo")(MomoConfig)


@LRSchedulerConfig.register_subclass("momo_stages")
@dataclasses.dataclass
class MomoStagesSchedulerConfig(LRSchedulerConfig):
    """momo_torch's schedule for both stages in one optimizer: the Stage 1 parameter groups
    follow `lr_at` over the first `stage1_steps` steps and stop; the Stage 2 group is still
    until then and follows `lr_at` over the rest of lerobot-train's `--steps`."""

    stage1_steps: int = 1000
    num_warmup_steps: int | None = 50

    def build(self, optimizer, num_training_steps):
        from torch.optim.lr_scheduler import LambdaLR
        from momo_torch.train import lr_at
        s1, warm = self.stage1_steps, self.num_warmup_steps or 0
        s2 = num_training_steps - s1
        if s2 <= 0:
            raise ValueError(f"momo: lerobot-train --steps={num_training_steps} leaves no Stage 2 steps after "
                             f"--policy.steps={s1} of Stage 1 (pass --steps={s1 + 5000} for 5000 Stage 2 steps)")

        def stage1(step):
            return lr_at(step, s1, 1.0, warm) if step < s1 else 0.0

        def stage2(step):
            return 0.0 if step < s1 else lr_at(step - s1, s2, 1.0, warm)

        lambdas = []
        for g in optimizer.param_groups:
            if g.get("momo_stage") not in (1, 2):
                raise ValueError("momo_stages: every parameter group needs momo_stage 1 or 2 "
                                 "(MomoPolicy.get_optim_params makes them)")
            lambdas.append(stage1 if g["momo_stage"] == 1 else stage2)
        return LambdaLR(optimizer, lambdas, -1)
