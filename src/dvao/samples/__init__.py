"""Built-in sample data (see ATTRIBUTION.md)."""

from pathlib import Path

SAMPLE_VOLUME = Path(__file__).with_name("bone_128x128x128.tif")
"""Micro-CT of trabecular bone, 128³ uint8, from qim3d (MIT)."""

SAMPLE_TF = Path(__file__).with_name("bone_tf.json")
"""The demo's fixed TF for the sample (normalised space): bone opaque, marrow transparent."""
