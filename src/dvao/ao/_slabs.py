"""Slab iteration shared by the device backends: progress bar and cancellation between slabs,
and :class:`Cancelled`, which every AO computation raises when its ``cancel`` callback says stop."""

from __future__ import annotations

from collections.abc import Callable, Iterator


class Cancelled(Exception):
    """Raised when a ``cancel`` callback asked an AO computation to stop."""


def slabs(
    total: int, size: int, *, desc: str, progress: bool, cancel: Callable[[], bool] | None
) -> Iterator[tuple[int, int]]:
    """Yield ``(k0, k1)`` ranges of at most ``size`` slices; raise ``Cancelled`` when asked to stop."""
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc=desc, unit="slice", leave=False)
    try:
        for k0 in range(0, total, size):
            if cancel is not None and cancel():
                raise Cancelled(f"{desc} cancelled")
            k1 = min(total, k0 + size)
            yield k0, k1
            if bar is not None:
                bar.update(k1 - k0)
    finally:
        if bar is not None:
            bar.close()
