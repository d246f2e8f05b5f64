class Dataset:
    """torch.utils.data.Dataset: a base class with no behaviour of its own."""


class Sampler:
    def __init__(self, *args, **kwargs):
        pass
