"""dvao: Deep Volumetric Ambient Occlusion (Engel & Ropinski, IEEE TVCG 2020).

In a notebook::

    import dvao
    volume = dvao.load_volume("scan.nii.gz")          # normalised to [0, 1]
    tf = dvao.random_tf(volume, seed=0)               # or dvao.read_tf("tf.json", volume)
    ao = dvao.ambient_occlusion(volume, tf, "dvao").ao
    dvao.save_png(dvao.render_image(volume, tf, ao=ao), "image.png")

The functions (:mod:`dvao.api`) are loaded on first use, so ``import dvao`` stays light.

Layers (imports point downwards only; ``tests/test_layers.py`` checks it):

- base: :mod:`dvao.errors`, :mod:`dvao.atomic`, :mod:`dvao.serialize`, :mod:`dvao.resources`,
  :mod:`dvao.samples`, ``dvao._version``
- compute: :mod:`dvao.volume`, :mod:`dvao.tf`, :mod:`dvao.ao`, :mod:`dvao.nn`,
  :mod:`dvao.metrics`, :mod:`dvao.render`
- orchestration: :mod:`dvao.models`, :mod:`dvao.data`, :mod:`dvao.train`, :mod:`dvao.infer`,
  :mod:`dvao.outofcore`, :mod:`dvao.compare`
- edges: :mod:`dvao.cli`, :mod:`dvao.viewer`, :mod:`dvao.bench`, :mod:`dvao.api` and this
  package face
"""

from dvao._version import __version__
from dvao.errors import DvaoError

API = (
    "load_volume",
    "read_tf",
    "random_tf",
    "ambient_occlusion",
    "render_image",
    "save_png",
    "bake",
    "to_pyvista",
)
"""The notebook API (:mod:`dvao.api`); ``render_image``, since ``dvao.render`` is the package."""

__all__ = ["DvaoError", "__version__", *API]


def __getattr__(name: str):
    if name in API:
        from dvao import api

        return getattr(api, name)
    if name == "samples":
        import dvao.samples

        return dvao.samples
    raise AttributeError(f"module 'dvao' has no attribute {name!r}")
