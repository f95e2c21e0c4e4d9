"""Histogram peaks by 0-dimensional persistent homology (the authors' peak finder).

The paper centres its random trapezoids on "peaks in the volume histogram, ignoring peaks
representing air or visible parts of the scanner" (Sect. 3.1). The authors' code takes the
1000-bin histogram of the normalised intensities strictly inside ``(0.01, 1.0)`` (which drops
air at 0 and saturated values at 1) and ranks its local maxima by persistence.

Persistence (the elder rule). Sweep a water level from the highest bin down. A bin whose
neighbours are still dry starts a new peak ("birth" at its height); a bin that touches one
peak joins it; a bin that joins two peaks merges them, and the *lower* one (on equal heights the
one born later in the sweep) dies there. Its persistence is ``birth height − height of the
merging bin``. The highest peak never dies: its persistence is its height (it dies at level 0).
Equal heights are swept from left to right, so a plateau is one peak, born at its left end.
This is implemented with a union-find over the bins.

Quantised data. 8-bit volumes have only 256 levels, so a 1000-bin histogram is a comb with
empty bins between the levels and every level becomes a peak. When more than half of the bins
between the first and last occupied bin are empty (``smooth=None``, the default), the counts
are smoothed with a Gaussian whose σ (in bins) is the median gap between occupied bins (at
most ``bins / 50``); heights and persistences are then in smoothed counts. ``smooth=0`` turns this off (the authors' exact
behaviour), a positive ``smooth`` forces that σ.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dvao.errors import DvaoError


def persistent_peaks(counts: np.ndarray) -> list[tuple[int, float, float]]:
    """0-dim persistence of the local maxima of a 1-D sequence.

    Args:
        counts: ``(n,)`` heights (a histogram), finite.

    Returns:
        ``(index, height, persistence)`` of each peak (its birth bin), most persistent first;
        ties by height, then by index.
    """
    h = np.asarray(counts, dtype=np.float64).ravel()
    if not np.all(np.isfinite(h)):
        raise DvaoError("histogram counts contain NaN or infinite values")
    n = len(h)
    parent = np.full(n, -1, dtype=np.int64)  # -1: still dry
    birth: dict[int, int] = {}  # root -> bin where its peak was born
    deaths: dict[int, float] = {}  # birth bin -> level at which it merged into an older peak

    def find(i: int) -> int:
        root = i
        while parent[root] != root:
            root = parent[root]
        while parent[i] != root:  # path compression
            parent[i], i = root, parent[i]
        return root

    order = np.argsort(-h, kind="stable")  # descending, left to right on ties
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n)
    for i in order.tolist():
        parent[i] = i
        roots = {find(j) for j in (i - 1, i + 1) if 0 <= j < n and parent[j] >= 0}
        if not roots:
            birth[i] = i
            continue
        # The elder peak (higher birth, i.e. earlier in the sweep) survives.
        elder, *younger = sorted(roots, key=lambda r: rank[birth[r]])
        parent[i] = elder
        for r in younger:
            deaths[birth[r]] = h[i]
            parent[r] = elder
    peaks = [(b, float(h[b]), float(h[b] - deaths.get(b, 0.0))) for b in birth.values()]
    return sorted(peaks, key=lambda p: (-p[2], -p[1], p[0]))


def histogram_peaks(
    intensity: np.ndarray,
    bins: int = 1000,
    lo: float = 0.01,
    hi: float = 1.0,
    smooth: float | None = None,
    max_peaks: int | None = None,
) -> list[dict[str, Any]]:
    """Persistent peaks of the histogram of normalised intensities.

    Args:
        intensity: normalised intensities (any shape; NaN and values outside ``(lo, hi)`` are
            ignored).
        bins: number of histogram bins over ``[lo, hi]`` (the authors use 1000).
        lo, hi: only values strictly inside ``(lo, hi)`` count (drops air at 0 and the
            saturated top).
        smooth: Gaussian σ in bins; ``None`` = automatic for quantised data (module docstring);
            ``0`` = none.
        max_peaks: keep at most this many (the most persistent).

    Returns:
        One dict per peak, most persistent first: ``position`` (bin centre, normalised
        intensity), ``height`` and ``persistence`` (voxel counts, smoothed if smoothing was
        applied), ``relative_persistence`` (persistence / the largest persistence) and ``bin``.
        Empty when no value lies inside ``(lo, hi)`` (e.g. constant or binary volumes).
    """
    if not (isinstance(bins, int | np.integer) and 2 <= bins <= 10_000_000):
        raise DvaoError(f"bins must be an integer in [2, 10^7], got {bins!r}")
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise DvaoError(f"histogram range must be two finite numbers lo < hi, got ({lo}, {hi})")
    x = np.asarray(intensity)
    if not np.issubdtype(x.dtype, np.number):
        raise DvaoError(f"intensities must be numbers, got dtype {x.dtype}")
    x = x.ravel()
    counts, edges = np.histogram(x, bins=int(bins), range=(float(lo), float(hi)))
    # np.histogram counts both edges; the authors' selection is strict: (lo, hi).
    counts[0] -= np.count_nonzero(x == lo)
    counts[-1] -= np.count_nonzero(x == hi)
    if counts.sum() == 0:
        return []
    counts = counts.astype(np.float64)
    sigma = _auto_sigma(counts) if smooth is None else float(smooth)
    if not (np.isfinite(sigma) and sigma >= 0):
        raise DvaoError(f"smooth must be a non-negative number of bins, got {smooth!r}")
    if sigma > 0:
        from scipy.ndimage import gaussian_filter1d

        counts = gaussian_filter1d(counts, sigma, mode="constant", truncate=4.0)
    found = [p for p in persistent_peaks(counts) if p[1] > 0]  # empty stretches are no peaks
    if max_peaks is not None:
        found = found[: max(int(max_peaks), 0)]
    top = found[0][2] if found and found[0][2] > 0 else 1.0
    centres = 0.5 * (edges[:-1] + edges[1:])
    return [
        {
            "position": float(centres[b]),
            "height": height,
            "persistence": pers,
            "relative_persistence": pers / top,
            "bin": int(b),
        }
        for b, height, pers in found
    ]


def _auto_sigma(counts: np.ndarray) -> float:
    """σ for quantised data: the median gap between occupied bins when the comb is sparse."""
    occupied = np.flatnonzero(counts > 0)
    if len(occupied) < 2:
        return 0.0
    span = occupied[-1] - occupied[0] + 1
    if (span - len(occupied)) <= span / 2:
        return 0.0
    # Capped at bins/50 so that a few isolated values are not blurred into one another.
    return float(min(np.median(np.diff(occupied)), len(counts) / 50))
