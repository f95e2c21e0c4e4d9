"""dvao.nn: the DVAO network (paper Sect. 3.2–3.4).

- :class:`ModelConfig`, :func:`build_model`, :func:`count_parameters`
- :class:`DVAO` (the U-Net of Fig. 2) with :meth:`DVAO.encode` / :meth:`DVAO.decode`
- the injection strategies of Fig. 6 (:data:`STRATEGIES`, their names :data:`INJECTIONS`;
  :mod:`dvao.nn.injection`)
- the TF extractors of Fig. 3 (:mod:`dvao.nn.extractors`)
"""

from dvao.nn.config import INJECTIONS, STRATEGIES, ModelConfig
from dvao.nn.injection import Encoding
from dvao.nn.unet import DVAO, build_model, count_parameters

__all__ = [
    "DVAO",
    "INJECTIONS",
    "STRATEGIES",
    "Encoding",
    "ModelConfig",
    "build_model",
    "count_parameters",
]
