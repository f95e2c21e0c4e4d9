"""The ray marcher in PyTorch: the CUDA fallback where Triton is missing (or ``DVAO_AO_BACKEND=torch``)
and, as ``device="torch-cpu"``, a cross-check on the CPU (:mod:`dvao.ao.devices`).

It uses the same :class:`~dvao.ao.rays.RayTables` as the numba kernel. For one
(direction, step) every voxel's sample sits at the same index offset, so the eight trilinear
neighbours of *all* voxels are eight shifted views of the padded volume: one step of every ray
is a handful of whole-slab tensor operations, with no gather except the lookup-table read.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from dvao.ao._slabs import Cancelled, Progress, slabs
from dvao.ao.directions import ray_directions
from dvao.ao.rays import ray_tables
from dvao.ao.settings import AOSettings, check_inputs, corrected_lut, ray_geometry


def _device(name: str):
    """The torch device of a device name that :func:`dvao.ao.devices.backend_for` accepted."""
    import torch

    return torch.device("cpu" if name in ("torch-cpu", "cpu") else name)


def torch_march(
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
    slab_voxels: int = 1 << 22,
) -> np.ndarray:
    """AO (ground truth when ``spread`` is False, LAO spread light otherwise) with PyTorch.

    Same arguments and result as :func:`dvao.ao.monte_carlo_ao`; ``slab_voxels`` bounds the
    output voxels per slab (``cancel`` is checked between slabs and every 8 directions).
    """
    import torch

    dev = _device(device)
    intensity, lut = check_inputs(intensity, lut)
    geo = ray_geometry(intensity.shape, spacing, settings, unit, diagonal)
    tab = ray_tables(intensity.shape, geo, ray_directions(settings))
    lut_t = torch.from_numpy(corrected_lut(lut, settings)).to(dev)
    top = lut_t.numel() - 1
    Z, Y, X = intensity.shape
    D, M = tab.oz.shape
    # Pad so every shifted view is in range, also for voxels whose sample is outside the box.
    pz, py, px = (int(max(-o.min(), o.max() + 1, 0)) + 1 for o in (tab.oz, tab.oy, tab.ox))
    vp = torch.from_numpy(np.pad(intensity, ((pz, pz + 1), (py, py + 1), (px, px + 1)))).to(dev)
    lim = [torch.from_numpy(a.astype(np.int32)).to(dev) for a in (tab.lim_z, tab.lim_y, tab.lim_x)]
    out = np.empty((Z, Y, X), np.float32)
    slab = max(1, min(Z, slab_voxels // max(1, Y * X)))
    es = float(settings.early_stop)
    for k0, k1 in slabs(Z, slab, desc="AO (torch)", progress=progress, cancel=cancel):
        light = torch.zeros((k1 - k0, Y, X), dtype=torch.float32, device=dev)
        for d in range(D):
            if cancel is not None and d % 8 == 7 and cancel():
                raise Cancelled("AO cancelled")
            count = torch.minimum(
                torch.minimum(lim[0][d, k0:k1, None, None], lim[1][d, None, :, None]),
                lim[2][d, None, None, :],
            )
            steps = int(count.max())
            occ = torch.zeros_like(light)
            dark = torch.zeros_like(light)
            for m in range(min(steps, M)):
                z0 = k0 + int(tab.oz[d, m]) + pz
                y0 = int(tab.oy[d, m]) + py
                x0 = int(tab.ox[d, m]) + px
                fz, fy, fx = (float(w[d, m]) for w in (tab.wz, tab.wy, tab.wx))
                nz = k1 - k0

                def view(a, b, c, z0=z0, y0=y0, x0=x0, nz=nz):
                    return vp[z0 + a : z0 + a + nz, y0 + b : y0 + b + Y, x0 + c : x0 + c + X]

                cx = [
                    [view(a, b, 0) * (1 - fx) + view(a, b, 1) * fx for b in (0, 1)] for a in (0, 1)
                ]
                v = (cx[0][0] * (1 - fy) + cx[0][1] * fy) * (1 - fz) + (
                    cx[1][0] * (1 - fy) + cx[1][1] * fy
                ) * fz
                pos = v.clamp(0.0, 1.0) * top
                t = pos.long().clamp(max=top - 1)
                f = pos - t.to(pos.dtype)
                alpha = lut_t[t] * (1 - f) + lut_t[t + 1] * f
                alive = (count > m) & (occ < es)
                delta = torch.where(alive, (1 - occ) * alpha, torch.zeros_like(alpha))
                occ += delta
                if spread:
                    dark += delta * ((M - m) / M)
            light += 1 - (dark if spread else occ)
        out[k0:k1] = (light / D).clamp(0.0, 1.0).cpu().numpy()
    return out
