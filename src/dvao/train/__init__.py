"""Training: the typed config, the optimiser (Lookahead over RAdam), checkpoints and the loop.

Heavy modules import torch; ``import dvao.train`` itself stays light.
"""

from dvao.train.config import TrainConfig

__all__ = ["TrainConfig", "load_model", "train"]


def __getattr__(name: str):
    if name == "load_model":
        from dvao.train.checkpoint import load_model

        return load_model
    if name == "train":
        from dvao.train.loop import train

        return train
    raise AttributeError(name)
