"""A minimal stand-in for the few `torch` names robomimic 0.3 touches at import time.

robomimic's SequenceDataset is plain h5py + numpy at run time, but its modules `import torch`
(and subclass `torch.utils.data.Dataset`). Installing PyTorch just to check that robomimic's own
loader reads our files would dominate CI time, so the tests put this package on `sys.path`
only when a real torch is not importable. Anything that really needs torch fails loudly.
"""

from . import nn, utils  # noqa: F401


class Tensor:  # only for isinstance checks; never instantiated here
    pass


def is_tensor(x):
    return False


def __getattr__(name):
    raise AttributeError(f"torch stand-in: torch.{name} is not available (install PyTorch for it)")
