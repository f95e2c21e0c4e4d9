"""Volumes: the :class:`Volume` type (its docstring fixes the coordinate conventions),
normalisation, cropping and resizing, and file readers and writers (:mod:`dvao.volume.io`)."""

from dvao.volume.resample import Box, box_spacing, crop, resize_trilinear
from dvao.volume.volume import Volume, check_finite, normalization_of, normalize

__all__ = [
    "Box",
    "Volume",
    "box_spacing",
    "check_finite",
    "crop",
    "normalization_of",
    "normalize",
    "resize_trilinear",
]
