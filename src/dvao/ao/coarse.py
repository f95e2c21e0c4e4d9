"""Monte Carlo AO marched on a coarser grid and read back on the volume's own: a hint at scale.

A learned AO that corrects a few-ray Monte Carlo estimate (:mod:`dvao.nn.denoiser`) does not
need that estimate at full resolution: its error is what the network removes. On a grid ``f``
times coarser along each axis the march takes ``f⁴`` times fewer samples (``f³`` fewer voxels,
the same ray length in ``f`` times fewer steps); measured at ``f = 2`` on a mostly empty scan it
runs 1.6–2.8× faster, because the full-resolution march skips more empty tiles
(``docs/scale.md``), and it holds ``f³`` times less memory.

The coarse estimate keeps the ground truth's world (``docs/ao.md``, "Other resolutions"):

- **Averaged, then classified.** Each ``f³`` block of voxels becomes the opacity of its mean
  intensity, ``lut(mean(intensity))``, and the rays interpolate that coarse opacity (an identity
  table). Of four ways measured on training items (``docs/research/coarse_hint_study.py``,
  ``docs/scale.md``), this one was nearest the ground truth: classifying first and averaging the
  opacity made the hint darker, classifying the interpolated coarse intensity at each sample made
  it brighter, and their blend was in between but further off.
- **The fine grid's units.** The rays use the fine grid's AO unit and diagonal (the same reach in
  millimetres), a step ``f`` times the asked one in those units, opacity-corrected
  (:func:`dvao.ao.settings.corrected_lut`: one step per coarse voxel), and a first sample
  ``f − 1`` units further out: a coarse voxel's interpolation reaches ``f`` times as far, so at
  the ground truth's 1.5 units a surface voxel would read its own block (self-occlusion).
- **Read back trilinearly** (:func:`upsample`): fine voxel ``i`` at coarse index
  ``(i + 0.5)/f − 0.5`` along each axis, clamped to the coarse grid, interpolated z, then y,
  then x. Each fine voxel's value depends only on its index and the coarse grid, so any box of it
  (a brick with its halo) gives the same numbers as the whole grid, bit for bit.

The hint is an estimate for a network to correct, not an AO of its own: thin structures (fibres,
vessels one voxel wide) vanish in the average, and it is what the network learns to put back.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from dvao.ao.settings import AOSettings
from dvao.errors import DvaoError

FACTORS = (1, 2, 4)
"""Coarsening factors a hint may use (1 = the volume's own grid)."""

READ_SLICES = 64
"""Fine slices :func:`march_coarse` reads at a time by default (a multiple of every factor)."""

IDENTITY = np.linspace(0.0, 1.0, 4096, dtype=np.float32)
"""The table through which the coarse opacity is marched (texel ``t`` reads ``t / 4095``)."""


def check_factor(factor: int) -> int:
    """``factor`` when it is one of :data:`FACTORS`, else a one-line :class:`DvaoError`."""
    if isinstance(factor, bool) or factor not in FACTORS:
        raise DvaoError(f"the hint's coarsening factor must be one of {FACTORS}, got {factor!r}")
    return int(factor)


def check_coarsen(coarsen: int, hint_coarsen: int = 1) -> int:
    """``coarsen`` when the AO may be computed on a grid that many times coarser (one of
    :data:`FACTORS`) by a method whose hint is already ``hint_coarsen`` times coarser than the
    grid it works on, so that the hint is marched ``coarsen · hint_coarsen`` times coarser than
    the volume (at most ``max(FACTORS)``); else a one-line :class:`DvaoError`."""
    if isinstance(coarsen, bool) or coarsen not in FACTORS:
        raise DvaoError(f"the AO grid's coarsening must be one of {FACTORS}, got {coarsen!r}")
    if coarsen * hint_coarsen not in FACTORS:
        raise DvaoError(
            f"this model marches its hint {hint_coarsen}× coarser than its grid, so a grid "
            f"{coarsen}× coarser would march it {coarsen * hint_coarsen}× coarser than the volume "
            f"(at most {max(FACTORS)}×): coarsen by {max(FACTORS) // hint_coarsen} at most"
        )
    return int(coarsen)


def coarse_shape(shape: tuple[int, int, int], factor: int) -> tuple[int, int, int]:
    """The coarse grid of ``shape``: ``ceil(n / factor)`` per axis.

    >>> coarse_shape((256, 255, 3), 2)
    (128, 128, 2)
    """
    return tuple(-(-int(n) // factor) for n in shape)


def block_mean(a: np.ndarray, factor: int) -> np.ndarray:
    """float32 mean of each ``factor³`` block of ``a`` (a block cut by the far faces: the mean of
    the voxels it holds).

    >>> float(block_mean(np.arange(8, dtype=np.float32).reshape(2, 2, 2), 2)[0, 0, 0])
    3.5
    """
    a = np.asarray(a, np.float32)
    if factor == 1:
        return a.copy()
    from dvao.ao._coarse_kernels import block_mean_float32

    return block_mean_float32(a, factor, coarse_shape(a.shape, factor))


FAST_UPSAMPLE = 1 << 16
"""Boxes of at least this many fine voxels are read back by a parallel numba kernel
(:mod:`dvao.ao._coarse_kernels`: the same float32 operations in the same order, so the same bits);
smaller ones by NumPy, without a compilation."""


def _axis_weights(start: int, stop: int, factor: int, coarse: int):
    """Lower and upper coarse index and upper weight of the fine voxels ``start…stop−1``."""
    pos = (np.arange(start, stop, dtype=np.float64) + 0.5) / factor - 0.5
    pos = np.clip(pos, 0.0, coarse - 1)
    lo = np.minimum(np.floor(pos).astype(np.int64), max(coarse - 2, 0))
    hi = np.minimum(lo + 1, coarse - 1)
    return lo, hi, (pos - lo).astype(np.float32)


def upsample(
    coarse: np.ndarray,
    factor: int,
    shape: tuple[int, int, int],
    box: tuple[slice, slice, slice] | None = None,
) -> np.ndarray:
    """Trilinear reading of ``coarse`` (the :func:`coarse_shape` of ``shape``) on the fine grid
    ``shape``, or on its ``box`` (slices with steps of 1): float32, the same values for a voxel
    whatever box holds it."""
    if coarse.shape != coarse_shape(shape, factor):
        raise DvaoError(
            f"a coarse grid {coarse.shape} does not belong to {tuple(shape)} at factor {factor}"
        )
    box = box or tuple(slice(0, n) for n in shape)
    ranges = [s.indices(n)[:2] for s, n in zip(box, shape)]
    if factor == 1:
        return np.array(coarse[tuple(slice(a, b) for a, b in ranges)], np.float32)
    weights = [_axis_weights(a, b, factor, m) for (a, b), m in zip(ranges, coarse.shape)]
    if any(len(w) == 0 for _, _, w in weights):
        return np.empty(tuple(b - a for a, b in ranges), np.float32)
    # only the coarse slices this box reads (``coarse`` may be a zarr array or a memory map)
    first = int(weights[0][0].min())
    out = np.asarray(coarse[first : int(weights[0][1].max()) + 1], np.float32)
    weights[0] = (weights[0][0] - first, weights[0][1] - first, weights[0][2])
    if math.prod(len(w) for _, _, w in weights) >= FAST_UPSAMPLE:
        from dvao.ao._coarse_kernels import upsample_float32

        return upsample_float32(out, weights)
    for axis, (lo, hi, w) in enumerate(weights):
        view = [None, None, None]
        view[axis] = slice(None)
        w = w[tuple(view)]
        out = np.take(out, lo, axis=axis) * (np.float32(1) - w) + np.take(out, hi, axis=axis) * w
    return out


READBACK_SLICES = 16
"""Slices of the fine grid :func:`upsample_into` writes at a time: the interpolation's
temporaries stay a few slices' size, and an output chunked this deep gets whole chunks."""


def upsample_into(
    coarse,
    factor: int,
    out,
    *,
    skip: Callable[[int, int], bool] | None = None,
    done: Callable[[int, int], None] | None = None,
    cancel: Callable[[], bool] | None = None,
) -> None:
    """:func:`upsample` of ``coarse`` into ``out`` (the fine grid; anything that takes slice
    assignment: an array, a memory map, a zarr array), :data:`READBACK_SLICES` slices at a
    time. ``skip(z0, z1)``: slices already written (a resumed run); ``done(z0, z1)``: called
    after each part is written; ``cancel()``: stop between parts (:class:`dvao.ao.Cancelled`)."""
    from dvao.ao._slabs import Cancelled

    shape = tuple(out.shape)
    every = (slice(None), slice(None))
    for z0 in range(0, shape[0], READBACK_SLICES):
        z1 = min(shape[0], z0 + READBACK_SLICES)
        if skip is not None and skip(z0, z1):
            continue
        if cancel is not None and cancel():
            raise Cancelled("cancelled")
        out[z0:z1] = upsample(coarse, factor, shape, (slice(z0, z1), *every))
        if done is not None:
            done(z0, z1)


def coarse_settings(settings: AOSettings, factor: int) -> AOSettings:
    """``settings`` marched ``factor`` times coarser: a step ``factor`` times longer and the first
    sample ``factor − 1`` units further out (in the fine grid's AO units; module docstring)."""
    return settings.replace(step=settings.step * factor, offset=settings.offset + factor - 1)


def _coarse_march(shape, spacing, settings: AOSettings, factor: int):
    """The coarse grid's spacing, the fine grid's AO unit and diagonal, and the settings the
    coarse grid is marched with."""
    grid = tuple(float(s) * factor for s in spacing)
    unit = float(min(spacing))
    diagonal = math.sqrt(sum((n * s) ** 2 for n, s in zip(shape, spacing)))
    return grid, unit, diagonal, coarse_settings(settings, factor)


def march_slab(
    shape: tuple[int, int, int],
    spacing: tuple[float, float, float],
    settings: AOSettings,
    factor: int,
) -> int:
    """Slices of the coarse grid :func:`march_coarse` marches at a time
    (:func:`dvao.ao.monte_carlo.slab_for` of that grid): an output chunked this deep gets whole
    chunks from each slab."""
    from dvao.ao.monte_carlo import slab_for

    grid, unit, diagonal, marched = _coarse_march(shape, spacing, settings, factor)
    return slab_for(coarse_shape(shape, factor), grid, marched, unit=unit, diagonal=diagonal)


def march_coarse(
    read: Callable[[int, int], np.ndarray],
    shape: tuple[int, int, int],
    lut: np.ndarray,
    spacing: tuple[float, float, float],
    settings: AOSettings,
    factor: int,
    *,
    device: str = "cpu",
    cancel: Callable[[], bool] | None = None,
    slab_slices: int = READ_SLICES,
    out=None,
    skip: Callable[[int, int], bool] | None = None,
    done: Callable[[int, int], None] | None = None,
) -> np.ndarray:
    """Monte Carlo AO of a volume on the grid ``factor`` times coarser (module docstring).

    Args:
        read: ``read(z0, z1)`` gives the normalised float32 intensities of fine slices
            ``z0 ≤ z < z1`` (all rows and columns); it is read ``slab_slices`` at a time (rounded
            to a multiple of ``factor``), so the fine volume never has to be held whole.
        shape, spacing: the fine grid.
        lut: the opacity lookup table (as for :func:`dvao.ao.monte_carlo_ao`).
        settings: the estimate's rays and step (in the fine grid's units).
        factor: one of :data:`FACTORS`.
        out: where the coarse AO goes (anything of the coarse shape that takes slice assignment,
            e.g. a zarr array; default a new array), slab by slab of the coarse grid.
        skip, done: ``skip(z0, z1)`` says a slab of the coarse grid is in ``out`` already (a
            resumed run); ``done(z0, z1)`` is called after each slab is stored
            (:func:`dvao.ao.monte_carlo_ao_in_slabs`).

    Returns:
        ``out``: float32 AO on :func:`coarse_shape` ``(shape, factor)``; :func:`upsample` reads it
        on the fine grid.
    """
    from dvao.ao.monte_carlo import monte_carlo_ao_in_slabs
    from dvao.tf import lookup

    factor = check_factor(factor)
    small = coarse_shape(shape, factor)
    opacity = np.empty(small, np.float32)
    step = max(factor, slab_slices // factor * factor)
    for z0 in range(0, shape[0], step):
        z1 = min(shape[0], z0 + step)
        part = np.asarray(read(z0, z1), np.float32)
        if part.shape != (z1 - z0, *shape[1:]):
            raise DvaoError(f"the volume reader gave shape {part.shape} for slices {z0}…{z1}")
        opacity[z0 // factor : -(-z1 // factor)] = lookup(lut, block_mean(part, factor))
    grid, unit, diagonal, marched = _coarse_march(shape, spacing, settings, factor)
    if out is None:
        out = np.empty(small, np.float32)
    elif tuple(out.shape) != small:
        raise DvaoError(f"the coarse AO's array has shape {tuple(out.shape)}, not {small}")
    monte_carlo_ao_in_slabs(
        lambda z0, z1: opacity[z0:z1],
        small,
        IDENTITY,
        grid,
        marched,
        out,
        slab=march_slab(shape, spacing, settings, factor),
        unit=unit,
        diagonal=diagonal,
        skip=skip,
        done=done,
        cancel=cancel,
        device=device,
    )
    return out


def monte_carlo_ao_coarse(
    intensity: np.ndarray,
    lut: np.ndarray,
    spacing: tuple[float, float, float],
    settings: AOSettings,
    factor: int,
    *,
    device: str = "cpu",
    cancel: Callable[[], bool] | None = None,
) -> np.ndarray:
    """Monte Carlo AO of an in-memory volume marched ``factor`` times coarser (:func:`march_coarse`)
    and read back on its own grid (:func:`upsample`); ``factor = 1`` is
    :func:`dvao.ao.monte_carlo_ao` itself."""
    from dvao.ao.monte_carlo import monte_carlo_ao

    if check_factor(factor) == 1:
        return monte_carlo_ao(intensity, lut, spacing, settings, device=device, cancel=cancel)
    data = np.asarray(intensity, np.float32)
    coarse = march_coarse(
        lambda z0, z1: data[z0:z1],
        data.shape,
        lut,
        spacing,
        settings,
        factor,
        device=device,
        cancel=cancel,
    )
    return upsample(coarse, factor, data.shape)
