"""momo_torch: the reference MoMo model (Stage 1 spatiotemporal tokenizer, Stage 2 behaviour
transformer) for momo-data. `load(RUN)` gives the inference API; `python -m momo_torch.train`
is the trainer-protocol entry point that `momo-data train --trainer momo` runs."""
from .config import MomoConfig, PRESETS
from .model import Stage1, Policy
from .quantize import ResidualVQ
from .infer import Momo, load

__all__ = ["MomoConfig", "PRESETS", "Stage1", "Policy", "ResidualVQ", "Momo", "load"]
__version__ = "0.1.0"
