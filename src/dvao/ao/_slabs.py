"""Slab iteration shared by the AO backends: progress and cancellation between slabs, and
:class:`Cancelled`, which every AO computation raises when its ``cancel`` callback says stop.

*Progress* is what every AO function's ``progress`` argument takes: ``False`` (nothing), ``True``
(a tqdm bar on stderr, the CLI's) or a callable ``progress(done, total)`` (the viewer's job
runner), called with ``(0, total)`` first and after each chunk of work, ``done`` reaching
``total`` when the kernel's work is done; the units (rows, slices) are the kernel's own.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

Progress = bool | Callable[[int, int], None] | None
"""An AO function's ``progress`` argument (module docstring)."""


class Cancelled(Exception):
    """Raised when a ``cancel`` callback asked an AO computation to stop."""


class ProgressMeter:
    """Reports ``done`` of ``total`` units to a :data:`Progress` (a bar, a callable or nothing)."""

    def __init__(self, progress: Progress, total: int, *, desc: str, unit: str):
        self.total = int(total)
        self.done = 0
        self._call = progress if callable(progress) else None
        self._bar = None
        if progress is True:
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, desc=desc, unit=unit, leave=False)
        if self._call is not None:
            self._call(0, self.total)

    def update(self, n: int) -> None:
        self.done = min(self.total, self.done + int(n))
        if self._bar is not None:
            self._bar.update(n)
        if self._call is not None:
            self._call(self.done, self.total)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def slabs(
    total: int, size: int, *, desc: str, progress: Progress, cancel: Callable[[], bool] | None
) -> Iterator[tuple[int, int]]:
    """Yield ``(k0, k1)`` ranges of at most ``size`` slices; raise ``Cancelled`` when asked to stop."""
    meter = ProgressMeter(progress, total, desc=desc, unit="slice")
    try:
        for k0 in range(0, total, size):
            if cancel is not None and cancel():
                raise Cancelled(f"{desc} cancelled")
            k1 = min(total, k0 + size)
            yield k0, k1
            meter.update(k1 - k0)
    finally:
        meter.close()
