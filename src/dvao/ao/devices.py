"""Which ray-marching backend runs for a ``device`` name.

``"cpu"``: the numba kernel (:mod:`dvao.ao.numba_backend`); ``"cuda"`` / ``"cuda:N"``: the fused
Triton kernel (:mod:`dvao.ao.triton_backend`) when Triton is installed, else the PyTorch
whole-slab path; ``"torch-cpu"``: the PyTorch path on the CPU (a cross-check, slow).
``DVAO_AO_BACKEND=torch`` forces the PyTorch path on CUDA too.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

from dvao.ao._slabs import Progress
from dvao.ao.settings import AOSettings
from dvao.errors import DvaoError


def device_kind(device: str) -> str:
    """``"cpu"``, ``"torch-cpu"`` or ``"cuda"`` for a device name (``cuda:N`` is ``"cuda"``).

    The one place that decides which device names exist; any other name is refused in one line.
    """
    if device in ("cpu", "torch-cpu"):
        return device
    if device == "cuda" or (device.startswith("cuda:") and device[5:].isdigit()):
        return "cuda"
    raise DvaoError(f"unknown device {device!r}; use cpu, cuda, cuda:N or torch-cpu")


def training_device(device: str) -> str:
    """``device`` when a training run may name it: ``cpu`` or ``cuda`` (a run's processes take
    their GPU by rank, so a run names no ``cuda:N``; :func:`device_kind` decides the names)."""
    if device in ("cpu", "cuda"):
        return device
    raise DvaoError(f"a training run's device must be 'cpu' or 'cuda', got {device!r}")


def check_device(device: str) -> str:
    """``device`` when it is a device name (:func:`device_kind`) that this machine has: for a CUDA
    name, PyTorch must see a GPU (and, for ``cuda:N``, at least N + 1 of them)."""
    if device_kind(device) == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise DvaoError(
                f"device {device!r} asked for, but PyTorch sees no CUDA GPU; use --device cpu"
            )
        count = torch.cuda.device_count()
        if device != "cuda" and int(device[5:]) >= count:
            raise DvaoError(f"device {device!r} asked for, but PyTorch sees {count} CUDA GPU(s)")
    return device


def backend_for(device: str) -> str:
    """``"numba"``, ``"triton"`` or ``"torch"``: what :func:`march_on_device` would run."""
    kind = device_kind(device)
    if kind == "cpu":
        return "numba"
    if kind == "cuda":
        from dvao.ao import triton_backend

        if os.environ.get("DVAO_AO_BACKEND", "") != "torch" and triton_backend.available():
            return "triton"
    return "torch"


def march_on_device(
    intensity: np.ndarray,
    lut: np.ndarray,
    spacing: tuple[float, float, float],
    settings: AOSettings,
    *,
    spread: bool,
    unit: float | None,
    diagonal: float | None,
    device: str,
    progress: Progress,
    cancel: Callable[[], bool] | None,
    desc: str,
    slices: tuple[int, int] | None = None,
) -> np.ndarray:
    """Run the marcher of ``device`` (see the module docstring): the one dispatch of Monte Carlo
    and LAO. ``desc`` names the progress bar of the CPU kernel. ``slices=(k0, k1)``: the AO of
    those slices only (the CPU kernel marches just them; the device backends march the whole
    and return those slices)."""
    kw = dict(spread=spread, unit=unit, diagonal=diagonal, progress=progress, cancel=cancel)
    if device == "cpu":
        # Imported here: the device checks above are used by commands that never march (numba's
        # import and kernel cache cost ~0.2 s).
        from dvao.ao.numba_backend import march

        return march(intensity, lut, spacing, settings, desc=desc, slices=slices, **kw)
    backend = backend_for(check_device(device))
    if backend == "triton":
        from dvao.ao.triton_backend import triton_march

        out = triton_march(intensity, lut, spacing, settings, device=device, **kw)
    else:
        from dvao.ao.torch_backend import torch_march

        out = torch_march(intensity, lut, spacing, settings, device=device, **kw)
    if slices is None:
        return out
    from dvao.ao.numba_backend import check_slices

    k0, k1 = check_slices(slices, out.shape[0])
    return np.ascontiguousarray(out[k0:k1])
