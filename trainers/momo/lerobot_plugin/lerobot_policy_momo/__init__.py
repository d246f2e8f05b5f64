"""MoMo as a LeRobot policy plugin (LeRobot's third-party convention): importing the package
registers the policy type "momo", so `lerobot-train --policy.type=momo` and LeRobot's factory
find `MomoConfig`, `MomoPolicy` and `make_momo_pre_post_processors`. The model is momo_torch's
(one implementation); these modules only adapt LeRobot's batches, optimizer and checkpoints
to it."""
from .configuration_momo import MomoConfig, MomoStagesSchedulerConfig
from .modeling_momo import MomoPolicy
from .processor_momo import make_momo_pre_post_processors

__all__ = ["MomoConfig", "MomoStagesSchedulerConfig", "MomoPolicy", "make_momo_pre_post_processors"]
