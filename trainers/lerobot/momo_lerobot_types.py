"""The policy types LeRobot knows in this Python, plugins included, for the trainer
(momo_lerobot_train.py) and the policy adapter (momo_lerobot_policy.py), which both refuse an
unknown type before LeRobot starts."""
from __future__ import annotations

import contextlib
import sys


def known_policy_types():
    """The registered `--policy.type` names: the built-in policies and every installed
    third-party plugin (a `lerobot_policy_<name>` distribution; LeRobot >= 0.5 discovers them)."""
    with contextlib.redirect_stdout(sys.stderr):    # LeRobot prints while loading
        import lerobot.policies  # noqa: F401  (registers the built-in policy types)
        from lerobot.configs.policies import PreTrainedConfig
        try:
            from lerobot.utils.import_utils import register_third_party_plugins
            register_third_party_plugins()
        except ImportError:     # older LeRobot: no third-party plugins
            pass
    return sorted(PreTrainedConfig.get_known_choices())


def plugin_hint(kind):
    """How to make `kind` known: for momo, this repository's plugin; else its distribution."""
    if kind == "momo":
        return ("install the MoMo plugin (lerobot_policy_momo, lerobot 0.6) into this Python: "
                "pip install -e trainers/momo -e trainers/momo/lerobot_plugin")
    return f"a plugin policy's package (lerobot_policy_{kind}) must be installed in {sys.executable}"
