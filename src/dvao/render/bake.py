"""AO baked into the colours of a volume, for renderers that take no AO input (VTK, PyVista,
ParaView, 3D Slicer, vtk.js).

None of the common renderers takes a per-voxel AO channel: VTK's ``ambient`` coefficient is one
number per component. What they all render is a volume whose components *are* the colour and
opacity (VTK's ``IndependentComponents`` off: the first three components are the colour, the
fourth goes through the opacity function). :func:`bake_rgba` makes that volume with the same
lookup tables as ``dvao render`` (docs/rendering.md): per voxel

    RGB = TF_rgb(v) · AO_s,   AO_s = 1 − strength · (1 − AO),   A = TF_α(v)

so a renderer that shows the colours as they are (shading off, or ambient 1) gives the picture
``dvao render --no-shading`` gives. Classification happens before interpolation here (the
renderer interpolates the baked colours), where ``dvao render`` classifies after it: the two
differ at sharp TF edges, by the usual pre- against post-classification difference.
:func:`intensity_and_ao` is the 2-component variant for renderers that mix the channels
themselves (vtk.js ``ColorMixPreset.CUSTOM``).
"""

from __future__ import annotations

import numpy as np

from dvao.errors import DvaoError
from dvao.tf.transfer_function import TEXELS, TransferFunction, lookup


def _check_ao(intensity: np.ndarray, ao: np.ndarray | None, strength: float) -> None:
    if not 0.0 <= float(strength) <= 1.0:
        raise DvaoError(f"the AO strength must lie in [0, 1], got {strength}")
    if ao is None:
        return
    if ao.shape != intensity.shape:
        raise DvaoError(
            f"the AO volume {list(ao.shape)} must have the volume's grid {list(intensity.shape)}"
        )
    finite = np.isfinite(ao)
    if not finite.all():
        raise DvaoError("the AO volume holds NaN or infinite values")
    if ao.size and (float(ao.min()) < -1e-6 or float(ao.max()) > 1 + 1e-6):
        raise DvaoError(
            f"AO values must lie in [0, 1] (1 = unoccluded), got {float(ao.min()):.3g} … "
            f"{float(ao.max()):.3g}"
        )


def bake_rgba(
    intensity: np.ndarray,
    tf: TransferFunction,
    ao: np.ndarray | None = None,
    strength: float = 1.0,
) -> np.ndarray:
    """``[z, y, x, 4]`` float32 in ``[0, 1]``: the TF colour darkened by the AO term, and the
    TF opacity (module docstring). ``intensity`` is normalised (``[0, 1]``), ``tf`` in the same
    space, ``ao`` on the same grid (None: no AO)."""
    intensity = np.asarray(intensity, np.float32)
    if intensity.ndim != 3:
        raise DvaoError(f"a volume needs 3 dimensions, got shape {list(intensity.shape)}")
    _check_ao(intensity, None if ao is None else np.asarray(ao), strength)
    out = np.empty((*intensity.shape, 4), np.float32)
    colors = tf.color_table(TEXELS)
    for c in range(3):
        out[..., c] = lookup(np.ascontiguousarray(colors[:, c]), intensity)
    out[..., 3] = lookup(tf.lookup_table(TEXELS), intensity)
    if ao is not None:
        term = 1.0 - np.float32(strength) * (1.0 - np.clip(np.asarray(ao, np.float32), 0, 1))
        out[..., :3] *= term[..., None]
    return out


def intensity_and_ao(intensity: np.ndarray, ao: np.ndarray) -> np.ndarray:
    """``[z, y, x, 2]`` float32: the normalised intensity and the AO, for renderers that mix."""
    intensity = np.asarray(intensity, np.float32)
    ao = np.asarray(ao, np.float32)
    _check_ao(intensity, ao, 1.0)
    return np.stack([intensity, np.clip(ao, 0, 1)], axis=-1)


def to_uint8(components: np.ndarray) -> np.ndarray:
    """Components in ``[0, 1]`` as uint8 (``round(255 · c)``)."""
    return np.round(np.clip(components, 0.0, 1.0) * 255.0).astype(np.uint8)


__all__ = ["bake_rgba", "intensity_and_ao", "to_uint8"]
