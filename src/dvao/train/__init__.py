"""Training: the typed config, the optimiser (Lookahead over RAdam), checkpoints and the loop.
(Model folders are written and read by :mod:`dvao.models.folder`.)

Heavy modules import torch; ``import dvao.train`` itself stays light.
"""

from dvao.train.config import TrainConfig

__all__ = ["TrainConfig", "train"]


def __getattr__(name: str):
    if name == "train":
        from dvao.train.paper import train

        return train
    raise AttributeError(name)
