"""The TF a volume opens with when the user gives none: chosen from its data range and histogram.

A fixed ramp suits only some volumes: over the upper intensities it shows almost nothing of a CT
in Hounsfield units (bone is a thin band in a range that runs from air to metal) or of a 16-bit MR
whose bright tail is a few voxels, and nearly everything of a dense micro-CT. Two rules:

1. *The range looks like HU* (normalisation low ≤ −500 and high ≥ 1000 data units, as CT scans in
   HU are: air near −1000, bone and contrast up to several thousand): the ``ct-bone`` preset,
   re-expressed on the volume's normalisation, when it makes at least ``MIN_VISIBLE`` of the
   voxels visible; otherwise rule 2.
2. *Any other volume*: an opacity ramp that starts where the brightest ``BRIGHT_FRACTION``
   (10 %) of the non-background voxels begin, read off the cumulative histogram (1024 bins of
   the normalised intensity; voxels at the volume's minimum, its background, are left out). Its
   opacity is 0 at that threshold, 0.5 halfway to the top and 0.8 at the top. The threshold stays
   ≤ 0.95 so that a volume whose bright voxels are clipped to the top still gets a ramp.

On the shared real scans (micro-CT, CT in HU and windowed to 8 bits, MR, simulations) both rules
give a first image whose mean opacity over the volume's screen footprint lies in 0.06 … 0.4 at the
viewer's default camera (``tests/viewer/test_viewer_first_tf.py``).
"""

from __future__ import annotations

import numpy as np

from dvao.tf.transfer_function import TransferFunction
from dvao.volume.volume import Volume

BRIGHT_FRACTION = 0.10
"""Fraction of the non-background voxels that the histogram rule's ramp covers."""
MIN_VISIBLE = 0.002
"""Least fraction of voxels (opacity > 0.01) that ``ct-bone`` must show for rule 1 to apply."""
HU_LOW = -500.0
HU_HIGH = 1000.0
MAX_THRESHOLD = 0.95
BINS = 1024
COLORS = [[0.0, 0.9, 0.6, 0.4], [0.5, 0.95, 0.85, 0.7], [1.0, 1.0, 1.0, 1.0]]


def looks_like_hu(volume: Volume) -> bool:
    """Whether the data range of a normalised ``volume`` is that of a CT in Hounsfield units."""
    norm = volume.meta.get("normalization") or {}
    low, high = norm.get("low"), norm.get("high")
    return low is not None and high is not None and low <= HU_LOW and high >= HU_HIGH


def bright_threshold(intensity: np.ndarray, fraction: float = BRIGHT_FRACTION) -> float:
    """Normalised intensity above which the brightest ``fraction`` of the non-background voxels
    lie (background: the voxels in the lowest histogram bin), from the cumulative histogram."""
    counts, edges = np.histogram(intensity, bins=BINS, range=(0.0, 1.0))
    counts[0] = 0  # the background (the minimum maps to 0 after normalisation)
    total = counts.sum()
    if total == 0:
        return 0.5
    above = np.cumsum(counts[::-1])[::-1]  # voxels in bin k or higher
    k = int(np.flatnonzero(above >= fraction * total)[-1])
    return float(min(edges[k], MAX_THRESHOLD))


def ramp_tf(threshold: float, name: str) -> TransferFunction:
    """Opacity 0 up to ``threshold``, 0.5 halfway to 1, 0.8 at 1; warm colours."""
    t = float(threshold)
    opacity = [[0.0, 0.0], [t, 0.0], [t + 0.5 * (1.0 - t), 0.5], [1.0, 0.8]]
    if t <= 0.0:
        opacity = opacity[1:]
    return TransferFunction(np.array(opacity), np.array(COLORS), name=name)


def first_tf(volume: Volume) -> TransferFunction:
    """The TF a normalised ``volume`` opens with (module docstring); ``meta["first"]`` names the
    rule and ``meta["why"]`` says why in one line."""
    from dvao.tf import lookup
    from dvao.tf.presets import preset

    if looks_like_hu(volume):
        norm = volume.meta["normalization"]
        tf = preset("ct-bone").to_normalized(norm["low"], norm["high"])
        visible = float((lookup(tf.lookup_table(4096), volume.data) > 0.01).mean())
        if visible >= MIN_VISIBLE:
            tf.meta.update(
                first="ct-bone",
                why=f"the data range {norm['low']:g} … {norm['high']:g} looks like Hounsfield "
                "units: the ct-bone preset",
            )
            return tf
    t = bright_threshold(volume.data)
    tf = ramp_tf(t, "first")
    tf.meta.update(
        first="histogram",
        why=f"a ramp over the brightest {BRIGHT_FRACTION:.0%} of the voxels (from x = {t:.3f})",
    )
    return tf
