"""Resumable training checkpoints, without pickle. (Model folders, which ``best/`` and every
checkpoint hold, are :mod:`dvao.models.folder`'s.)

*Run folder* (``dvao train --out RUN``, ``dvao denoiser train ... RUN``)::

    RUN/config.json            the paper's network: model + train config, manifest hash, split
    RUN/settings.json          the denoiser: its training settings
    RUN/log.jsonl              one JSON object per logged step / validation
    RUN/best/                  a model folder: the weights with the best validation loss
    RUN/checkpoints/step-N/    model.safetensors, state.safetensors, state.json
    RUN/last.json              {"checkpoint": "checkpoints/step-N", "step": N}

The same format for both model kinds: a checkpoint is a model folder of its kind (the paper's
network, :func:`dvao.models.folder.save_model_dir`; the denoiser, :func:`dvao.models.save_denoiser`)
plus the optimiser. Its tensors (weights, Adam/RAdam moments, Lookahead slow weights, torch RNG
state) go to safetensors, everything else (step, scheduler, counters, numpy RNG) to JSON. Every file
is written atomically, and ``last.json`` is replaced only after its checkpoint is complete, so a run
killed at any moment resumes from the last complete checkpoint.
"""

from __future__ import annotations

import json
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from dvao.atomic import atomic_write_bytes, atomic_write_text
from dvao.errors import DvaoError
from dvao.models import WEIGHTS_FILE
from dvao.models.folder import (
    LAST_FILE,
    check_finite,
    last_checkpoint,
    one_line,
    read_json_object,
)


def _flatten_optimizer(state: dict[str, Any]) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Split an optimiser's state dict into tensors and JSON: a torch optimiser's, or a
    :class:`~dvao.train.optim.Lookahead`'s (its inner optimiser's, plus the slow weights)."""
    tensors: dict[str, torch.Tensor] = {}
    inner = state.get("inner", state)
    json_state: dict[str, Any] = {"param_groups": inner["param_groups"], "state": {}}
    for idx, entry in inner["state"].items():
        json_state["state"][str(idx)] = {}
        for key, value in entry.items():
            if isinstance(value, torch.Tensor):
                tensors[f"opt.{idx}.{key}"] = value.detach().cpu().contiguous()
                json_state["state"][str(idx)][key] = {"tensor": f"opt.{idx}.{key}"}
            else:
                json_state["state"][str(idx)][key] = value
    if "inner" in state:  # Lookahead
        for i, s in enumerate(state["slow"]):
            tensors[f"slow.{i}"] = s.detach().cpu().contiguous()
        json_state.update(
            counter=state["counter"], k=state["k"], alpha=state["alpha"], slow=len(state["slow"])
        )
    return tensors, json_state


def _unflatten_optimizer(tensors: dict[str, torch.Tensor], js: dict[str, Any]) -> dict[str, Any]:
    inner_state: dict[int, dict[str, Any]] = {}
    for idx, entry in js["state"].items():
        inner_state[int(idx)] = {
            key: tensors[v["tensor"]] if isinstance(v, dict) and "tensor" in v else v
            for key, v in entry.items()
        }
    inner = {"state": inner_state, "param_groups": js["param_groups"]}
    if "slow" not in js:
        return inner
    return {
        "inner": inner,
        "counter": js["counter"],
        "k": js["k"],
        "alpha": js["alpha"],
        "slow": [tensors[f"slow.{i}"] for i in range(js["slow"])],
    }


def rng_state() -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """torch (and CUDA) RNG state as tensors. (dvao draws everything else from explicit seeds.)"""
    tensors = {"rng.torch": torch.get_rng_state()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        tensors["rng.cuda"] = torch.cuda.get_rng_state()
    return tensors, {}


def set_rng_state(tensors: dict[str, torch.Tensor], js: dict[str, Any]) -> None:
    torch.set_rng_state(tensors["rng.torch"])
    if "rng.cuda" in tensors and torch.cuda.is_available():
        torch.cuda.set_rng_state(tensors["rng.cuda"])


def save_checkpoint(
    run: str | Path,
    step: int,
    save_model: Callable[[Path], Any],
    optimizer,
    state: dict[str, Any],
    keep: int = 2,
) -> Path:
    """Write ``RUN/checkpoints/step-N`` completely, then point ``last.json`` at it.

    ``save_model(folder)`` writes the weights as a model folder of their kind (so that a
    checkpoint loads like any model); ``state`` holds the JSON-able loop state (scheduler, best
    scores, counters, numpy RNG...). Older checkpoints beyond ``keep`` are removed.
    """
    from safetensors.torch import save

    run = Path(run)
    ckpt = run / "checkpoints" / f"step-{step:08d}"
    ckpt.mkdir(parents=True, exist_ok=True)
    save_model(ckpt)
    opt_tensors, opt_json = _flatten_optimizer(optimizer.state_dict())
    rng_tensors, rng_json = rng_state()
    atomic_write_bytes(ckpt / "state.safetensors", save({**opt_tensors, **rng_tensors}))
    doc = {"step": step, "optimizer": opt_json, "rng": rng_json, "loop": state}
    atomic_write_text(ckpt / "state.json", json.dumps(doc) + "\n")
    atomic_write_text(
        run / LAST_FILE, json.dumps({"checkpoint": str(ckpt.relative_to(run)), "step": step}) + "\n"
    )
    old = sorted((run / "checkpoints").glob("step-*"))
    for d in old[:-keep] if keep > 0 else []:
        if d != ckpt:
            shutil.rmtree(d, ignore_errors=True)
    return ckpt


def check_resume_precision(run: str | Path, was: str | None, asked: str, resolved: str) -> None:
    """Refuse, in one line, to resume a run that trained in ``was`` in the arithmetic ``asked``
    resolves to here (``resolved``)."""
    if was != resolved:
        raise DvaoError(
            f"{run}: the run trained in {was}, but precision {asked} is {resolved} here; "
            f"resume it with --precision {was}"
        )


def has_checkpoint(run: str | Path) -> bool:
    return (Path(run) / LAST_FILE).is_file()


def _checkpoint_candidates(run: Path) -> tuple[list[Path], list[str]]:
    """The checkpoint ``last.json`` names, then the older ones kept beside it, newest first."""
    problems: list[str] = []
    order: list[Path] = []
    try:
        order.append(last_checkpoint(run))
    except DvaoError as exc:
        problems.append(str(exc))
    for d in sorted((run / "checkpoints").glob("step-*"), reverse=True):
        if d.is_dir() and all(d.resolve() != o.resolve() for o in order):
            order.append(d)
    return order, problems


def _read_checkpoint(ckpt: Path, model: torch.nn.Module):
    """Read and check one checkpoint completely, changing nothing; raises DvaoError if unusable."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    try:
        weights = load_file(str(ckpt / WEIGHTS_FILE))
        tensors = load_file(str(ckpt / "state.safetensors"))
    except (SafetensorError, OSError, ValueError) as exc:
        raise DvaoError(f"{ckpt}: unreadable ({one_line(exc)})") from None
    doc = read_json_object(ckpt / "state.json")
    if not (
        isinstance(doc.get("step"), int)
        and isinstance(doc.get("optimizer"), dict)
        and isinstance(doc.get("loop"), dict)
        and "rng.torch" in tensors
    ):
        raise DvaoError(f"{ckpt / 'state.json'}: corrupt (missing step, optimizer or loop state)")
    want = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    if {k: tuple(v.shape) for k, v in weights.items()} != want:
        raise DvaoError(f"{ckpt}: weights do not fit the run's model config")
    check_finite(ckpt / WEIGHTS_FILE, weights)
    return weights, tensors, doc


def load_checkpoint(run: str | Path, model: torch.nn.Module, optimizer) -> dict[str, Any]:
    """Restore weights, optimiser and RNG state of the last checkpoint; returns its loop state.

    When the checkpoint ``last.json`` names is unreadable (truncated, garbage), the newest older
    checkpoint that reads completely is used instead, with one warning line on stderr.
    """
    run = Path(run)
    candidates, problems = _checkpoint_candidates(run)
    device = next(model.parameters()).device
    for i, ckpt in enumerate(candidates):
        try:
            weights, tensors, doc = _read_checkpoint(ckpt, model)
            opt_state = _unflatten_optimizer(
                {
                    k: v.to(device) if k.startswith(("opt.", "slow.")) else v
                    for k, v in tensors.items()
                },
                doc["optimizer"],
            )
            model.load_state_dict(weights, strict=True)
            optimizer.load_state_dict(opt_state)
            set_rng_state(tensors, doc.get("rng") or {})
        except DvaoError as exc:
            problems.append(str(exc))
            continue
        except (KeyError, TypeError, ValueError, RuntimeError, IndexError) as exc:
            problems.append(f"{ckpt}: corrupt optimiser state ({one_line(exc)})")
            continue
        if i > 0 or problems:
            print(
                f"dvao: warning: {problems[0]}; resuming from the older checkpoint {ckpt}",
                file=sys.stderr,
            )
        return {"step": doc["step"], **doc["loop"]}
    raise DvaoError(
        f"{run}: no usable checkpoint to resume from ({problems[0] if problems else 'none'})"
    )
