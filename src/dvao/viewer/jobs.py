"""AO recomputation for the viewer: one worker, newest edit wins, stale work is cancelled.

Each TF edit submits a *job*: a short list of *stages* (e.g. ``["dvao", "mc"]``: the network's fast
answer first, then the ground truth that replaces it). There is one slot, not a queue: a new job
cancels the running one (its ``cancel()`` callable starts returning True, and the AO functions raise
at their next check) and replaces a job that has not started yet, so edits never queue up.

Every stage reports :class:`AOEvent`-shaped dicts (``protocol.schema.json``: ``$defs/AOEvent``) with
increasing ``seq``; clients long-poll :meth:`AOJobs.events`. Results are kept for the newest few
events so that the client can fetch the AO volume belonging to a ``done`` event.

*Progress.* While a stage runs, ``progress`` events (at most one per :data:`PROGRESS_EVERY`
seconds) carry the seconds so far, ``estimate`` (the seconds the last finished run of that method
took, None before one) and ``fraction`` (the part of the work done, None while unknown). The
compute function gets a ``progress(done, total)`` callable, which it hands to the front door
(``dvao.infer.ambient_occlusion(..., progress=...)``): the AO kernels call it after each chunk
of work (``dvao.ao._slabs``), so ``fraction = done / total`` from the first run on, kept below 1
until the stage is done. (A learned method reports its Monte Carlo hint's progress, then its
network's, stage by stage.)
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from dvao.errors import DvaoError
from dvao.tf.transfer_function import TransferFunction
from dvao.viewer.protocol import REFINABLE_MODES

Compute = Callable[
    [str, TransferFunction, Callable[[], bool], Callable[[int, int], None]],
    np.ndarray | tuple[np.ndarray, dict[str, Any]],
]
"""``compute(method, tf, cancel, progress) -> AO array [z, y, x]`` (or ``(AO, info)``: ``info``
joins the stage's ``done`` event, its ``note`` the event's message); raises when ``cancel()``
turns True; calls ``progress(done, total)`` as its work advances (it may never call it)."""

KEEP_EVENTS = 256
KEEP_RESULTS = 4
PROGRESS_EVERY = 0.25
"""Least seconds between two ``progress`` events of a stage."""

# Job ids and event numbers are unique in the process, not per volume: a browser that long-polls
# with the last seq it saw keeps working after another volume was opened (a new AOJobs).
_counter_lock = threading.Lock()
_counters = {"job": 0, "seq": 0}


def _next(name: str) -> int:
    with _counter_lock:
        _counters[name] += 1
        return _counters[name]


def _current(name: str) -> int:
    with _counter_lock:
        return _counters[name]


class Unavailable(DvaoError):
    """A stage's method cannot run here (e.g. no DVAO model installed); the job goes on."""


PREVIEW = "/preview"
"""Suffix of a stage that runs on the session's coarse preview grid (the mode's first answer)."""


def stages_for(method: str, refine: bool, preview: bool = False) -> list[str]:
    """The stages of a job: ``none`` → nothing; ``auto``/``dvao``/``lao`` → themselves, then ``mc``
    if ``refine``. With ``preview`` (the AO grid is finer than the preview grid) the mode first
    runs on the preview grid (``MODE/preview``), then on the AO grid, each replacing the last."""
    if method == "none":
        return []
    stages = [method, "mc"] if method in REFINABLE_MODES and refine else [method]
    return [method + PREVIEW, *stages] if preview else stages


def stage_mode(stage: str) -> tuple[str, bool]:
    """``(mode, on the preview grid)`` of a stage name."""
    return (stage[: -len(PREVIEW)], True) if stage.endswith(PREVIEW) else (stage, False)


class AOJobs:
    """State of the viewer's AO computation: the newest job, its worker thread, events and results."""

    def __init__(self, compute: Compute, *, reduced: bool = False, preview: bool = False) -> None:
        self._compute = compute
        self._reduced = reduced
        self._preview = preview
        self._cond = threading.Condition()
        self._job = _current("job")  # id of the newest job; older jobs are stale
        self._pending: tuple[int, TransferFunction, list[str]] | None = None
        self._events: list[dict[str, Any]] = []
        self._results: dict[int, np.ndarray] = {}
        self._seq = _current("seq")  # the newest event's number
        self._closed = False
        self._took: dict[str, float] = {}  # method -> seconds of its last finished run
        self._thread = threading.Thread(target=self._work, name="dvao-ao-jobs", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ public
    def submit(self, tf: TransferFunction, method: str, refine: bool = True) -> int:
        """Start a job for ``tf``; every older job is cancelled. Returns the job id."""
        with self._cond:
            if self._closed:
                raise DvaoError("the AO worker has stopped")
            if self._pending is not None:  # replaced before it started
                self._emit(
                    self._pending[0],
                    (self._pending[2] or ["none"])[0],
                    "cancelled",
                    message="superseded by a newer edit",
                    final=True,
                )
            self._job = _next("job")
            self._pending = (self._job, tf, stages_for(method, refine, self._preview))
            if method == "none":
                self._pending = None
                self._emit(self._job, "none", "done", message="AO off", final=True)
            self._cond.notify_all()
            return self._job

    def events(self, after: int = 0, timeout: float = 0.0) -> tuple[list[dict[str, Any]], int]:
        """Events with ``seq > after``, waiting up to ``timeout`` s for one. Returns (events, last seq)."""
        deadline = time.monotonic() + max(0.0, timeout)
        with self._cond:
            while self._seq <= after and not self._closed:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._cond.wait(left)
            return [e for e in self._events if e["seq"] > after], self._seq

    def result(self, seq: int) -> np.ndarray | None:
        """The AO volume of ``done`` event ``seq`` (None when unknown or already dropped)."""
        with self._cond:
            return self._results.get(seq)

    def wait_idle(self, timeout: float = 10.0) -> bool:
        """Block until no job is running or pending (for tests and benchmarks)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._pending is not None or self._busy:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return True

    def close(self) -> None:
        """Cancel running work and stop the worker."""
        with self._cond:
            self._closed = True
            self._job = _next("job")
            self._cond.notify_all()
        self._thread.join(timeout=30)

    # ----------------------------------------------------------------- worker
    _busy = False

    def _emit_superseded(self, job: int, method: str, seconds: float) -> None:
        """The final event of a job that a newer edit cancelled (caller holds the lock)."""
        self._emit(
            job,
            method,
            "cancelled",
            seconds=seconds,
            message="superseded by a newer edit",
            final=True,
        )

    def _emit(
        self,
        job: int,
        method: str,
        state: str,
        *,
        seconds: float | None = None,
        grid: Sequence[int] | None = None,
        message: str = "",
        final: bool = False,
        result: np.ndarray | None = None,
        extra: dict[str, Any] | None = None,
    ) -> None:
        """Record one event (caller holds the lock); ``method`` is the stage (``MODE/preview`` is
        reported as ``MODE`` with ``preview`` true)."""
        mode, preview = stage_mode(method)
        self._seq = _next("seq")
        self._events.append(
            {
                **(extra or {}),
                "seq": self._seq,
                "job": job,
                "method": mode,
                "preview": preview,
                "state": state,
                "seconds": None if seconds is None else round(float(seconds), 4),
                "grid": None if grid is None else [int(n) for n in grid],
                "reduced": self._reduced or preview,
                "message": message,
                "final": final,
            }
        )
        del self._events[:-KEEP_EVENTS]
        if result is not None:
            self._results[self._seq] = result
            for old in sorted(self._results)[:-KEEP_RESULTS]:
                del self._results[old]
        self._cond.notify_all()

    def _work(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                job, tf, stages = self._pending
                self._pending = None
                self._busy = True
            try:
                self._run_job(job, tf, stages)
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()

    def _progress(
        self, job: int, method: str, start: float
    ) -> tuple[Callable[[], bool], Callable[[int, int], None]]:
        """The ``cancel()`` and ``progress(done, total)`` callables of one stage; both emit
        ``progress`` events, at most one per :data:`PROGRESS_EVERY` (module docstring)."""
        last_emit = [start]
        fraction: list[float | None] = [None]
        estimate = self._took.get(method)
        mode = stage_mode(method)[0]

        def tick() -> None:
            now = time.perf_counter()
            if now - last_emit[0] < PROGRESS_EVERY:
                return
            last_emit[0] = now
            with self._cond:
                if self._job == job:
                    self._emit(
                        job,
                        method,
                        "progress",
                        seconds=now - start,
                        message=f"{mode} AO: {now - start:.1f} s",
                        extra={"fraction": fraction[0], "estimate": estimate},
                    )

        def cancel() -> bool:
            if self._job != job:
                return True
            tick()
            return False

        def progress(done: int, total: int) -> None:
            if total > 0:
                fraction[0] = round(min(0.99, max(0.0, done / total)), 3)
            tick()

        return cancel, progress

    def _run_job(self, job: int, tf: TransferFunction, stages: list[str]) -> None:
        def stale() -> bool:
            return self._job != job

        for i, method in enumerate(stages):
            mode, preview = stage_mode(method)
            last = i == len(stages) - 1
            with self._cond:
                if stale():
                    self._emit(
                        job, method, "cancelled", message="superseded by a newer edit", final=True
                    )
                    return
                self._emit(job, method, "running", extra={"estimate": self._took.get(method)})
            start = time.perf_counter()
            cancel, progress = self._progress(job, method, start)
            try:
                out = self._compute(method, tf, cancel, progress)
                out, info = out if isinstance(out, tuple) else (out, {})
                ao = np.asarray(out, dtype=np.float32)
            except Exception as exc:
                seconds = time.perf_counter() - start
                with self._cond:
                    if stale():  # whatever it raised, it raised because a newer edit came
                        self._emit_superseded(job, method, seconds)
                        return
                    if isinstance(exc, Unavailable):
                        self._emit(job, method, "unavailable", message=str(exc), final=last)
                        continue
                    kind = (
                        ""
                        if isinstance(exc, DvaoError)
                        else f"internal error {type(exc).__name__}: "
                    )
                    self._emit(
                        job, method, "error", seconds=seconds, message=f"{kind}{exc}", final=True
                    )
                    return
            seconds = time.perf_counter() - start
            with self._cond:
                if stale():
                    self._emit_superseded(job, method, seconds)
                    return
                self._took[method] = seconds
                self._emit(
                    job,
                    method,
                    "done",
                    seconds=seconds,
                    grid=ao.shape,
                    message=f"{mode} AO in {seconds:.2f} s"
                    + (" (preview grid)" if preview else "")
                    + info.get("note", ""),
                    final=last,
                    result=ao,
                    extra={k: v for k, v in info.items() if k != "note"},
                )
