"""Measuring a DVAO network on this machine: synthetic inputs, forward time, peak memory.

Used by ``dvao model summary`` and the network benchmark (:mod:`dvao.bench.model`).

Method for time: ``warmup`` untimed calls, then ``repeats`` timed calls (``time.perf_counter``
around each, with ``torch.cuda.synchronize`` inside the timed region on CUDA); median, min, max.

Method for memory (CPU): the growth of the process's resident set during one forward pass. Before
the pass: free what Python and the C allocator hold (``gc.collect``, glibc ``malloc_trim``), reset
the kernel's resident high-water mark (``/proc/self/clear_refs``), read the resident size; after:
read the high-water mark (``VmHWM``). The difference counts every byte the pass touched that was
not resident before — activations, oneDNN scratch and re-laid-out weights, allocator slack — so
it is an upper-side estimate of the activation peak; parameters already resident are not in it.
On CUDA it is ``torch.cuda.max_memory_allocated`` growth (tensors only). ``None`` where neither
is available.
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
from collections.abc import Callable

import torch

from dvao.nn.unet import DVAONet


def synthetic_inputs(
    model: DVAONet, batch: int = 1, seed: int = 0, device: str | torch.device = "cpu"
) -> dict[str, torch.Tensor]:
    """Random inputs of the right shapes for ``model`` (the time does not depend on values)."""
    cfg = model.config
    n = cfg.size
    g = torch.Generator().manual_seed(seed)
    all_inputs = {
        "intensity": torch.rand(batch, 1, n, n, n, generator=g),
        "opacity": torch.rand(batch, 1, n, n, n, generator=g),
        "tf_texture": torch.rand(batch, cfg.tf_texels, generator=g),
        "tf_points": torch.rand(batch, 12, 2, generator=g),
        "tf_points_mask": torch.ones(batch, 12, dtype=torch.bool),
    }
    return {k: all_inputs[k].to(device) for k in model.inputs}


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def time_call(
    fn: Callable[[], object],
    device: str | torch.device = "cpu",
    warmup: int = 1,
    repeats: int = 5,
    *,
    peak: bool = False,
) -> dict[str, float | int]:
    """Wall time of ``fn()`` in ms: ``{"median_ms", "min_ms", "max_ms", "repeats", "warmup"}``,
    through the one harness (:func:`dvao.timing.measure`).

    With ``peak``, the first timed call also measures peak memory (:func:`peak_memory_mib`), added
    as ``"peak_mib"``.
    """
    from dvao.timing import measure

    device = torch.device(device)
    timing, first = measure(
        fn,
        repeats=repeats,
        warmup=warmup,
        sync=lambda: _sync(device),
        around_first=(lambda call: peak_memory_mib(call, device)) if peak else None,
    )
    result = {
        "median_ms": timing.median * 1e3,
        "min_ms": timing.min * 1e3,
        "max_ms": timing.max * 1e3,
        "repeats": repeats,
        "warmup": warmup,
    }
    if peak:
        result["peak_mib"] = first
    return result


def _status_kib(field: str) -> int | None:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def _trim() -> None:
    gc.collect()
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6").malloc_trim(0)


def peak_memory_mib(fn: Callable[[], object], device: str | torch.device = "cpu") -> float | None:
    """Extra memory (MiB) that one call of ``fn()`` needs at its peak (see the module's method)."""
    device = torch.device(device)
    if device.type == "cuda":
        torch.cuda.synchronize(device)
        torch.cuda.reset_peak_memory_stats(device)
        before = torch.cuda.memory_allocated(device)
        fn()
        torch.cuda.synchronize(device)
        return (torch.cuda.max_memory_allocated(device) - before) / 2**20
    _trim()
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        return None
    before = _status_kib("VmRSS")
    fn()
    peak = _status_kib("VmHWM")
    if before is None or peak is None:
        return None
    return max(peak - before, 0) / 1024


def parameter_bytes(model: torch.nn.Module, bytes_per_value: int = 4) -> int:
    """Bytes of the model's parameters and buffers at ``bytes_per_value`` (4 fp32, 2 fp16)."""
    n = sum(p.numel() for p in model.parameters()) + sum(b.numel() for b in model.buffers())
    return n * bytes_per_value
