"""Transfer functions: points → lookup table, classification, bounding boxes, random
generation (:mod:`dvao.tf.random`), presets and file formats (:mod:`dvao.tf.formats`)."""

from dvao.tf.formats import read_tf, write_tf
from dvao.tf.peaks import histogram_peaks
from dvao.tf.presets import PRESETS, preset
from dvao.tf.random import Trapezoid, random_transfer_function, sample_trapezoids, trapezoids_to_tf
from dvao.tf.transfer_function import (
    TEXELS,
    TransferFunction,
    classify,
    lookup,
    opacity_bounding_box,
)

__all__ = [
    "PRESETS",
    "TEXELS",
    "TransferFunction",
    "Trapezoid",
    "classify",
    "histogram_peaks",
    "lookup",
    "opacity_bounding_box",
    "preset",
    "random_transfer_function",
    "read_tf",
    "sample_trapezoids",
    "trapezoids_to_tf",
    "write_tf",
]
