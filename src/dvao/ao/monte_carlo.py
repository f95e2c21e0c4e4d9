"""Monte Carlo ambient occlusion, the ground truth (``docs/ao.md``): the public function, which
runs the numba kernel (:mod:`dvao.ao.numba_backend`) on the CPU or a device backend
(:mod:`dvao.ao.devices`) elsewhere."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

import numpy as np

from dvao.ao._slabs import Progress
from dvao.ao.devices import march_on_device
from dvao.ao.settings import GROUND_TRUTH, AOSettings
from dvao.errors import DvaoError


def monte_carlo_ao(
    intensity: np.ndarray,
    lut: np.ndarray,
    spacing: tuple[float, float, float],
    settings: AOSettings = GROUND_TRUTH,
    *,
    unit: float | None = None,
    diagonal: float | None = None,
    device: str = "cpu",
    progress: Progress = False,
    cancel: Callable[[], bool] | None = None,
    slices: tuple[int, int] | None = None,
) -> np.ndarray:
    """Ground-truth ambient occlusion by ray marching (``docs/ao.md``).

    Args:
        intensity: float32 ``[z, y, x]`` normalised to ``[0, 1]``.
        lut: float32 ``(R,)`` opacity lookup table (texel ``t`` at intensity ``t/(R−1)``).
        spacing: ``(dz, dy, dx)`` in mm.
        settings: rays, step, offset, ray length, directions, early stop (world units).
        unit: mm per world unit (default ``min(spacing)``).
        diagonal: mm; the diagonal the ray length refers to (default: this grid's box). A
            dataset builder that computes AO on a cropped, resampled grid passes the original
            volume's ``unit = min(original spacing)`` and ``diagonal = original full diagonal``
            (and may pass a larger ``settings.step``; opacities are then corrected).
        device: ``"cpu"`` (numba kernel), ``"cuda"`` (Triton kernel, or PyTorch without Triton)
            or ``"torch-cpu"`` (:mod:`dvao.ao.devices`).
        progress: ``True`` for a progress bar on stderr, or a callable ``progress(done, total)``
            (:mod:`dvao.ao._slabs`).
        cancel: called between chunks of rows (~0.2 s); when it returns True, :class:`Cancelled` is raised.
        slices: ``(k0, k1)``: the AO of these slices only, the values the whole grid gives
            there (:func:`monte_carlo_ao_in_slabs` marches a volume slab by slab with it).

    Returns:
        float32 AO on the same grid (or its ``slices``), in ``[0, 1]``; 1 = unoccluded.
    """
    return march_on_device(
        intensity,
        lut,
        spacing,
        settings,
        spread=False,
        unit=unit,
        diagonal=diagonal,
        device=device,
        progress=progress,
        cancel=cancel,
        desc="ground-truth AO",
        slices=slices,
    )


def ray_reach(
    shape: tuple[int, int, int],
    spacing: tuple[float, float, float],
    settings: AOSettings = GROUND_TRUTH,
    *,
    unit: float | None = None,
    diagonal: float | None = None,
) -> tuple[int, int, int]:
    """Voxels per axis ``(z, y, x)`` beyond a voxel that its rays and their trilinear reads can
    reach: the last sample's distance over the axis' world spacing, plus the neighbour read and
    one voxel of margin. A sub-volume whose faces lie at least this far from a voxel (or on the
    volume's own faces) gives that voxel the AO the whole volume gives it."""
    from dvao.ao.settings import ray_geometry

    geo = ray_geometry(shape, spacing, settings, unit, diagonal)
    last = geo.offset + (geo.samples - 1) * geo.step
    return tuple(math.ceil(last / s) + 2 for s in geo.world_spacing)


SLAB_BYTES = 1 << 30
"""Working set of one slab of :func:`monte_carlo_ao_in_slabs` chosen by :func:`slab_for`."""


def slab_for(
    shape: tuple[int, int, int],
    spacing: tuple[float, float, float],
    settings: AOSettings,
    budget: int = SLAB_BYTES,
    *,
    unit: float | None = None,
    diagonal: float | None = None,
) -> int:
    """Slices per slab whose march (with its reach) fits ``budget`` bytes: the whole depth when
    the whole volume does, else the largest power-of-two fraction of it, at least 8. ``unit``
    and ``diagonal``: as for :func:`monte_carlo_ao`."""
    from dvao.ao.numba_backend import estimate_bytes
    from dvao.ao.settings import ray_geometry

    samples = ray_geometry(shape, spacing, settings, unit, diagonal).samples
    depth = int(shape[0])
    if estimate_bytes(shape, settings.rays, samples) <= budget:
        return depth
    reach = ray_reach(shape, spacing, settings, unit=unit, diagonal=diagonal)[0]
    slab = depth
    while slab > 8:
        slab = max(8, slab // 2)
        rows = (min(depth, slab + 2 * reach), *shape[1:])
        if estimate_bytes(rows, settings.rays, samples) <= budget:
            break
    return slab


class SlabReader(Protocol):
    def __call__(self, z0: int, z1: int) -> np.ndarray:
        """Normalised float32 intensities of slices ``z0 ≤ z < z1`` (all rows and columns)."""


def monte_carlo_ao_in_slabs(
    read: SlabReader,
    shape: tuple[int, int, int],
    lut: np.ndarray,
    spacing: tuple[float, float, float],
    settings: AOSettings,
    out,
    *,
    slab: int,
    skip: Callable[[int, int], bool] | None = None,
    done: Callable[[int, int], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    device: str = "cpu",
    unit: float | None = None,
    diagonal: float | None = None,
) -> None:
    """Monte Carlo AO of a volume too large to hold whole, ``slab`` slices at a time.

    Each slab reads its slices and :func:`ray_reach` more on either side through
    ``read(z0, z1)``, marches only its own slices (:func:`monte_carlo_ao` with ``slices``) and
    stores them in ``out[z0:z1]`` (a NumPy array, a memory map, a zarr array): the values the
    whole volume gives, with ray lengths and units of the whole volume. Memory is one slab's with
    its reach. ``skip(z0, z1)`` (optional) tells that a slab is already in ``out`` (a resumed
    run); ``done(z0, z1)`` is called after each slab is stored. ``unit`` and ``diagonal``
    (default: this grid's): as for :func:`monte_carlo_ao`.
    """
    if slab < 1:
        raise DvaoError(f"a slab needs at least one slice, got {slab}")
    depth = int(shape[0])
    unit = min(spacing) if unit is None else unit
    if diagonal is None:
        diagonal = math.sqrt(sum((n * s) ** 2 for n, s in zip(shape, spacing)))
    reach = ray_reach(shape, spacing, settings, unit=unit, diagonal=diagonal)[0]
    for z0 in range(0, depth, slab):
        z1 = min(depth, z0 + slab)
        if skip is not None and skip(z0, z1):
            continue
        lo, hi = max(0, z0 - reach), min(depth, z1 + reach)
        part = read(lo, hi)
        if part.shape != (hi - lo, *shape[1:]):
            raise DvaoError(f"slab reader gave shape {part.shape} for slices {lo}…{hi}")
        ao = monte_carlo_ao(
            part,
            lut,
            spacing,
            settings,
            unit=unit,
            diagonal=diagonal,
            cancel=cancel,
            device=device,
            slices=(z0 - lo, z1 - lo),
        )
        out[z0:z1] = ao
        if done is not None:
            done(z0, z1)


def nominal_samples(shape: tuple[int, int, int], rays: int, samples: int) -> float:
    """Voxels × rays × samples per ray: the work measure of ``samples_per_second``."""
    return float(math.prod(shape)) * rays * samples
