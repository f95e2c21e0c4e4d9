"""Volumes: the :class:`Volume` type (its docstring fixes the coordinate conventions),
normalisation, cropping and resizing, and file readers and writers (:mod:`dvao.volume.io`)."""

from dvao.volume.io import load_volume, read_volume, write_volume
from dvao.volume.resample import Box, box_spacing, crop, resize_trilinear
from dvao.volume.volume import Volume, check_finite, normalization_of, normalize

__all__ = [
    "Box",
    "Volume",
    "box_spacing",
    "check_finite",
    "crop",
    "load_volume",
    "normalization_of",
    "normalize",
    "read_volume",
    "resize_trilinear",
    "write_volume",
]
