"""Model files and resumable training checkpoints, without pickle.

*Model folder* (what ``load_model`` reads, and what ships in ``dvao/models/paper``):
``model.safetensors`` (weights; the model config is also in its metadata, key
``"dvao_model_config"``, so the file alone is enough) and ``config.json``
(``{"format": "dvao-model", "model": ModelConfig, "meta": {...}}``).

*Run folder* (``dvao train --out RUN``)::

    RUN/config.json            model + train config, dataset manifest hash, split
    RUN/log.jsonl              one JSON object per logged step / validation
    RUN/best/                  a model folder: the weights with the best validation loss
    RUN/checkpoints/step-N/    model.safetensors, state.safetensors, state.json
    RUN/last.json              {"checkpoint": "checkpoints/step-N", "step": N}

A checkpoint's tensors (weights, RAdam moments, Lookahead slow weights, torch RNG state) go to
safetensors, everything else (step, epoch, scheduler, counters, numpy/python RNG) to JSON. Every file
is written atomically, and ``last.json`` is replaced only after its checkpoint is complete, so a run
killed at any moment resumes from the last complete checkpoint.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path
from typing import Any

import torch

from dvao.atomic import atomic_write_bytes, atomic_write_text
from dvao.errors import DvaoError

MODEL_FILE = "model.safetensors"
CONFIG_FILE = "config.json"
LAST_FILE = "last.json"
CONFIG_META_KEY = "dvao_model_config"


# --- model folders -------------------------------------------------------------------------------


def save_model_dir(
    directory: str | Path,
    model: torch.nn.Module,
    model_config,
    meta: dict[str, Any] | None = None,
    dtype: torch.dtype = torch.float32,
) -> Path:
    """Write ``model.safetensors`` (weights cast to ``dtype``) and ``config.json`` into ``directory``."""
    from safetensors.torch import save

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    weights = {k: v.detach().to("cpu", dtype).contiguous() for k, v in model.state_dict().items()}
    cfg = model_config.to_dict()
    # bytes, then dvao's atomic write: safetensors' save_file would leave its own ``.tmpXXXXXX``
    # behind when killed, and make the file 0600 whatever the umask
    atomic_write_bytes(
        directory / MODEL_FILE,
        save(weights, metadata={CONFIG_META_KEY: json.dumps(cfg), "format": "dvao-model"}),
    )
    doc = {
        "format": "dvao-model",
        "model": cfg,
        "weights_dtype": str(dtype).removeprefix("torch."),
        "meta": meta or {},
    }
    atomic_write_text(directory / CONFIG_FILE, json.dumps(doc, indent=2) + "\n")
    return directory


def _resolve_model_file(path: Path) -> Path:
    if path.is_file():
        return path
    if not path.is_dir():
        raise DvaoError(f"{path}: no such model file or folder")
    if (path / MODEL_FILE).is_file():
        return path / MODEL_FILE
    if (path / "best" / MODEL_FILE).is_file():
        return path / "best" / MODEL_FILE
    if (path / LAST_FILE).is_file():
        return _last_checkpoint(path) / MODEL_FILE
    raise DvaoError(f"{path}: neither a model folder nor a training run (no {MODEL_FILE})")


def load_model(path: str | Path, device: str | torch.device = "cpu"):
    """Load a model from a model folder, a run folder (its best weights) or a ``.safetensors`` file.

    Returns ``(model, ModelConfig, meta)``: the model in eval mode, float32, on ``device``;
    ``meta`` is the ``config.json`` beside the weights (or ``{}``), with ``"path"`` added.

    Refused, in one line: an unreadable file or config, a config that is not a valid
    :class:`~dvao.nn.ModelConfig`, weights whose names or shapes do not fit it (checked on the
    file's header against a network built without memory, so an absurd config allocates nothing),
    and weights that are NaN or infinite.
    """
    from safetensors import SafetensorError, safe_open
    from safetensors.torch import load_file

    from dvao.nn import ModelConfig, build_model

    file = _resolve_model_file(Path(path))
    try:
        with safe_open(str(file), framework="pt") as f:
            header = f.metadata() or {}
            shapes = {k: tuple(f.get_slice(k).get_shape()) for k in f.keys()}
    except (SafetensorError, OSError, ValueError) as exc:
        raise DvaoError(f"{file}: not a readable model file ({_one_line(exc)})") from None
    doc: dict[str, Any] = {}
    if (file.parent / CONFIG_FILE).is_file():
        doc = _read_json_object(file.parent / CONFIG_FILE)
    if CONFIG_META_KEY in header:
        try:
            cfg_dict = json.loads(header[CONFIG_META_KEY])
        except json.JSONDecodeError as exc:
            raise DvaoError(f"{file}: corrupt model config in the file ({exc})") from None
    elif isinstance(doc.get("model"), dict):
        cfg_dict = doc["model"]
    else:
        raise DvaoError(f"{file}: no model config (neither in the file nor in {CONFIG_FILE})")
    try:
        config = ModelConfig.from_dict(cfg_dict)
    except DvaoError as exc:
        raise DvaoError(f"{file}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise DvaoError(f"{file}: invalid model config ({_one_line(exc)})") from None
    _check_weight_shapes(file, config, shapes)
    try:
        weights = load_file(str(file))
    except (SafetensorError, OSError, ValueError) as exc:
        raise DvaoError(f"{file}: not a readable model file ({_one_line(exc)})") from None
    _check_finite(file, weights)
    model = build_model(config)
    try:
        model.load_state_dict({k: v.float() for k, v in weights.items()}, strict=True)
    except RuntimeError as exc:
        raise DvaoError(f"{file}: weights do not fit the model config ({_one_line(exc)})") from None
    model.to(device).eval()
    inner = doc.get("meta") if isinstance(doc.get("meta"), dict) else {}
    meta = {**inner, "path": str(file)} if doc else {"path": str(file)}
    if doc:
        meta["config"] = doc
    return model, config, meta


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _read_json_object(path: Path) -> dict[str, Any]:
    """A JSON file that must hold one object; anything else is a one-line :class:`DvaoError`."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DvaoError(f"{path}: corrupt ({_one_line(exc)})") from None
    if not isinstance(doc, dict):
        raise DvaoError(f"{path}: corrupt (holds a {type(doc).__name__}, not a JSON object)")
    return doc


def _check_weight_shapes(file: Path, config, shapes: dict[str, tuple[int, ...]]) -> None:
    """Refuse weights whose names or shapes differ from ``config``'s network (built on the meta
    device: no memory, whatever the config claims)."""
    from dvao.nn import build_model

    with torch.device("meta"):
        want = {k: tuple(v.shape) for k, v in build_model(config).state_dict().items()}
    missing = sorted(set(want) - set(shapes))
    extra = sorted(set(shapes) - set(want))
    wrong = sorted(k for k in set(want) & set(shapes) if want[k] != shapes[k])
    if missing or extra or wrong:
        if wrong:
            k = wrong[0]
            what = f"{k} is {list(shapes[k])}, the config needs {list(want[k])}"
        elif missing:
            what = f"{len(missing)} missing, e.g. {missing[0]}"
        else:
            what = f"{len(extra)} unexpected, e.g. {extra[0]}"
        raise DvaoError(f"{file}: weights do not fit the model config ({what})")


def _check_finite(file: Path, tensors: dict[str, torch.Tensor]) -> None:
    for name, t in tensors.items():
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            raise DvaoError(f"{file}: tensor {name} holds NaN or infinite values; refused")


# --- training checkpoints ------------------------------------------------------------------------


def _flatten_optimizer(state: dict[str, Any]) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Split a :class:`~dvao.train.optim.Lookahead` state dict into tensors and JSON."""
    tensors: dict[str, torch.Tensor] = {}
    inner = state["inner"]
    json_state: dict[str, Any] = {
        "param_groups": inner["param_groups"],
        "state": {},
        "counter": state["counter"],
        "k": state["k"],
        "alpha": state["alpha"],
    }
    for idx, entry in inner["state"].items():
        json_state["state"][str(idx)] = {}
        for key, value in entry.items():
            if isinstance(value, torch.Tensor):
                tensors[f"opt.{idx}.{key}"] = value.detach().cpu().contiguous()
                json_state["state"][str(idx)][key] = {"tensor": f"opt.{idx}.{key}"}
            else:
                json_state["state"][str(idx)][key] = value
    for i, s in enumerate(state["slow"]):
        tensors[f"slow.{i}"] = s.detach().cpu().contiguous()
    json_state["slow"] = len(state["slow"])
    return tensors, json_state


def _unflatten_optimizer(tensors: dict[str, torch.Tensor], js: dict[str, Any]) -> dict[str, Any]:
    inner_state: dict[int, dict[str, Any]] = {}
    for idx, entry in js["state"].items():
        inner_state[int(idx)] = {
            key: tensors[v["tensor"]] if isinstance(v, dict) and "tensor" in v else v
            for key, v in entry.items()
        }
    return {
        "inner": {"state": inner_state, "param_groups": js["param_groups"]},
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
    model: torch.nn.Module,
    model_config,
    optimizer,
    state: dict[str, Any],
    keep: int = 2,
) -> Path:
    """Write ``RUN/checkpoints/step-N`` completely, then point ``last.json`` at it.

    ``state`` holds the JSON-able loop state (epoch, scheduler, best loss, counters, ...).
    Older checkpoints beyond ``keep`` are removed.
    """
    from safetensors.torch import save

    run = Path(run)
    ckpt = run / "checkpoints" / f"step-{step:08d}"
    save_model_dir(ckpt, model, model_config)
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


def _last_checkpoint(run: Path) -> Path:
    """The checkpoint ``last.json`` names (refused in one line if it is unreadable or incomplete)."""
    last = _read_json_object(run / LAST_FILE)
    name = last.get("checkpoint")
    if not isinstance(name, str) or not name:
        raise DvaoError(f"{run / LAST_FILE}: corrupt (no 'checkpoint' folder name)")
    ckpt = run / name
    if not (ckpt / "state.json").is_file():
        raise DvaoError(f"{ckpt}: checkpoint named by {LAST_FILE} is incomplete")
    return ckpt


def has_checkpoint(run: str | Path) -> bool:
    return (Path(run) / LAST_FILE).is_file()


def _checkpoint_candidates(run: Path) -> tuple[list[Path], list[str]]:
    """The checkpoint ``last.json`` names, then the older ones kept beside it, newest first."""
    problems: list[str] = []
    order: list[Path] = []
    try:
        order.append(_last_checkpoint(run))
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
        weights = load_file(str(ckpt / MODEL_FILE))
        tensors = load_file(str(ckpt / "state.safetensors"))
    except (SafetensorError, OSError, ValueError) as exc:
        raise DvaoError(f"{ckpt}: unreadable ({_one_line(exc)})") from None
    doc = _read_json_object(ckpt / "state.json")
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
    _check_finite(ckpt / MODEL_FILE, weights)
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
            problems.append(f"{ckpt}: corrupt optimiser state ({_one_line(exc)})")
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


def model_info(path: str | Path) -> dict[str, Any]:
    """A JSON-ready description of a trained model (for ``dvao model info``)."""
    from dvao.nn import count_parameters

    model, config, meta = load_model(path)
    file = Path(meta["path"])
    doc = meta.get("config") or {}
    inner = doc.get("meta") or {}
    return {
        "path": str(file),
        "config": config.to_dict(),
        "parameters": count_parameters(model),
        "weights_dtype": doc.get("weights_dtype", "float32"),
        "file_mb": file.stat().st_size / 1e6,
        "training": inner.get("training"),
        "validation": inner.get("evaluation")
        or ({"model": inner["validation"]} if isinstance(inner.get("validation"), dict) else None),
        "dataset": inner.get("dataset"),
    }
