"""Transfer functions: points → lookup table, classification, bounding boxes, random
generation (:mod:`dvao.tf.random`), presets and file formats (:mod:`dvao.tf.formats`)."""

from dvao.tf.peaks import histogram_peaks
from dvao.tf.random import Trapezoid, random_transfer_function, sample_trapezoids, trapezoids_to_tf
from dvao.tf.transfer_function import (
    TEXELS,
    TransferFunction,
    classify,
    lookup,
    opacity_bounding_box,
)

__all__ = [
    "TEXELS",
    "TransferFunction",
    "Trapezoid",
    "classify",
    "histogram_peaks",
    "lookup",
    "opacity_bounding_box",
    "random_transfer_function",
    "sample_trapezoids",
    "trapezoids_to_tf",
]
