"""The float32 table lookup of :func:`dvao.tf.lookup` as a parallel numba kernel: per value the
operations of the NumPy version, in float32 and in the same order (clamp, scale, truncate,
interpolate), so the results are the same bits."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(parallel=True, cache=True, nogil=True)
def _lookup(lut, flat, out):  # pragma: no cover (compiled)
    n = lut.shape[0]
    scale = np.float32(n - 1)
    zero, one = np.float32(0.0), np.float32(1.0)
    for k in numba.prange(flat.shape[0]):
        v = flat[k]
        if v < zero:
            v = zero
        elif v > one:
            v = one
        pos = v * scale
        i0 = min(np.int64(pos), n - 2)
        frac = pos - np.float32(i0)
        out[k] = lut[i0] * (one - frac) + lut[i0 + 1] * frac


def lookup_float32(lut: np.ndarray, intensity: np.ndarray) -> np.ndarray:
    """float32 ``lut`` read at float32 ``intensity`` (any shape): float32 of that shape."""
    flat = np.ascontiguousarray(intensity).reshape(-1)
    out = np.empty(flat.shape, np.float32)
    _lookup(lut, flat, out)
    return out.reshape(intensity.shape)
