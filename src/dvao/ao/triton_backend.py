"""The ray marcher as one fused Triton kernel: the fast GPU path (``device="cuda"``).

One program marches ``BLOCK`` consecutive voxels ``i`` of a row ``(k, j)`` through every direction
and step, keeping each ray's occlusion in registers. It reads the same
:class:`~dvao.ao.rays.RayTables` as the CPU kernel: per (direction, step) one neighbour
offset and one set of trilinear weights shared by all voxels, so the eight neighbour loads of a
program are eight contiguous (coalesced) runs of the padded volume, and the lookup-table read is
a gather from a 16 KB table that caches well. A lane stops at early termination or when its ray
leaves the box (``min`` of the per-axis limits); a program leaves a direction's step loop as soon
as none of its lanes is live. The PyTorch path (:mod:`dvao.ao.torch_backend`) launches ~20 tensor
operations per step instead; it is what runs where Triton is missing.

Tested on the CPU with Triton's interpreter (``TRITON_INTERPRET=1``) against the plain oracle;
on a GPU by ``pytest -m gpu``.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable

import numpy as np

from dvao.ao._slabs import Progress, slabs
from dvao.ao.directions import ray_directions
from dvao.ao.rays import ray_tables
from dvao.ao.settings import AOSettings, check_inputs, corrected_lut, ray_geometry
from dvao.errors import DvaoError

BLOCK = 128
"""Voxels per program (a run along x)."""


def available() -> bool:
    """True when Triton can be imported."""
    try:
        import triton  # noqa: F401
    except ImportError:
        return False
    return True


@functools.cache
def _kernel():
    import triton
    import triton.language as tl

    @triton.jit
    def march_kernel(
        vp,
        lut,
        oz,
        oy,
        ox,
        wz,
        wy,
        wx,
        lim_z,
        lim_y,
        lim_x,
        out,
        k0,
        Z,
        Y,
        X,
        D,
        M,
        n_tex,
        es,
        inv_d,
        inv_m,
        SPREAD: tl.constexpr,
        BLOCK: tl.constexpr,
    ):
        # D, M, Y, ... may arrive as compile-time constants (Triton specialises integers equal to 1):
        # only tensor arithmetic below, no methods on them.
        row = tl.program_id(0)
        k = k0 + row // Y
        j = row % Y
        i = tl.program_id(1) * BLOCK + tl.arange(0, BLOCK)
        in_row = i < X
        X2 = X + 2
        P = (Y + 2) * X2
        top = n_tex - 1
        ftop = (top + 0.0).to(tl.float32)
        light = tl.zeros((BLOCK,), dtype=tl.float32)
        for d in range(0, D):
            lyz = tl.minimum(tl.load(lim_y + d * Y + j), tl.load(lim_z + d * Z + k))
            n = tl.minimum(tl.load(lim_x + d * X + i, mask=in_row, other=0), lyz)
            occ = tl.zeros((BLOCK,), dtype=tl.float32)
            dark = tl.zeros((BLOCK,), dtype=tl.float32)
            m = d * 0
            live = tl.max(n, axis=0) > 0
            while live:
                t = d * M + m
                base = (
                    (k + tl.load(oz + t) + 1) * P
                    + (j + tl.load(oy + t) + 1) * X2
                    + tl.load(ox + t)
                    + 1
                )
                ax1 = tl.load(wx + t)
                ay1 = tl.load(wy + t)
                az1 = tl.load(wz + t)
                ax0 = 1.0 - ax1
                ay0 = 1.0 - ay1
                az0 = 1.0 - az1
                act = (m < n) & (occ < es)
                p = vp + base + i
                c00 = (
                    tl.load(p, mask=act, other=0.0) * ax0
                    + tl.load(p + 1, mask=act, other=0.0) * ax1
                )
                c01 = (
                    tl.load(p + X2, mask=act, other=0.0) * ax0
                    + tl.load(p + X2 + 1, mask=act, other=0.0) * ax1
                )
                c10 = (
                    tl.load(p + P, mask=act, other=0.0) * ax0
                    + tl.load(p + P + 1, mask=act, other=0.0) * ax1
                )
                c11 = (
                    tl.load(p + P + X2, mask=act, other=0.0) * ax0
                    + tl.load(p + P + X2 + 1, mask=act, other=0.0) * ax1
                )
                v = (c00 * ay0 + c01 * ay1) * az0 + (c10 * ay0 + c11 * ay1) * az1
                v = tl.minimum(tl.maximum(v, 0.0), 1.0)
                pos = v * ftop
                tex = tl.minimum(pos.to(tl.int32), top - 1)
                f = pos - tex.to(tl.float32)
                a0 = tl.load(lut + tex, mask=act, other=0.0)
                a1 = tl.load(lut + tex + 1, mask=act, other=0.0)
                alpha = a0 * (1.0 - f) + a1 * f
                delta = tl.where(act, (1.0 - occ) * alpha, 0.0)
                occ += delta
                if SPREAD:
                    dark += delta * ((M - m).to(tl.float32) * inv_m)
                m += 1
                live = tl.max(((m < n) & (occ < es)).to(tl.int32), axis=0) > 0
            if SPREAD:
                light += 1.0 - dark
            else:
                light += 1.0 - occ
        tl.store(out + row * X + i, light * inv_d, mask=in_row)

    return march_kernel


def triton_march(
    intensity: np.ndarray,
    lut: np.ndarray,
    spacing: tuple[float, float, float],
    settings: AOSettings,
    *,
    spread: bool,
    unit: float | None = None,
    diagonal: float | None = None,
    device: str = "cuda",
    progress: Progress = False,
    cancel: Callable[[], bool] | None = None,
    slab_samples: float = 4e9,
) -> np.ndarray:
    """AO (ground truth when ``spread`` is False, LAO spread light otherwise) with Triton.

    Same arguments and result as :func:`dvao.ao.monte_carlo_ao`; ``device`` is a CUDA device
    (or ``"cpu"`` under ``TRITON_INTERPRET=1``); ``cancel`` is checked between slabs of z-slices
    of about ``slab_samples`` nominal samples (at least one slice).
    """
    import torch

    intensity, lut = check_inputs(intensity, lut)
    geo = ray_geometry(intensity.shape, spacing, settings, unit, diagonal)
    tab = ray_tables(intensity.shape, geo, ray_directions(settings))
    Z, Y, X = intensity.shape
    if (Z + 2) * (Y + 2) * (X + 2) >= 1 << 31:
        raise DvaoError(f"volume {Z}×{Y}×{X} is too large for the Triton kernel's 32-bit indices")
    dev = torch.device(device)

    def put(a, dtype):
        return torch.from_numpy(np.ascontiguousarray(a, dtype=dtype)).to(dev)

    vp = put(np.pad(intensity, 1), np.float32)
    lut_t = put(corrected_lut(lut, settings), np.float32)
    tables = [put(getattr(tab, n), np.int32) for n in ("oz", "oy", "ox")]
    tables += [put(getattr(tab, n), np.float32) for n in ("wz", "wy", "wx")]
    tables += [put(getattr(tab, n), np.int32) for n in ("lim_z", "lim_y", "lim_x")]
    D, M = tab.oz.shape
    kernel = _kernel()
    slab = max(1, min(Z, int(slab_samples // max(1, Y * X * D * M))))
    out = np.empty((Z, Y, X), np.float32)
    with (
        torch.cuda.device(dev) if dev.type == "cuda" else contextlib.nullcontext()
    ):  # launch on that GPU
        for k0, k1 in slabs(Z, slab, desc="AO (triton)", progress=progress, cancel=cancel):
            res = torch.empty(((k1 - k0) * Y, X), dtype=torch.float32, device=dev)
            grid = ((k1 - k0) * Y, -(-X // BLOCK))
            kernel[grid](
                vp,
                lut_t,
                *tables,
                res,
                k0,
                Z,
                Y,
                X,
                D,
                M,
                lut_t.numel(),
                float(settings.early_stop),
                1.0 / D,
                1.0 / M,
                SPREAD=bool(spread),
                BLOCK=BLOCK,
            )
            out[k0:k1] = res.reshape(k1 - k0, Y, X).clamp(0.0, 1.0).cpu().numpy()
    return out
