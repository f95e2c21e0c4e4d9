"""The paper's random opacity transfer functions: trapezoids centred on histogram peaks.

Sampling is kept apart from the deterministic TF it produces (TorchIO style):
:func:`sample_trapezoids` draws :class:`Trapezoid` parameters from a seeded generator,
:func:`trapezoids_to_tf` turns them into a :class:`~dvao.tf.TransferFunction`, and
:func:`random_transfer_function` does both for a volume and records everything in ``tf.meta``
so that any TF can be replayed from its seed (or rebuilt from its trapezoids).

Geometry (both variants). A trapezoid around centre ``c`` has six corner points::

      (c − w_inner, h_top) ______ (c + w_inner, h_top)
                          /      \\
    (c − w_outer, h_bottom)      (c + w_outer, h_bottom)
                         |        |
    (c − w_outer − r, 0)            (c + w_outer + r, 0)

``w_inner`` and ``w_outer`` are *half* widths (distances from the centre); the outer edge at
``h_bottom`` falls to 0 over a ramp ``r = 0.01`` (the authors' "0.01 ramps to zero"). The
support ``[c − w_outer − r, c + w_outer + r]`` is what "overlap" and "range" refer to.

Variants (the paper versus the authors' code):

* ``"paper"`` (Sect. 3.1): 1–5 trapezoids; ``h_top ~ U(0.1, 0.9)``, ``h_bottom ~ U(0.1, h_top)``,
  ``w_outer ~ U(0.01, 0.1)``, ``w_inner ~ U(0.01, w_outer)``. Reading the paper's widths as half
  widths makes the full bottom width ``U(0.02, 0.2)``, the same as the authors' code.
* ``"authors-code"``: 1–4 trapezoids (``randint(1, 5)``); full bottom width ``U(0.02, 0.2)``,
  ``h_bottom = U(0, 1)·h_top``, full top width ``U(0, 1)``·bottom width, ``h_top ~ U(0.1, 0.9)``.

Peak choice (both variants, as in the authors' code): the number ``n`` of trapezoids is drawn
first. The peaks are visited most persistent first; for each one a trapezoid is drawn and kept
unless its support starts at or below ``0.01`` (air), reaches ``1.0`` or more, or overlaps a
trapezoid already kept (touching is allowed), until 5 are kept. A random permutation of the
kept ones then picks ``n`` of them (fewer if fewer were kept). The released code rejects
overlapping trapezoids in both of its code paths, so the TF is always a set of disjoint
trapezoids, as the paper says ("nonoverlapping").

Colour: trapezoid ``k`` (left to right) gets colour ``k`` of a fixed 8-colour qualitative palette
(ColorBrewer Set2), constant over its support, so that structures are told apart in renders.

Determinism: ``numpy.random.default_rng(seed)`` and float64 arithmetic only, so one seed gives
the same TF on every machine (with the pinned numpy).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dvao.errors import DvaoError
from dvao.tf.peaks import histogram_peaks
from dvao.tf.transfer_function import TransferFunction

VARIANTS = ("paper", "authors-code")
RAMP = 0.01
"""Width of the ramp from ``h_bottom`` down to 0 outside each trapezoid."""
MAX_KEPT = 5
"""At most this many candidate trapezoids are kept before the random subset is taken."""
PALETTE = (
    (0.400, 0.761, 0.647),
    (0.988, 0.553, 0.384),
    (0.553, 0.627, 0.796),
    (0.906, 0.541, 0.765),
    (0.651, 0.847, 0.329),
    (1.000, 0.851, 0.184),
    (0.898, 0.769, 0.580),
    (0.702, 0.702, 0.702),
)
"""ColorBrewer Set2 (RGB in [0, 1]): the colour of the k-th trapezoid from the left."""


@dataclass(frozen=True)
class Trapezoid:
    """One opacity trapezoid (module docstring for the geometry).

    Attributes:
        center: normalised intensity of the peak it sits on.
        h_top: opacity of the top plateau.
        h_bottom: opacity at the outer edge, before the ramp to 0.
        w_inner: half width of the top plateau.
        w_outer: half width at ``h_bottom`` (``w_inner ≤ w_outer``).
        ramp: width of the fall from ``h_bottom`` to 0 outside ``w_outer``.
    """

    center: float
    h_top: float
    h_bottom: float
    w_inner: float
    w_outer: float
    ramp: float = RAMP

    @property
    def support(self) -> tuple[float, float]:
        """``(start, end)``: where the opacity is non-zero (up to the ramp's ends)."""
        return (self.center - self.w_outer - self.ramp, self.center + self.w_outer + self.ramp)

    def points(self) -> np.ndarray:
        """The six corner points ``(x, opacity)``, shape ``(6, 2)``, sorted by ``x``."""
        c = self.center
        return np.array(
            [
                [c - self.w_outer - self.ramp, 0.0],
                [c - self.w_outer, self.h_bottom],
                [c - self.w_inner, self.h_top],
                [c + self.w_inner, self.h_top],
                [c + self.w_outer, self.h_bottom],
                [c + self.w_outer + self.ramp, 0.0],
            ],
            dtype=np.float64,
        )


def _draw(center: float, rng: np.random.Generator, variant: str) -> Trapezoid:
    if variant == "paper":
        h_top = rng.uniform(0.1, 0.9)
        h_bottom = rng.uniform(0.1, h_top)
        w_outer = rng.uniform(0.01, 0.1)
        w_inner = rng.uniform(0.01, w_outer)
    else:  # authors-code, in the order the released code draws them
        h_top = rng.uniform(0.1, 0.9)
        w_outer = rng.uniform(0.02, 0.2) / 2.0
        h_bottom = rng.uniform(0.0, 1.0) * h_top
        w_inner = rng.uniform(0.0, 1.0) * w_outer
    return Trapezoid(float(center), float(h_top), float(h_bottom), float(w_inner), float(w_outer))


def _peak_positions(peaks: Sequence[Any]) -> list[float]:
    out = []
    for p in peaks:
        pos = p["position"] if isinstance(p, dict) else p
        try:
            pos = float(pos)
        except (TypeError, ValueError):
            raise DvaoError(f"a peak position must be a number, got {pos!r}") from None
        if not np.isfinite(pos):
            raise DvaoError(f"a peak position must be finite, got {pos}")
        out.append(pos)
    return out


def sample_trapezoids(
    peaks: Sequence[Any],
    rng: np.random.Generator | int,
    variant: str = "paper",
    lo: float = 0.01,
    hi: float = 1.0,
) -> list[Trapezoid]:
    """Draw the random trapezoids of one TF (module docstring for the rule).

    Args:
        peaks: histogram peaks, most persistent first: dicts with ``position`` (as from
            :func:`dvao.tf.peaks.histogram_peaks`) or plain positions in normalised intensity.
        rng: a ``numpy.random.Generator`` or an integer seed.
        variant: ``"paper"`` or ``"authors-code"``.
        lo, hi: a trapezoid's support must start above ``lo`` and end below ``hi``.

    Returns:
        1–5 (paper) or 1–4 (authors' code) disjoint trapezoids, sorted by centre.

    Raises:
        DvaoError: unknown variant, or no peak admits a trapezoid inside ``(lo, hi)``.
    """
    if variant not in VARIANTS:
        raise DvaoError(
            f"unknown random TF variant {variant!r}; choose one of {', '.join(VARIANTS)}"
        )
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(_check_seed(rng))
    centers = _peak_positions(peaks)
    n = int(rng.integers(1, 6 if variant == "paper" else 5))
    kept: list[Trapezoid] = []
    for c in centers:
        t = _draw(c, rng, variant)
        start, end = t.support
        if start <= lo or end >= hi:
            continue
        if any(start < k.support[1] and end > k.support[0] for k in kept):
            continue
        kept.append(t)
        if len(kept) >= MAX_KEPT:
            break
    if not kept:
        raise DvaoError(
            f"no histogram peak leaves room for a trapezoid inside ({lo}, {hi}) "
            f"({len(centers)} peak(s) tried); the volume may be constant or binary after "
            "normalisation: use a preset or a hand-made transfer function"
        )
    chosen = [kept[i] for i in rng.permutation(len(kept))[:n]]
    return sorted(chosen, key=lambda t: t.center)


def trapezoids_to_tf(
    trapezoids: Sequence[Trapezoid],
    name: str = "random",
    meta: dict[str, Any] | None = None,
    data_range: tuple[float, float] | None = None,
) -> TransferFunction:
    """The piecewise-linear TF of disjoint trapezoids (their corner points), with colours.

    Raises:
        DvaoError: no trapezoid, overlapping trapezoids, or points outside ``[0, 1]``.
    """
    traps = sorted(trapezoids, key=lambda t: t.center)
    if not traps:
        raise DvaoError("a trapezoid transfer function needs at least one trapezoid")
    for a, b in zip(traps, traps[1:]):
        if a.support[1] > b.support[0]:
            raise DvaoError(f"trapezoids at {a.center:.4g} and {b.center:.4g} overlap")
    for t in traps:
        if not (
            0.0 <= t.h_bottom <= t.h_top <= 1.0 and 0.0 <= t.w_inner <= t.w_outer and t.ramp > 0
        ):
            raise DvaoError(f"malformed trapezoid {t}")
    opacity = np.concatenate([t.points() for t in traps])
    colors = []
    for k, t in enumerate(traps):
        rgb = PALETTE[k % len(PALETTE)]
        start, end = t.support
        colors += [(start, *rgb), (end, *rgb)]
    return TransferFunction(
        opacity,
        np.array(colors, dtype=np.float64),
        data_range=data_range,
        name=name,
        meta=dict(meta or {}),
    )


def random_transfer_function(
    intensity: np.ndarray,
    seed: int,
    variant: str = "paper",
    *,
    peaks: Sequence[Any] | None = None,
    bins: int = 1000,
    data_range: tuple[float, float] | None = None,
) -> TransferFunction:
    """A random opacity TF for a volume, as in the paper's training data (Sect. 3.1).

    Args:
        intensity: normalised intensities in ``[0, 1]`` (any shape).
        seed: non-negative integer; the same seed gives the same TF.
        variant: ``"paper"`` or ``"authors-code"``.
        peaks: histogram peaks to use instead of computing them from ``intensity``.
        bins: histogram bins for the peak search (the authors use 1000 over ``(0.01, 1.0)``).
        data_range: data values that normalised 0 and 1 stand for (kept on the TF for export).

    Returns:
        The TF; ``meta`` holds ``generator``, ``variant``, ``seed``, ``histogram`` settings,
        ``peaks_used`` and ``trapezoids`` (their parameters; see :class:`Trapezoid`).

    Raises:
        DvaoError: no usable histogram peak (e.g. a constant or binary volume).
    """
    seed = _check_seed(seed)
    if peaks is None:
        peaks = histogram_peaks(intensity, bins=bins)
    if len(peaks) == 0:
        raise DvaoError(
            "the volume has no histogram peak strictly inside (0.01, 1.0) (it is constant or "
            "binary after normalisation): use a preset or a hand-made transfer function"
        )
    traps = sample_trapezoids(peaks, np.random.default_rng(seed), variant)
    by_pos = {round(p, 12): d for p, d in zip(_peak_positions(peaks), peaks)}
    used = []
    for t in traps:
        d = by_pos.get(round(t.center, 12))
        entry = {"position": t.center}
        if isinstance(d, dict) and "persistence" in d:
            entry["persistence"] = float(d["persistence"])
        used.append(entry)
    meta = {
        "generator": "dvao.tf.random",
        "variant": variant,
        "seed": seed,
        "histogram": {"bins": int(bins), "lo": 0.01, "hi": 1.0},
        "peaks_used": used,
        "trapezoids": [dataclasses.asdict(t) for t in traps],
    }
    return trapezoids_to_tf(
        traps, name=f"random-{variant}-{seed}", meta=meta, data_range=data_range
    )


def _check_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise DvaoError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)
