"""The notebook API, re-exported by ``import dvao``: read a volume, read or make a TF, compute AO by
any method, render.

>>> import dvao
>>> volume = dvao.load_volume(dvao.samples.SAMPLE_VOLUME)          # normalised to [0, 1]
>>> tf = dvao.random_tf(volume, seed=0)                             # the paper's generator
>>> result = dvao.ambient_occlusion(volume, tf, "mc-8")             # or "dvao", "mc", "lao-32"
>>> result.ao.shape, result.record["method"]
((128, 128, 128), 'mc-8')
>>> image = dvao.render_image(volume, tf, ao=result.ao, size=(64, 64))   # float RGB in [0, 1]
>>> image.shape
(64, 64, 3)
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from dvao.errors import DvaoError
from dvao.infer import AOResult
from dvao.infer import ambient_occlusion as _front_door
from dvao.tf import TransferFunction
from dvao.volume import Volume

PathLike = str | os.PathLike


def _volume(volume: Any) -> Volume:
    """A normalised :class:`Volume` from what a notebook holds: a Volume (normalised when it is
    not yet) or a 3-D NumPy array (spacing 1 mm, min–max normalised); a ``TypeError`` else."""
    from dvao.volume import normalize

    if isinstance(volume, Volume):
        return volume if "normalization" in volume.meta else normalize(volume)
    if isinstance(volume, np.ndarray):
        if volume.ndim != 3:
            raise TypeError(f"a volume array must be 3-D [z, y, x], got shape {volume.shape}")
        return normalize(Volume(volume))
    raise TypeError(
        "volume must be a dvao Volume (dvao.load_volume(path)) or a 3-D NumPy array, "
        f"got {type(volume).__name__}"
    )


def _tf(tf: Any, volume: Volume) -> TransferFunction:
    """A TF from a TransferFunction, or a TF file or preset name (:func:`read_tf`)."""
    if isinstance(tf, TransferFunction):
        return tf
    if isinstance(tf, str | os.PathLike):
        return read_tf(tf, volume)
    raise TypeError(
        "tf must be a dvao TransferFunction (dvao.read_tf, dvao.random_tf), a TF file or a "
        f"preset name, got {type(tf).__name__}"
    )


def load_volume(path: PathLike, window: tuple[float, float] | None = None, **options) -> Volume:
    """Read any volume dvao reads (DICOM folder, NIfTI, NRRD, MetaImage, TIFF, VTI, VTK, raw +
    ``.dat``, NumPy) and normalise it to ``[0, 1]`` (min–max, or ``window`` in data units, e.g.
    ``(-1024, 3071)`` for CT in HU).

    >>> import dvao
    >>> dvao.load_volume(dvao.samples.SAMPLE_VOLUME).shape
    (128, 128, 128)
    """
    from dvao.volume.io import load_volume as _load

    return _load(path, window=window, **options)


def read_tf(path: PathLike | str, volume: Volume | None = None) -> TransferFunction:
    """Read a TF file (dvao/ParaView JSON, VolView, Slicer ``.vp``/``.vp.json``/``presets.xml:NAME``,
    Inviwo ``.itf``; ``FILE:NAME`` picks a preset of a list) or a preset name. With ``volume``, a
    TF in data units is re-expressed on the volume's normalisation (as every command does).

    >>> import dvao
    >>> dvao.read_tf("ct-bone").data_range
    (-1024.0, 3071.0)
    """
    from dvao.tf.formats import read_tf_or_preset

    tf = read_tf_or_preset(path)
    if volume is not None:
        from dvao.tf.space import tf_on_volume

        tf = tf_on_volume(tf, volume, str(path))
    return tf


def random_tf(volume: Volume, seed: int, variant: str = "paper") -> TransferFunction:
    """A random TF for ``volume`` from the paper's generator (trapezoids on histogram peaks).

    >>> import dvao
    >>> v = dvao.load_volume(dvao.samples.SAMPLE_VOLUME)
    >>> dvao.random_tf(v, 0).meta["seed"]
    0
    """
    from dvao.tf.random import random_transfer_function

    return random_transfer_function(_volume(volume).data, seed, variant)


def ambient_occlusion(
    volume: Volume, tf: TransferFunction, method: str = "dvao", **options
) -> AOResult:
    """AO by any method name (``mc``, ``mc-N``, ``mc-N+filter``, ``lao-N``, ``dvao[:MODEL]``,
    ``auto``; default the learned AO): :func:`dvao.infer.ambient_occlusion`, the one front door,
    with its options; here ``volume`` may also be a 3-D NumPy array and ``tf`` a TF file or
    preset name."""
    volume = _volume(volume)
    return _front_door(volume, _tf(tf, volume), method, **options)


def render_image(
    volume: Volume,
    tf: TransferFunction,
    ao: np.ndarray | None = None,
    *,
    size: tuple[int, int] = (512, 512),
    azimuth: float = 30.0,
    elevation: float = 20.0,
    zoom: float = 1.0,
    **settings: Any,
) -> np.ndarray:
    """A direct volume rendering ``[H, W, 3]`` (linear RGB in ``[0, 1]``) with optional AO;
    ``settings`` are fields of :class:`dvao.render.RenderSettings` (``shading``, ``step``, ...).
    ``volume`` may be a 3-D NumPy array and ``tf`` a TF file or preset name."""
    from dvao.render import Camera, RenderSettings
    from dvao.render import render as _render

    volume = _volume(volume)
    tf = _tf(tf, volume)
    image = _render(
        volume.data,
        volume.spacing,
        tf,
        ao=ao,
        camera=Camera(azimuth=azimuth, elevation=elevation, zoom=zoom),
        settings=RenderSettings(width=size[0], height=size[1], **settings),
    )
    return np.asarray(image)


def bake(
    volume: Volume, tf: TransferFunction, ao: np.ndarray | None = None, strength: float = 1.0
) -> np.ndarray:
    """The baked volume ``[z, y, x, 4]`` uint8: RGB = TF colour × AO term, A = TF opacity
    (:func:`dvao.render.bake.bake_rgba`); write it with
    :func:`dvao.volume.components.write_components` (``.vti``, ``.nrrd``, ``.nii.gz``)."""
    from dvao.render.bake import bake_rgba, to_uint8

    volume = _volume(volume)
    return to_uint8(bake_rgba(volume.data, _tf(tf, volume), ao, strength))


def to_pyvista(
    volume: Volume, tf: TransferFunction, ao: np.ndarray | None = None, strength: float = 1.0
):
    """A ``pyvista.ImageData`` holding the baked RGBA volume (:func:`bake`) as its ``rgba``
    point data, with the volume's spacing, origin and direction (``pip install
    'dvao[pyvista]'``). Render it with the colours as they are::

        grid = dvao.to_pyvista(volume, tf, ao)
        plotter.add_volume(grid, scalars="rgba", clim=(0, 255), shade=False,
                           opacity_unit_distance=min(volume.spacing))

    (``opacity_unit_distance``: a dvao TF opacity is the opacity of one smallest voxel.)"""
    try:
        import pyvista as pv
    except ImportError:
        raise DvaoError("to_pyvista needs PyVista: pip install 'dvao[pyvista]'") from None
    from dvao.volume.components import vtk_image

    volume = _volume(volume)
    return pv.wrap(vtk_image(bake(volume, tf, ao, strength), volume, "rgba"))


def save_png(image: np.ndarray, path: PathLike) -> None:
    """Write a rendering as an 8-bit PNG (atomically)."""
    from dvao.render import save_png as _save

    _save(image, path)
