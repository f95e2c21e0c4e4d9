"""Transfer functions: points → lookup table, classification, bounding boxes, random
generation (:mod:`dvao.tf.random`), presets and file formats (:mod:`dvao.tf.formats`)."""

from dvao.tf.transfer_function import (
    TEXELS,
    TransferFunction,
    classify,
    lookup,
    opacity_bounding_box,
)

__all__ = ["TEXELS", "TransferFunction", "classify", "lookup", "opacity_bounding_box"]
