"""Ray tables: the voxel-independent part of every ray, shared by the CPU, PyTorch and Triton
marchers.

Every voxel casts the same directions with the same steps, so the offset of sample ``m`` of
direction ``d`` from the voxel centre is the same for every voxel: in index space it is
``u = t_m · d / s`` (``t_m = offset + m·step``), whose integer part picks the eight neighbours and
whose fraction gives the eight trilinear weights. The box is convex, so how many samples of a ray
lie strictly inside it splits per axis (``lim_*``), each computed with the very float64 expression
the plain implementation uses.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from dvao.ao.settings import RayGeometry


class RayTables(NamedTuple):
    """Per (direction, step) neighbour offsets and weights, and per-axis box limits.

    ``o*`` int32 ``[D, M]``: floor of the sample's index offset per axis; ``w*`` float32 ``[D, M]``:
    its fraction (weight of the upper neighbour). ``lim_*`` int32 ``[D, N_axis]``: samples inside
    the box along that axis. ``x_lo``/``x_hi`` int32 ``[D, M]``: the voxels ``i`` whose ray still
    has sample ``m`` inside along ``x`` form ``range(x_lo, x_hi)``. ``wm`` float32 ``[M]``: the
    spread-light weight ``(M − m)/M`` of sample ``m`` (:mod:`dvao.ao.lao`).

    A flat named tuple, so that the numba kernel takes it as one argument.
    """

    oz: np.ndarray
    oy: np.ndarray
    ox: np.ndarray
    wz: np.ndarray
    wy: np.ndarray
    wx: np.ndarray
    lim_z: np.ndarray
    lim_y: np.ndarray
    lim_x: np.ndarray
    x_lo: np.ndarray
    x_hi: np.ndarray
    wm: np.ndarray

    @property
    def rays(self) -> int:
        return self.oz.shape[0]

    @property
    def samples(self) -> int:
        return self.oz.shape[1]


def _axis_limits(n_vox: int, s: float, b: float, d: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Samples inside ``(0, b)`` along one axis, per direction and voxel (leading run of passes)."""
    c = (np.arange(n_vox, dtype=np.float64) + 0.5) * s
    out = np.empty((len(d), n_vox), np.int32)
    chunk = max(1, int(2e7 // max(1, n_vox * len(t))))
    for a in range(0, len(d), chunk):
        p = c[None, :, None] + t[None, None, :] * d[a : a + chunk, None, None]
        inside = (p > 0.0) & (p < b)
        out[a : a + chunk] = np.where(inside.all(-1), len(t), np.argmin(inside, axis=-1))
    return out


def ray_tables(shape: tuple[int, int, int], geo: RayGeometry, dirs: np.ndarray) -> RayTables:
    """Precompute the voxel-independent part of every ray (see the module docstring)."""
    t = geo.offset + np.arange(geo.samples, dtype=np.float64) * geo.step
    sz, sy, sx = geo.world_spacing
    fl, fr, lims = [], [], []
    for axis, (n_vox, s, b) in enumerate(zip(shape, (sz, sy, sx), geo.box)):
        comp = dirs[:, 2 - axis]  # world (x, y, z) components; array axis 0 is z
        u = t[None, :] * comp[:, None] / s
        f = np.floor(u)
        fl.append(f.astype(np.int32))
        fr.append((u - f).astype(np.float32))
        lims.append(_axis_limits(n_vox, s, b, comp, t))
    lim_x = lims[2]
    m = np.arange(geo.samples)
    has = lim_x[:, None, :] > m[None, :, None]  # [D, M, X]
    count = has.sum(-1)
    x_lo = np.where(count > 0, np.argmax(has, axis=-1), 0).astype(np.int32)
    x_hi = (x_lo + count).astype(np.int32)
    M = geo.samples
    wm = ((M - np.arange(M, dtype=np.float64)) / M).astype(np.float32)
    return RayTables(*fl, *fr, *lims, x_lo, x_hi, wm)
