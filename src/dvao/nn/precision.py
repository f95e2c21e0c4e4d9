"""The arithmetic of every network in dvao: one vocabulary, one rule for ``auto``, one context.

Names (:data:`PRECISIONS`): ``float32`` (plain float32), ``bf16`` (bf16 autocast; normalisation
layers stay float32), ``fp16`` (fp16 autocast, CUDA only; training adds a gradient scaler) and
``auto``, which :func:`resolve_precision` turns into one of the others for a device:

* **CPU**: ``bf16`` when oneDNN can use AMX — the CPU has AMX tiles
  (``torch.cpu._is_amx_tile_supported()``) and ``ONEDNN_MAX_CPU_ISA`` is unset, ``ALL``,
  ``DEFAULT`` or names an AMX ISA (any value containing ``AMX``); ``float32`` on every other CPU.
* **CUDA**: ``bf16`` where ``torch.cuda.is_bf16_supported()``, else ``float32``.

Why. bf16 on the CPU is fast only with native bf16 matrix units (AMX); there it also trains
bit-reproducibly (a rerun or a resumed run gives the same weights). On AMD EPYC Zen 4 (AVX-512
with AVX512_BF16, no AMX) with torch 2.13.0+cpu, oneDNN's bf16 kernels made two identical training
runs differ in the fourth digit of the weights, and the bf16 forward pass sometimes gave NaN at
step 1–2 with finite weights; ``ONEDNN_MAX_CPU_ISA=AVX2`` made bf16 deterministic again, the
``AVX512_CORE`` and ``AVX512_CORE_BF16`` caps did not. Run-to-run differences with identical
inputs plus NaN from finite weights suggest a oneDNN bf16 kernel that reads uninitialised memory
on those ISAs — a hypothesis, not shown (docs/precision.md). On CPUs without native bf16 (AVX2)
bf16 is emulated and no faster than float32 (BENCHMARKS.md, "Precision per CPU class"). So
``auto`` takes bf16 only where it is known to be both fast and reproducible, and float32
elsewhere; ``bf16`` can still be asked for by name (:func:`reproducibility_warning` says when
that gives up bit-identical reruns).

``off`` is the training configs' former word for float32: :func:`parse_precision` accepts it so
that old run folders still load.

This module imports torch only inside its functions (the CLI's start does not load torch).
"""

from __future__ import annotations

import contextlib
import os

from dvao.errors import DvaoError

PRECISIONS = ("auto", "float32", "bf16", "fp16")
"""Every name a ``--precision`` option or a ``precision`` setting accepts."""

DEFAULT_PRECISION = "auto"
"""The default of every network in dvao (training, inference, benchmarks, viewer)."""

LEGACY = {"off": "float32"}
"""Former words still read from saved configs."""

PRECISION_HELP = (
    "network arithmetic: auto (default; bf16 on a CPU with AMX or a GPU with bf16, float32 "
    "elsewhere), float32, bf16 (autocast) or fp16 (autocast, CUDA only)"
)
"""The help text of every ``--precision`` option."""


def parse_precision(text: str) -> str:
    """The canonical precision name of ``text`` (``off`` reads as ``float32``), or a one-line
    :class:`DvaoError`.

    >>> parse_precision("bf16"), parse_precision("off")
    ('bf16', 'float32')
    """
    name = LEGACY.get(text, text) if isinstance(text, str) else text
    if name not in PRECISIONS:
        raise DvaoError(f"unknown precision {text!r}; use one of {', '.join(PRECISIONS)}")
    return name


def onednn_can_use_amx() -> bool:
    """Whether oneDNN may run AMX kernels here: the CPU has AMX tiles and ``ONEDNN_MAX_CPU_ISA``
    does not cap the ISA below AMX."""
    import torch

    if not torch.cpu._is_amx_tile_supported():
        return False
    cap = os.environ.get("ONEDNN_MAX_CPU_ISA", "").strip().upper()
    return cap in ("", "ALL", "DEFAULT") or "AMX" in cap


def resolve_precision(name: str, device: str = "cpu") -> str:
    """The concrete precision (``float32``, ``bf16`` or ``fp16``) of ``name`` on ``device``
    (``cpu``, ``cuda``, ``cuda:N`` or a :class:`torch.device`); see the module's rule for
    ``auto``. ``fp16`` on a CPU is refused."""
    import torch

    name = parse_precision(name)
    kind = torch.device(device).type
    if name == "fp16" and kind != "cuda":
        raise DvaoError("fp16 needs CUDA; on the CPU use auto, float32 or bf16")
    if name != "auto":
        return name
    if kind == "cuda":
        return "bf16" if torch.cuda.is_bf16_supported() else "float32"
    return "bf16" if onednn_can_use_amx() else "float32"


def bf16_is_reproducible(device: str = "cpu") -> bool:
    """Whether bf16 is the precision ``auto`` picks on ``device`` (on a CPU: oneDNN can use
    AMX), the case where bf16 training is known to repeat bit for bit. On CUDA this makes no
    claim beyond bf16 support: cuDNN's choice of algorithms is a separate matter."""
    return resolve_precision("auto", device) == "bf16"


def reproducibility_warning(precision: str, device: str = "cpu") -> str | None:
    """One line to print when training in ``precision`` on ``device`` gives up bit-identical
    reruns and resumes (bf16 on a CPU where :func:`bf16_is_reproducible` is False); else None."""
    import torch

    if parse_precision(precision) != "bf16" or torch.device(device).type != "cpu":
        return None
    if bf16_is_reproducible(device):
        return None
    return (
        "dvao: warning: bf16 training is not bit-reproducible on this CPU (oneDNN without AMX; "
        "it was not on AVX-512 CPUs): reruns and resumed runs agree within bf16's tolerance, "
        "not bit for bit; --precision auto trains in float32 here"
    )


def autocast(device, precision: str) -> contextlib.AbstractContextManager:
    """The one mixed-precision context of dvao: ``bf16`` or ``fp16`` autocast on ``device``'s
    type, ``float32`` (or ``off``) plain float32 — an enclosing autocast included, so a float32
    region stays float32 wherever it is entered. ``auto`` is resolved for ``device`` first."""
    import torch

    resolved = resolve_precision(precision, device)
    kind = torch.device(device).type
    if resolved == "float32":
        return torch.autocast(kind, enabled=False)
    return torch.autocast(kind, dtype=torch.bfloat16 if resolved == "bf16" else torch.float16)


def cpu_facts() -> dict:
    """What decides the CPU's precision, for records: the CPU model, its AVX-512/AMX flags, torch's
    CPU capability, ``ONEDNN_MAX_CPU_ISA`` and what ``auto`` picks on the CPU."""
    import torch

    model, flags = "", set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name") and not model:
                    model = line.split(":", 1)[1].strip()
                elif line.startswith("flags") and not flags:
                    flags = set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return {
        "cpu_model": model,
        "isa_flags": sorted(f for f in flags if f.startswith(("avx512", "amx")) or f == "avx2"),
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "onednn_max_cpu_isa": os.environ.get("ONEDNN_MAX_CPU_ISA"),
        "auto_cpu": resolve_precision("auto", "cpu"),
    }
