def __getattr__(name):
    raise AttributeError(f"torch stand-in: torch.nn.functional.{name} is not available")
