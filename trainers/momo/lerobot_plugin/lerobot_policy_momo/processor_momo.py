"""The "momo" policy's processors: batching and device placement only. MoMo normalises inside
the model (Stage 1's per-joint action and DCT statistics, Stage 2's proprioception statistics,
all saved with its weights), so its actions leave the policy in raw joint positions and the
postprocessor only moves them to the CPU."""
from __future__ import annotations

from lerobot.processor import (
    AddBatchDimensionProcessorStep,
    DeviceProcessorStep,
    RenameObservationsProcessorStep,
    make_policy_processor_pipelines,
)


def make_momo_pre_post_processors(config, dataset_stats=None):
    """(preprocessor, postprocessor) for `MomoPolicy`, as LeRobot's factory asks for them."""
    return make_policy_processor_pipelines(
        input_steps=[RenameObservationsProcessorStep(rename_map={}), AddBatchDimensionProcessorStep(),
                     DeviceProcessorStep(device=config.device)],
        output_steps=[DeviceProcessorStep(device="cpu")],
    )
