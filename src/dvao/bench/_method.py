"""The shared benchmark method: warm-up, repeats, median/min/max, machine record, JSON out.

Usage::

    from dvao.bench._method import machine_info, measure, write_json

    timing = measure(lambda: work(), repeats=5, warmup=1)   # sync=torch.cuda.synchronize on GPU
    write_json("out.json", {"machine": machine_info(), "work": timing.to_dict()})

Rules: the warm-up runs are not counted (they pay JIT compilation and cache warm-up); the timed
region ends with ``sync()`` so asynchronous devices are measured fully; inputs use fixed seeds;
compare implementations as ratios of numbers measured in the same run.
"""

from __future__ import annotations

import json
import os
import platform
from collections.abc import Callable
from pathlib import Path
from typing import Any

from dvao.timing import Timing
from dvao.timing import measure as timing_measure

__all__ = ["Timing", "machine_info", "measure", "write_json"]


def measure(
    fn: Callable[[], Any],
    *,
    repeats: int = 5,
    warmup: int = 1,
    sync: Callable[[], Any] | None = None,
) -> Timing:
    """Run ``fn`` ``warmup`` times untimed, then ``repeats`` times timed (``sync`` inside): the
    one harness of :func:`dvao.timing.measure`."""
    return timing_measure(fn, repeats=repeats, warmup=warmup, sync=sync)[0]


def machine_info() -> dict[str, Any]:
    """CPU model, cores, memory, GPU (if any) and library versions."""
    try:  # the CPU and what decides the learned methods' arithmetic (dvao.nn.precision)
        from dvao.nn.precision import cpu_facts

        facts = cpu_facts()
    except Exception:
        facts = {}
    info: dict[str, Any] = {
        "cpu": facts.get("cpu_model") or platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "cores_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
    }
    for name in ("numpy", "numba", "torch", "scipy", "skimage"):
        try:
            module = __import__(name)
            info[name] = getattr(module, "__version__", "?")
        except ImportError:
            info[name] = None
    try:
        import numba

        info["numba_threads"] = numba.get_num_threads()
        import llvmlite.binding as llvm

        info["llvm_cpu"] = llvm.get_host_cpu_name()
    except Exception:
        pass
    try:
        import torch

        info["torch_threads"] = torch.get_num_threads()
        info["gpu"] = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    except Exception:
        info["gpu"] = None
    if facts:
        info.update({k: facts[k] for k in ("isa_flags", "cpu_capability", "onednn_max_cpu_isa")})
        info["precision_auto_cpu"] = facts["auto_cpu"]
    return info


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically (numpy scalars and arrays allowed)."""
    from dvao.atomic import atomic_write_text
    from dvao.cli._common import json_default

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(obj, indent=2, default=json_default) + "\n")
