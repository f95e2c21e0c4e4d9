"""Built-in sample data (see ATTRIBUTION.md)."""

from pathlib import Path

SAMPLE_VOLUME = Path(__file__).with_name("bone_128x128x128.tif")
"""Micro-CT of trabecular bone, 128³ uint8, from qim3d (MIT); in the training split."""

SAMPLE_TF = Path(__file__).with_name("bone_tf.json")
"""The fixed TF for the bone sample (normalised space): bone opaque, marrow transparent."""

DEMO_VOLUME = Path(__file__).with_name("cement_128x128x128.tif")
"""Micro-CT of cement, 128³ uint8, from qim3d (MIT): a volume of the pinned validation set."""

DEMO_TF = Path(__file__).with_name("cement_tf.json")
"""The validation set's ``micro-ct`` TF of the cement volume, with colours."""

DEMO_SPLIT = (
    "validation (docs/benchmarks/validation.json): no shipped model was trained or tuned on it"
)
"""Which split the demo volume is in, as the demo says it."""
