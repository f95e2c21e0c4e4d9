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


def backend_for(device: str) -> str:
    """``"numba"``, ``"triton"`` or ``"torch"``: what :func:`march_on_device` would run."""
    if device == "cpu":
        return "numba"
    if device == "torch-cpu":
        return "torch"
    if device == "cuda" or (device.startswith("cuda:") and device[5:].isdigit()):
        from dvao.ao import triton_backend

        if os.environ.get("DVAO_AO_BACKEND", "") != "torch" and triton_backend.available():
            return "triton"
        return "torch"
    raise DvaoError(f"unknown device {device!r}; use cpu, cuda, cuda:N or torch-cpu")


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
) -> np.ndarray:
    """Run the PyTorch or Triton marcher for a non-``"cpu"`` device (see the module docstring)."""
    backend = backend_for(device)
    kw = dict(spread=spread, unit=unit, diagonal=diagonal, progress=progress, cancel=cancel)
    if device.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise DvaoError(
                f"device {device!r} asked for, but PyTorch sees no CUDA GPU; use --device cpu"
            )
    if backend == "triton":
        from dvao.ao.triton_backend import triton_march

        return triton_march(intensity, lut, spacing, settings, device=device, **kw)
    from dvao.ao.torch_backend import torch_march

    return torch_march(intensity, lut, spacing, settings, device=device, **kw)
