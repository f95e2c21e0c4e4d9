"""The one timing harness: warm-up runs, timed repeats, median / min / max.

Every benchmark (:mod:`dvao.bench._method`, which adds the machine record and JSON out) and every
in-library timing (:func:`dvao.nn.measure.time_call`, ``dvao model summary``) runs through
:func:`measure`. Rules: the warm-up runs are not counted (they pay JIT compilation and cache
warm-up); the timed region ends with ``sync()`` so that asynchronous devices are measured fully.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any


@dataclass(frozen=True)
class Timing:
    """Wall-clock seconds of repeated runs."""

    median: float
    min: float
    max: float
    repeats: int
    times: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def measure(
    fn: Callable[[], Any],
    *,
    repeats: int = 5,
    warmup: int = 1,
    sync: Callable[[], Any] | None = None,
    around_first: Callable[[Callable[[], None]], Any] | None = None,
) -> tuple[Timing, Any]:
    """Run ``fn`` ``warmup`` times untimed, then ``repeats`` times timed (``sync`` inside each).

    ``around_first(call)``, if given, runs the first timed call (e.g. under a peak-memory probe);
    what it returns comes back as the second value (None otherwise).
    """
    if repeats < 1:
        raise ValueError("repeats must be at least 1")
    for _ in range(warmup):
        fn()
        if sync is not None:
            sync()
    times: list[float] = []

    def timed() -> None:
        start = time.perf_counter()
        fn()
        if sync is not None:
            sync()
        times.append(time.perf_counter() - start)

    extra = around_first(timed) if around_first is not None else timed()
    for _ in range(repeats - 1):
        timed()
    timing = Timing(statistics.median(times), min(times), max(times), repeats, tuple(times))
    return timing, extra
