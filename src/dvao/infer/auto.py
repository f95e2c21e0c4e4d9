"""``--method auto``: the fastest method of the committed quality benchmark that reaches a
quality bar at the nearest benchmarked grid."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dvao.errors import DvaoError
from dvao.infer.methods import parse_method
from dvao.models import resolve_model

FRONT_FILE = Path(__file__).parent.parent / "models" / "front.json"
"""Per grid, each method's mean SSIM-2D and median seconds on the pinned validation set: written
by ``dvao bench quality --front`` (see BENCHMARKS.md, "Quality against time")."""

AUTO_MIN_SSIM = 0.95
"""The bar of ``auto``: MC-64's class of quality. At 0.90 it picked ``mc-32@1`` (SSIM-2D 0.92,
visibly noisy) at grid 128, where the learned method gives 0.97 in 18 % more time."""


AUTO_FALLBACK = "mc-64"
"""What ``auto`` with ``--confidence`` runs instead of a learned AO that its confidence signal
does not trust (:meth:`dvao.infer.denoiser.Denoiser.confidence`): Monte Carlo of the bar's class
of quality, whatever the volume."""

AUTO_TIME_TIE = 1.10
"""Benchmarked times within this factor of the fastest qualifying method count as a tie (the
spread of warm medians between runs); among tied methods ``auto`` takes the best SSIM-2D."""


def choose_method(
    shape: tuple[int, ...], min_ssim: float = AUTO_MIN_SSIM, front: Path = FRONT_FILE
) -> tuple[str, str]:
    """``(method, why)``: the fastest benchmarked method with mean SSIM-2D ≥ ``min_ssim`` at the
    benchmarked grid nearest to ``max(shape)`` (ground truth when none qualifies); methods within
    :data:`AUTO_TIME_TIE` of the fastest are tied, and the best SSIM-2D among them wins."""
    import json

    try:
        doc = json.loads(Path(front).read_text(encoding="utf-8"))
        grids = {int(g): m for g, m in doc["grids"].items()}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DvaoError(
            f"{front}: no usable committed benchmark for --method auto ({exc})"
        ) from None
    longest = int(max(shape))
    grid = min(grids, key=lambda g: (abs(np.log(g / longest)), g))
    ok = [
        (s["seconds"], m) for m, s in grids[grid].items() if s["ssim2d"] >= min_ssim and _usable(m)
    ]
    if not ok:
        return "mc", f"auto: mc (no benchmarked method reaches SSIM-2D {min_ssim} at grid {grid})"
    fastest = min(t for t, _ in ok)
    tied = [m for t, m in ok if t <= fastest * AUTO_TIME_TIE]
    method = max(tied, key=lambda m: (grids[grid][m]["ssim2d"], -grids[grid][m]["seconds"]))
    s = grids[grid][method]
    seconds = s["seconds"]
    return method, (
        f"auto: {method} (fastest, within {AUTO_TIME_TIE - 1:.0%}, with mean SSIM-2D ≥ "
        f"{min_ssim:.2f} at grid {grid} in the committed benchmark: {s['ssim2d']:.3f}, "
        f"{seconds:.2f} s)"
    )


def _usable(method: str) -> bool:
    """A benchmarked method that this installation can run (its model is installed)."""
    try:
        m = parse_method(method)
        if m.family == "dvao":
            resolve_model(m.model or "default")
    except DvaoError:
        return False
    return True
