"""Named transfer-function presets.

CT presets are written in Hounsfield units (HU) and carry ``data_range = (-1024, 3071)``: the
authors' normalisation (stored value = HU + 1024, divided by 4095; ``dvao.volume.normalize``
with ``window=(-1024, 3071)``). A consumer re-expresses them on a volume's own normalisation
with :meth:`TransferFunction.to_normalized`, so they stay correct for HU volumes normalised with
any window. The others are in normalised intensity (no ``data_range``), for 8-bit or
arbitrarily scaled data (MR, micro-CT), and apply to whatever range the volume was normalised
with.

======================  ======  ===================================================
name                    space   what it shows
======================  ======  ===================================================
``ct-bone``             HU      bone (ramp from 150 HU to dense bone at 1200 HU)
``ct-soft-tissue``      HU      fat, muscle and organs (−150 … 250 HU), faint bone
``ct-lung``             HU      lung parenchyma (−900 … −500 HU), no air, no body
``ct-vessels``          HU      contrast-filled vessels (150 … 500 HU)
``mr-default``          norm.   a soft ramp over the upper three quarters
``micro-ct``            norm.   a steep ramp for dense material in micro-CT
``ramp``                norm.   opacity = intensity
======================  ======  ===================================================
"""

from __future__ import annotations

from collections.abc import Callable

from dvao.errors import DvaoError
from dvao.tf.transfer_function import TransferFunction

HU_RANGE = (-1024.0, 3071.0)


def _hu(
    name: str, opacity: list[tuple[float, float]], color: list[tuple[float, ...]]
) -> TransferFunction:
    lo, hi = HU_RANGE

    def norm(x: float) -> float:
        return (x - lo) / (hi - lo)

    return TransferFunction(
        [(norm(x), o) for x, o in opacity],
        [(norm(x), *rgb) for x, *rgb in color],
        data_range=HU_RANGE,
        name=name,
        meta={"preset": name, "space": "HU"},
    )


def _norm(
    name: str, opacity: list[tuple[float, float]], color: list[tuple[float, ...]]
) -> TransferFunction:
    return TransferFunction(opacity, color, name=name, meta={"preset": name, "space": "normalized"})


BONE_COLORS = [(150.0, 0.75, 0.45, 0.30), (400.0, 0.95, 0.85, 0.70), (1200.0, 1.0, 1.0, 0.95)]

PRESETS: dict[str, Callable[[], TransferFunction]] = {
    "ct-bone": lambda: _hu(
        "ct-bone",
        [(-1024, 0.0), (150, 0.0), (400, 0.35), (1200, 0.85), (3071, 0.9)],
        BONE_COLORS,
    ),
    "ct-soft-tissue": lambda: _hu(
        "ct-soft-tissue",
        [(-1024, 0.0), (-150, 0.0), (-60, 0.05), (40, 0.15), (250, 0.25), (400, 0.6), (3071, 0.6)],
        [
            (-150, 0.85, 0.65, 0.45),
            (40, 0.80, 0.35, 0.30),
            (250, 0.90, 0.55, 0.45),
            (400, 1.0, 1.0, 0.95),
        ],
    ),
    "ct-lung": lambda: _hu(
        "ct-lung",
        [(-1024, 0.0), (-900, 0.0), (-800, 0.08), (-600, 0.12), (-500, 0.0)],
        [(-900, 0.90, 0.60, 0.60), (-500, 1.0, 0.85, 0.80)],
    ),
    "ct-vessels": lambda: _hu(
        "ct-vessels",
        [(-1024, 0.0), (120, 0.0), (200, 0.5), (500, 0.7), (700, 0.0)],
        [(120, 0.80, 0.10, 0.10), (500, 1.0, 0.60, 0.50)],
    ),
    "mr-default": lambda: _norm(
        "mr-default",
        [(0.0, 0.0), (0.25, 0.0), (0.6, 0.3), (1.0, 0.6)],
        [(0.25, 0.55, 0.45, 0.40), (0.6, 0.90, 0.80, 0.70), (1.0, 1.0, 1.0, 1.0)],
    ),
    "micro-ct": lambda: _norm(
        "micro-ct",
        [(0.0, 0.0), (0.35, 0.0), (0.5, 0.7), (1.0, 0.9)],
        [(0.35, 0.85, 0.75, 0.60), (1.0, 1.0, 1.0, 1.0)],
    ),
    "ramp": lambda: _norm("ramp", [(0.0, 0.0), (1.0, 1.0)], []),
}
"""Preset name → a function that builds a fresh :class:`TransferFunction`."""


def preset(name: str) -> TransferFunction:
    """A fresh copy of the named preset (see :data:`PRESETS`)."""
    try:
        return PRESETS[name]()
    except KeyError:
        raise DvaoError(
            f"unknown transfer-function preset {name!r}; known: {', '.join(PRESETS)}"
        ) from None
