"""dvao.nn: the DVAO network (paper Sect. 3.2–3.4).

- :class:`ModelConfig`, :func:`build_model`, :func:`count_parameters`
- :class:`DVAONet` (the U-Net of Fig. 2) with :meth:`DVAONet.encode` / :meth:`DVAONet.decode`
- the injection strategies of Fig. 6 (:data:`STRATEGIES`, their names :data:`INJECTIONS`;
  :mod:`dvao.nn.injection`)
- the TF extractors of Fig. 3 (:mod:`dvao.nn.extractors`)
- the precision vocabulary and its one autocast context (:mod:`dvao.nn.precision`)

The names are loaded on first use, so that torch-free modules of this package
(:mod:`dvao.nn.precision`) can be imported without loading torch.
"""

from __future__ import annotations

import importlib

_NAMES = {
    "INJECTIONS": "dvao.nn.config",
    "STRATEGIES": "dvao.nn.config",
    "ModelConfig": "dvao.nn.config",
    "Encoding": "dvao.nn.injection",
    "DVAONet": "dvao.nn.unet",
    "build_model": "dvao.nn.unet",
    "count_parameters": "dvao.nn.unet",
}

__all__ = sorted(_NAMES)


def __getattr__(name: str):
    if name in _NAMES:
        value = getattr(importlib.import_module(_NAMES[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'dvao.nn' has no attribute {name!r}")
