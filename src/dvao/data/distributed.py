"""The cluster path of dataset building: the same tasks on a Dask distributed cluster.

``run_dask(tasks, address)`` connects to a running scheduler (``tcp://host:8786``), or starts a
``LocalCluster`` of ``workers`` single-threaded processes when ``address`` is None. Workers compute
items and send them back; only this (client) process writes files, so the workers need the volume
paths but no shared output folder, and the atomic-write and resume guarantees of
:mod:`dvao.data.build` hold unchanged.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from dvao.data.build_item import Result, Task
from dvao.data.workers import run_task, set_worker_threads
from dvao.errors import DvaoError

CONNECT_TIMEOUT = 30.0
"""Seconds to wait for a Dask scheduler to answer."""


@contextlib.contextmanager
def dask_client(address: str | None, workers: int = 1, threads_per_worker: int = 1):
    """A ``dask.distributed.Client`` of the scheduler at ``address``, or of a
    :class:`LocalCluster` of ``workers`` processes when None; closed (with its cluster) after."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise DvaoError(
            "the dask engine needs the 'distributed' package (pip install distributed)"
        ) from None
    cluster = None
    try:
        if address is None:
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=threads_per_worker,
                processes=True,
                dashboard_address=None,
            )
            client = Client(cluster)
        else:
            client = Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        if cluster is not None:
            cluster.close()
        raise DvaoError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_dask(
    tasks: list[Task], address: str | None = None, workers: int = 1, threads_per_worker: int = 1
) -> Iterator[Result]:
    """Yield one :class:`Result` per task as the cluster finishes them (in completion order)."""
    with dask_client(address, workers, threads_per_worker) as client:
        from dask.distributed import as_completed

        client.run(set_worker_threads, threads_per_worker)
        # pure=False: every task runs even if two had equal arguments (they never do).
        futures = client.map(run_task, tasks, pure=False)
        for fut in as_completed(futures):
            yield fut.result()
            fut.release()


# --------------------------------------------------------------- learned AO in bricks on Dask
IN_FLIGHT_PER_WORKER = 2
"""Bricks sent ahead per worker: enough to keep each busy, few enough that the client holds only
a few bricks' data at a time."""


def run_bricks_on_dask(
    fn, inputs_of, parts, out, address=None, progress=None, cancel=None, stored=None
):
    """``out[core] = fn(*inputs_of(brick), brick.inner)`` for every brick of ``parts``
    (:mod:`dvao.volume.bricks`), run by the Dask workers of the scheduler at ``address`` (a
    :class:`LocalCluster` of two single-threaded workers when None); ``fn`` returns the brick's
    core. A few bricks per worker are in flight at a time, so this process holds only their
    inputs; ``progress(done, total)`` as each comes back, ``stored(brick)`` once its core is in
    ``out``, ``cancel()`` checked between them.
    """
    from dvao.ao import Cancelled

    with dask_client(address, workers=2) as client:
        from dask.distributed import wait

        ahead = IN_FLIGHT_PER_WORKER * max(1, len(client.scheduler_info()["workers"]))
        todo, running, finished = list(parts), {}, 0
        while todo or running:
            while todo and len(running) < ahead:
                b = todo.pop(0)
                running[client.submit(fn, *inputs_of(b), b.inner, pure=False)] = b
            done, _ = wait(list(running), return_when="FIRST_COMPLETED")
            for fut in done:
                b = running.pop(fut)
                out[b.core_slices] = fut.result()
                fut.release()
                if stored is not None:
                    stored(b)
                finished += 1
                if progress is not None:
                    progress(finished, len(parts))
            if cancel is not None and cancel():
                raise Cancelled("cancelled")
    return out
