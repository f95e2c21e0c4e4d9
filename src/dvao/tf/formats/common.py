"""What every transfer-function format shares (:mod:`dvao.tf.formats`): limits, warnings, the
colour map, and the point helpers: validation, VTK's non-linear segments, mapping onto ``[0, 1]``."""

from __future__ import annotations

import math
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dvao.errors import DvaoError
from dvao.tf.transfer_function import TransferFunction

READ_FORMATS = ("dvao", "paraview", "itf", "slicer-vp", "slicer-vp-json", "slicer-xml")


WRITE_FORMATS = ("dvao", "paraview", "itf")


SEGMENT_SAMPLES = 256
"""Samples per non-linear (midpoint/sharpness) segment on import."""


MAX_BYTES = 64 * 1024 * 1024
"""Larger TF files are refused."""


MAX_POINTS = 1 << 18
"""Most points one imported function (opacity or colour) may have once its non-linear segments
are expanded; checked before expanding. Its JSON export stays well under :data:`MAX_BYTES`."""


def warn(message: str) -> None:
    """One warning line on stderr (``dvao: warning: ...``)."""
    print(f"dvao: warning: {' '.join(str(message).split())}", file=sys.stderr)


@dataclass
class ColorMap:
    """Colours alone (a ParaView colour-only preset, or the colours of a TF file).

    ``points`` are rows ``(x, r, g, b)`` with ``x`` in ``[0, 1]``; ``data_range`` says which data
    values ``x = 0`` and ``x = 1`` stand for (absolute presets), else the map stretches over
    whatever range it is applied to. Combine it with an opacity by :func:`apply_colors`.
    """

    points: np.ndarray
    data_range: tuple[float, float] | None = None
    name: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # TransferFunction validates colour rows the same way.
        check = TransferFunction([[0.0, 1.0]], self.points, data_range=self.data_range)
        if len(check.color_points) == 0:
            raise DvaoError("a colour map needs at least one colour point")
        self.points, self.data_range = check.color_points, check.data_range

    def color(self, v: np.ndarray | float) -> np.ndarray:
        """RGB at normalised position ``v`` (shape ``v.shape + (3,)``)."""
        return TransferFunction([[0.0, 1.0]], self.points).color(v)


def apply_colors(tf: TransferFunction, colors: ColorMap) -> TransferFunction:
    """``tf`` with its colours replaced by ``colors``.

    A colour map with a ``data_range`` is placed by data value on a TF that has one too; a
    relative map stretches over the TF's range.
    """
    cp = colors.points
    if colors.data_range is not None:
        if tf.data_range is not None:
            cp = (
                TransferFunction([[0.0, 1.0]], cp, data_range=colors.data_range)
                .to_normalized(*tf.data_range)
                .color_points
            )
        else:
            lo, hi = colors.data_range
            warn(
                f"the colours{f' of {colors.name!r}' if colors.name else ''} are given for data "
                f"values {lo:g} .. {hi:g} but the transfer function has no data range: they are "
                "stretched over its range"
            )
    meta = {**tf.meta, "colors": colors.name} if colors.name else dict(tf.meta)
    return TransferFunction(tf.opacity_points, cp, tf.data_range, tf.name, meta)


def parse_xml(text: str, source: str) -> ET.Element:
    """The root element of an XML document; one with a DOCTYPE or entities is refused."""
    if "<!DOCTYPE" in text or "<!ENTITY" in text:
        raise DvaoError(f"{source}: XML with a DOCTYPE or entities is refused")
    try:
        return ET.fromstring(text)
    except (ET.ParseError, ValueError) as exc:
        raise DvaoError(f"{source}: malformed XML ({exc})") from None


def preset_names(items: list, names: list) -> str:
    shown = [n for n in names if n is not None][:8]
    more = f", … ({len(items)} in all)" if len(items) > len(shown) else ""
    return ", ".join(repr(n) for n in shown) + more


def pick_preset(items: list, names: list, name: str | None, source: str) -> tuple[Any, list[str]]:
    """The item called ``name`` (the first of that name, with a warning if it repeats); without
    a name the first item, with a warning when there are several. Returns the item and the
    warnings to print once it has been read."""
    if not items:
        raise DvaoError(f"{source}: empty preset list")
    if name is None:
        notes = []
        if len(items) > 1:
            first = f" {names[0]!r}" if names[0] is not None else ""
            notes.append(
                f"{source} holds {len(items)} presets; using the first{first} "
                f"(pick one with {source}:NAME)"
            )
        return items[0], notes
    hits = [i for i, n in enumerate(names) if n == name]
    if not hits:
        raise DvaoError(
            f"{source}: no preset named {name!r}; it holds {preset_names(items, names)}"
        )
    notes = []
    if len(hits) > 1:
        notes.append(f"{source}: {len(hits)} presets are named {name!r}; using the first")
    return items[hits[0]], notes


def numbers(value: Any, what: str) -> np.ndarray:
    if not isinstance(value, list):
        raise DvaoError(f"{what} must be a list of numbers, got {type(value).__name__}")
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        raise DvaoError(f"{what} must hold only numbers")
    try:
        arr = np.array(value, dtype=np.float64)
    except (OverflowError, ValueError):
        raise DvaoError(f"{what} holds a number too large for float64") from None
    if not np.all(np.isfinite(arr)):
        raise DvaoError(f"{what} holds NaN or infinite numbers")
    return arr


def parse_range(value: Any, source: str) -> tuple[float, float]:
    arr = numbers(value, f"{source}: 'range'")
    if len(arr) != 2 or not arr[1] > arr[0]:
        raise DvaoError(f"{source}: 'range' must be [low, high] with low < high")
    lo, hi = float(arr[0]), float(arr[1])
    if not math.isfinite(hi - lo):
        raise DvaoError(f"{source}: 'range' [{lo:g}, {hi:g}] is too wide for float64 arithmetic")
    return lo, hi


def own_range(source: str, *xs: np.ndarray) -> tuple[float, float]:
    """Min and max over ``xs`` (``(0, 1)`` when empty); a span that overflows is refused."""
    if not any(len(x) for x in xs):
        return 0.0, 1.0
    allx = np.concatenate([x for x in xs if len(x)])
    lo, hi = float(allx.min()), float(allx.max())
    if not math.isfinite(hi - lo):
        raise DvaoError(
            f"{source}: positions run from {lo:g} to {hi:g}, a span too wide for float64 "
            "arithmetic; refused"
        )
    return lo, hi


def vtk_weight(t: np.ndarray, midpoint: float, sharpness: float) -> np.ndarray:
    """Fraction of the way from y1 to y2 at relative position ``t`` in a VTK segment."""
    m = min(max(midpoint, 1e-5), 1 - 1e-5)
    s = np.where(t < m, 0.5 * t / m, 0.5 + 0.5 * (t - m) / (1.0 - m))
    p = 1.0 + 10.0 * sharpness
    s = np.where(s < 0.5, 0.5 * (2 * s) ** p, np.where(s > 0.5, 1.0 - 0.5 * (2 * (1 - s)) ** p, s))
    ss, sss = s * s, s * s * s
    h2, h3, h4 = -2 * sss + 3 * ss, sss - 2 * ss + s, sss - ss
    return np.clip(h2 + (1.0 - sharpness) * (h3 + h4), 0.0, 1.0)


def piecewise(x, vals, mid, sharp, source: str, what: str) -> np.ndarray:
    """Validated ``(n, 1 + c)`` points, non-linear VTK segments expanded into linear pieces.

    The expanded size is computed first and refused beyond :data:`MAX_POINTS`.
    """
    n = len(x)
    if n > MAX_POINTS:
        raise DvaoError(f"{source}: {n} {what} points, over the limit of {MAX_POINTS}")
    if np.any(np.diff(x) < 0):
        raise DvaoError(f"{source}: {what} point positions are not sorted in increasing order")
    if np.any(x[2:] == x[:-2]):
        raise DvaoError(f"{source}: {what} points repeat one position more than twice")
    if n and (vals.min() < 0 or vals.max() > 1):
        raise DvaoError(
            f"{source}: {what} values must lie in [0, 1], got {vals.min():.6g} … {vals.max():.6g}"
        )
    if mid is not None and (mid.min() < 0 or mid.max() > 1 or sharp.min() < 0 or sharp.max() > 1):
        raise DvaoError(f"{source}: {what} midpoint and sharpness must lie in [0, 1]")
    if n > 1:
        own_range(source, x)  # refuses a span that overflows (e.g. x = ±1e308)
    base = np.column_stack([x, vals])
    if mid is None or n < 2:
        return base
    m, s = mid[:-1], sharp[:-1]
    nonlinear = (
        (np.diff(x) > 0) & ~((m == 0.5) & (s == 0.0)) & np.any(vals[1:] != vals[:-1], axis=1)
    )
    kink = nonlinear & (s < 0.01)  # linear with a kink at the midpoint: one exact point
    curve = nonlinear & ~kink  # sampled at SEGMENT_SAMPLES - 1 inner points
    total = n + int(kink.sum()) + int(curve.sum()) * (SEGMENT_SAMPLES - 1)
    if total > MAX_POINTS:
        raise DvaoError(
            f"{source}: the {what} function's {int(nonlinear.sum())} non-linear (midpoint/"
            f"sharpness) segments would expand to {total} points, over the limit of "
            f"{MAX_POINTS}; use fewer non-linear segments"
        )
    if not nonlinear.any():
        return base
    rows, seg, order = [base], [np.arange(n)], [np.zeros(n, dtype=np.int64)]
    ki = np.flatnonzero(kink)
    if len(ki):
        t = np.clip(m[ki], 1e-5, 1 - 1e-5)
        rows.append(
            np.column_stack(
                [x[ki] + t * (x[ki + 1] - x[ki]), vals[ki] + 0.5 * (vals[ki + 1] - vals[ki])]
            )
        )
        seg.append(ki)
        order.append(np.ones(len(ki), dtype=np.int64))
    ci = np.flatnonzero(curve)
    if len(ci):
        t = np.linspace(0.0, 1.0, SEGMENT_SAMPLES + 1)[1:-1]
        w = np.stack([vtk_weight(t, float(m[i]), float(s[i])) for i in ci])
        xs = x[ci, None] + t[None, :] * (x[ci + 1] - x[ci])[:, None]
        ys = vals[ci, None, :] + w[:, :, None] * (vals[ci + 1] - vals[ci])[:, None, :]
        rows.append(np.column_stack([xs.ravel(), ys.reshape(-1, vals.shape[1])]))
        seg.append(np.repeat(ci, len(t)))
        order.append(np.tile(np.arange(1, len(t) + 1), len(ci)))
    allrows = np.concatenate(rows)
    return allrows[np.lexsort((np.concatenate(order), np.concatenate(seg)))]


def limits_at(points: np.ndarray, x: float) -> tuple[np.ndarray, np.ndarray]:
    """Values just left and just right of ``x`` (they differ at a step)."""
    px = points[:, 0]
    first = int(np.searchsorted(px, x, "left"))
    last = int(np.searchsorted(px, x, "right")) - 1
    if first <= last:  # x is a point position
        return points[first, 1:], points[last, 1:]
    if first == 0:
        return points[0, 1:], points[0, 1:]
    if first >= len(px):
        return points[-1, 1:], points[-1, 1:]
    x1, x2 = px[first - 1], px[first]
    v = points[first - 1, 1:] + (x - x1) / (x2 - x1) * (points[first, 1:] - points[first - 1, 1:])
    return v, v


def _clip_unit(points: np.ndarray) -> np.ndarray:
    """Cut points to ``0 ≤ x ≤ 1`` keeping the exact values at 0 and 1."""
    if len(points) == 0:
        return points
    px = points[:, 0]
    if px[0] >= 0 and px[-1] <= 1:
        return points
    if px[-1] <= 0:  # the whole TF lies left of 0: its last value holds on [0, 1]
        return np.concatenate([[0.0], points[-1, 1:]])[None]
    if px[0] >= 1:
        return np.concatenate([[0.0], points[0, 1:]])[None]
    keep = np.ones(len(px), dtype=bool)
    rows = []
    if px[0] < 0:
        keep &= px > 0
        rows.append(np.concatenate([[0.0], limits_at(points, 0.0)[1]]))
    rows += list(points[keep & (px <= 1)] if px[-1] <= 1 else points[keep & (px < 1)])
    if px[-1] > 1:
        rows.append(np.concatenate([[1.0], limits_at(points, 1.0)[0]]))
    return np.array(rows)


def pad_ends(points: np.ndarray) -> np.ndarray:
    """Add points at x = 0 and x = 1 with the end values (no change to the function)."""
    if len(points) == 0:
        return points
    rows = [points]
    if points[0, 0] > 0:
        rows.insert(0, np.concatenate([[0.0], points[0, 1:]])[None])
    if points[-1, 0] < 1:
        rows.append(np.concatenate([[1.0], points[-1, 1:]])[None])
    return np.concatenate(rows)


def check_unit_x(op: np.ndarray, cp: np.ndarray, source: str) -> None:
    for pts, what in ((op, "opacity"), (cp, "colour")):
        if len(pts) and (pts[0, 0] < 0 or pts[-1, 0] > 1):
            raise DvaoError(
                f"{source}: {what} positions must lie in [0, 1] for 'space': 'normalized', got "
                f"{pts[0, 0]:.6g} … {pts[-1, 0]:.6g}"
            )


def _to_unit(points: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Map ``x`` from ``[lo, hi]`` to ``[0, 1]`` and cut there (one position: a constant)."""
    if len(points) == 0:
        return points
    if hi > lo:
        return _clip_unit(np.column_stack([(points[:, 0] - lo) / (hi - lo), points[:, 1:]]))
    return np.concatenate([[0.0], points[-1, 1:]])[None]


def make_tf(op, cp, orange, crange, data_range, name, meta, source) -> TransferFunction:
    """Map opacity ``x`` from ``orange`` and colour ``x`` from ``crange`` onto ``[0, 1]``, cut
    there, build the TF (errors → one line)."""
    op, cp = _to_unit(op, *orange), _to_unit(cp, *crange)
    try:
        return TransferFunction(op, cp, data_range=data_range, name=name, meta=meta)
    except DvaoError as exc:
        raise DvaoError(f"{source}: {exc}") from None
