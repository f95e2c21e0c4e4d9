"""Making a DVAO network fast for inference: evaluation mode, device, memory layout.

Measured on this project's CPU (see BENCHMARKS.md, "Network"): with bf16 autocast the
channels-last 3D layout (``NDHWC``) lets oneDNN use the AMX/AVX-512-BF16 convolution kernels
and is several times faster than ``NCDHW``; in float32 the plain ``NCDHW`` layout is faster.
So the layout follows the precision. On CUDA, half precision also prefers channels-last.

On CPU, :func:`prepare_model` also tells glibc's allocator to keep freed memory for reuse
(:func:`keep_freed_memory`): a 128³ forward pass allocates and frees tens of 64 MiB activations,
and by default each comes fresh from the kernel through ``mmap`` and is paid for again in page
faults on first touch (measured: about a fifth of the bf16 forward time at 128³). The price is
that the process keeps its peak memory after the pass instead of returning it.
"""

from __future__ import annotations

import contextlib
import ctypes

import torch

from dvao.nn.unet import DVAONet

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3


def keep_freed_memory() -> bool:
    """Make glibc malloc serve large blocks from its heap and not trim it; False if unavailable."""
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL("libc.so.6")
        ok = libc.mallopt(_M_MMAP_THRESHOLD, 1 << 30) == 1
        return bool(libc.mallopt(_M_TRIM_THRESHOLD, 1 << 31) == 1 and ok)
    return False


def release_freed_memory() -> None:
    """Give the memory that freed blocks hold back to the system (glibc ``malloc_trim``).

    :func:`keep_freed_memory` keeps it for the next forward pass of the same size; work in parts
    of other sizes (slabs, then bricks) would otherwise keep every part's blocks in the heaps of
    every thread that freed them (numba's, zarr's, Dask's), and the process's peak would grow with
    the number of parts rather than stay one part's."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6").malloc_trim(0)


def use_channels_last(dtype: str, device: str | torch.device = "cpu", kind: str = "paper") -> bool:
    """Whether the channels-last 3D layout is the faster one for this precision, device and model
    kind (``paper`` or ``denoiser``): bf16 and fp16 everywhere; float32 for the AO denoiser on the
    CPU (its full-resolution convolutions run 2–4× faster so, the network about 1.5× and a
    training step about 2×: ``python -m dvao.bench.denoiser --precision float32``,
    BENCHMARKS.md "Network")."""
    if dtype in ("bf16", "fp16"):
        return True
    return kind == "denoiser" and torch.device(device).type == "cpu"


def prepare_model(
    model: DVAONet, device: str | torch.device = "cpu", dtype: str = "float32"
) -> DVAONet:
    """The model in eval mode on ``device``, in the faster memory layout for ``dtype``.

    The weights stay float32 (mixed precision casts them per layer, as in training).
    """
    if torch.device(device).type == "cpu":
        keep_freed_memory()
    model = model.eval().to(device)
    if use_channels_last(dtype):
        model = model.to(memory_format=torch.channels_last_3d)
    return model


def prepare_inputs(
    inputs: dict[str, torch.Tensor], device: str | torch.device = "cpu", dtype: str = "float32"
) -> dict[str, torch.Tensor]:
    """The inputs on ``device``, volumes in the layout :func:`prepare_model` chose."""
    out = {}
    for name, t in inputs.items():
        t = t.to(device)
        if t.ndim == 5 and use_channels_last(dtype):
            t = t.contiguous(memory_format=torch.channels_last_3d)
        out[name] = t
    return out
