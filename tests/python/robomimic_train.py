"""robomimic 0.3.0's own training loop (`robomimic.scripts.train.train`, real torch) on a
momo-data Robomimic file: BC for a few steps with validate=True on the train/valid filter keys.
Run with the lerobot venv's python (it has torch); prints one JSON object.

    python robomimic_train.py DATASET.hdf5 OUT_DIR
"""
import json
import sys

from robomimic.config import config_factory
from robomimic.scripts.train import train


def main():
    data, out = sys.argv[1], sys.argv[2]
    config = config_factory("bc")
    with config.values_unlocked():
        config.train.data = data
        config.train.output_dir = out
        config.train.num_epochs = 2
        config.train.batch_size = 16
        config.train.seq_length = 1
        config.train.cuda = False
        config.train.hdf5_filter_key = "train"
        config.train.hdf5_validation_filter_key = "valid"
        config.experiment.name = "momo_bc"
        config.experiment.validate = True
        config.experiment.epoch_every_n_steps = 5
        config.experiment.validation_epoch_every_n_steps = 2
        config.experiment.rollout.enabled = False
        config.experiment.render_video = False
        config.experiment.save.enabled = False
        config.experiment.logging.log_tb = False
        config.experiment.logging.log_wandb = False
        config.observation.modalities.obs.low_dim = ["qpos"]
        config.observation.modalities.obs.rgb = []
    import torch
    train(config, device=torch.device("cpu"))
    print(json.dumps({"ok": True}))


if __name__ == "__main__":
    main()
