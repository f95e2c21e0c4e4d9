"""Running item builds: one task in a worker (with a one-volume cache per process), or a list of
tasks in this process or a pool of spawned processes. The Dask path is :mod:`dvao.data.distributed`."""

from __future__ import annotations

import os
from collections.abc import Iterator
from typing import Any

from dvao.data.build_item import Result, Task, build_item
from dvao.errors import DvaoError

_CACHE: dict[str, Any] = {}


def set_worker_threads(threads: int) -> None:
    """Limit numba and torch threads in a worker process (call before heavy work starts)."""
    import sys

    threads = max(1, int(threads))
    if "numba" not in sys.modules:
        # Sizes the pool when numba starts. Once numba is imported the variable must stay as it
        # is: numba re-reads it before each compilation and refuses a change after its threads
        # have started; set_num_threads below does the limiting then.
        os.environ["NUMBA_NUM_THREADS"] = str(threads)
    os.environ["OMP_NUM_THREADS"] = str(threads)
    try:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    except (ImportError, ValueError):
        pass
    import torch

    torch.set_num_threads(threads)


def die_with_parent(parent: int) -> None:
    """End this worker when process ``parent`` ends, even by SIGKILL (Linux ``PR_SET_PDEATHSIG``;
    elsewhere nothing): a killed build must not leave its pool running."""
    import ctypes
    import signal
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)


def _init_worker(threads: int, parent: int) -> None:
    die_with_parent(parent)
    set_worker_threads(threads)


def run_task(task: Task) -> Result:
    """Load (with a one-volume cache per process) and build one item; errors become a skip reason."""
    from dvao.volume.io import load_volume

    key = f"{task.source.path}|{task.source.window}"
    try:
        if _CACHE.get("key") != key:
            _CACHE.clear()
            window = tuple(task.source.window) if task.source.window is not None else None
            _CACHE["volume"] = load_volume(task.source.path, window=window)
            _CACHE["key"] = key
    except (DvaoError, OSError) as exc:
        _CACHE.clear()
        return Result(task.name, error=f"{task.source.path}: {exc}")
    return build_item(_CACHE["volume"], task.source, task.k, task.config)


def run_local(tasks: list[Task], workers: int) -> Iterator[Result]:
    """Run tasks in this process (workers == 1) or in a pool of spawned processes."""
    if workers == 1:
        for task in tasks:
            yield run_task(task)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    threads = max(1, (os.cpu_count() or 1) // workers)
    # spawn: forking a process that already runs numba/OpenMP threads can deadlock.
    with ProcessPoolExecutor(
        max_workers=workers,
        mp_context=mp.get_context("spawn"),
        initializer=_init_worker,
        initargs=(threads, os.getpid()),
    ) as pool:
        # Chunks by volume keep the one-volume cache warm in each worker.
        futures = [pool.submit(_run_chunk, chunk) for chunk in _chunks_by_volume(tasks)]
        for fut in as_completed(futures):
            yield from fut.result()


def _chunks_by_volume(tasks: list[Task], per_chunk: int = 2) -> list[list[Task]]:
    chunks: list[list[Task]] = []
    for task in tasks:
        if chunks and chunks[-1][0].source == task.source and len(chunks[-1]) < per_chunk:
            chunks[-1].append(task)
        else:
            chunks.append([task])
    return chunks


def _run_chunk(tasks: list[Task]) -> list[Result]:
    return [run_task(t) for t in tasks]
