"""dvao: Deep Volumetric Ambient Occlusion (Engel & Ropinski, IEEE TVCG 2020).

Layers (imports point downwards only):

- compute: :mod:`dvao.volume`, :mod:`dvao.tf`, :mod:`dvao.ao`, :mod:`dvao.nn`,
  :mod:`dvao.metrics`, :mod:`dvao.render`
- orchestration: :mod:`dvao.data`, :mod:`dvao.train`, :mod:`dvao.infer`
- edges: :mod:`dvao.cli`, :mod:`dvao.viewer`, :mod:`dvao.bench`
"""

__version__ = "0.1.0"

from dvao.errors import DvaoError

__all__ = ["DvaoError", "__version__"]
