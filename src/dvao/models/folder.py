"""Model folders of the paper's network (DVAO): write, read and describe them, without pickle.

A *model folder* (what :func:`load_model` reads, and what ships in ``dvao/models/paper``) holds
:data:`~dvao.models.WEIGHTS_FILE` (the weights; the model config is also in its metadata, key
:data:`CONFIG_META_KEY`, so the file alone is enough) and :data:`~dvao.models.CONFIG_FILE`
(``{"format": "dvao-model", "model": ModelConfig, "meta": {...}}``).

:func:`load_model` also reads a training run folder (:mod:`dvao.train.checkpoint`): its
``best/`` model folder, else the checkpoint that :data:`LAST_FILE` names.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from dvao.atomic import atomic_write_bytes, atomic_write_text
from dvao.errors import DvaoError
from dvao.models.files import CONFIG_FILE, WEIGHTS_FILE

CONFIG_META_KEY = "dvao_model_config"
"""The safetensors metadata key that holds the model config (JSON)."""
LAST_FILE = "last.json"
"""In a training run folder: ``{"checkpoint": "checkpoints/step-N", "step": N}``."""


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
        directory / WEIGHTS_FILE,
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
    if (path / WEIGHTS_FILE).is_file():
        return path / WEIGHTS_FILE
    if (path / "best" / WEIGHTS_FILE).is_file():
        return path / "best" / WEIGHTS_FILE
    if (path / LAST_FILE).is_file():
        return last_checkpoint(path) / WEIGHTS_FILE
    raise DvaoError(f"{path}: neither a model folder nor a training run (no {WEIGHTS_FILE})")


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
        raise DvaoError(f"{file}: not a readable model file ({one_line(exc)})") from None
    doc: dict[str, Any] = {}
    if (file.parent / CONFIG_FILE).is_file():
        doc = read_json_object(file.parent / CONFIG_FILE)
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
        raise DvaoError(f"{file}: invalid model config ({one_line(exc)})") from None
    _check_weight_shapes(file, config, shapes)
    try:
        weights = load_file(str(file))
    except (SafetensorError, OSError, ValueError) as exc:
        raise DvaoError(f"{file}: not a readable model file ({one_line(exc)})") from None
    check_finite(file, weights)
    model = build_model(config)
    try:
        model.load_state_dict({k: v.float() for k, v in weights.items()}, strict=True)
    except RuntimeError as exc:
        raise DvaoError(f"{file}: weights do not fit the model config ({one_line(exc)})") from None
    model.to(device).eval()
    inner = doc.get("meta") if isinstance(doc.get("meta"), dict) else {}
    meta = {**inner, "path": str(file)} if doc else {"path": str(file)}
    if doc:
        meta["config"] = doc
    return model, config, meta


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


def last_checkpoint(run: Path) -> Path:
    """The checkpoint ``last.json`` names (refused in one line if it is unreadable or incomplete)."""
    last = read_json_object(run / LAST_FILE)
    name = last.get("checkpoint")
    if not isinstance(name, str) or not name:
        raise DvaoError(f"{run / LAST_FILE}: corrupt (no 'checkpoint' folder name)")
    ckpt = run / name
    if not (ckpt / "state.json").is_file():
        raise DvaoError(f"{ckpt}: checkpoint named by {LAST_FILE} is incomplete")
    return ckpt


def one_line(exc: BaseException) -> str:
    """The first line of an exception's message (its type's name when it has none)."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def read_json_object(path: Path) -> dict[str, Any]:
    """A JSON file that must hold one object; anything else is a one-line :class:`DvaoError`."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DvaoError(f"{path}: corrupt ({one_line(exc)})") from None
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


def check_finite(file: Path, tensors: dict[str, torch.Tensor]) -> None:
    """Refuse tensors that hold NaN or infinite values (one line naming the first)."""
    for name, t in tensors.items():
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            raise DvaoError(f"{file}: tensor {name} holds NaN or infinite values; refused")
