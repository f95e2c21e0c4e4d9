"""Shipped models and model folders.

Each shipped model is a folder beside this file (weights, ``config.json``, ``MODEL_CARD.md``):

- ``denoiser/``: the default learned AO (:mod:`dvao.nn.denoiser`; what ``--method dvao`` runs);
- ``denoiser-large/``: for large scans (``--method dvao:denoiser-large``): a lighter network,
  every convolution at half resolution, on a 32-ray hint marched on a grid twice as coarse
  (:mod:`dvao.ao.coarse`);
- ``denoiser-c2/``: the default network on that coarse hint, the previous large-scan model
  (``--method dvao:denoiser-c2``; slower and larger in memory than ``denoiser-large``);
- ``denoiser-mc8/``: the previous default, the same network on an 8-ray hint at the ground
  truth's step (``--method dvao:denoiser-mc8``; kept for the ablation on the validation set);
- ``paper/``: the paper's DVAO network (Preclassified U-Net, 64³ crops; ``--method dvao:paper``).

A model is named by one of these names, ``default``, or a path (model folder, training run or
``.safetensors`` file): :func:`resolve_model`. :func:`load` loads either kind (:data:`KINDS`:
the AO denoiser or the paper's network); AO-denoiser folders are written and read here
(:func:`save_denoiser`, :func:`load_denoiser`), folders of the paper's network by
:mod:`dvao.models.folder` (``save_model_dir``, ``load_model``, ``model_info``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dvao.errors import DvaoError
from dvao.models.files import CONFIG_FILE, WEIGHTS_FILE

DEFAULT_MODEL = "denoiser"
"""The shipped model that ``default`` names."""

SHIPPED = ("denoiser", "denoiser-large", "denoiser-c2", "denoiser-mc8", "paper")


def shipped_model_dir(name: str) -> Path:
    """The folder of a shipped model (``denoiser``, ``paper``; ``default`` = :data:`DEFAULT_MODEL`)."""
    name = DEFAULT_MODEL if name == "default" else name
    if name not in SHIPPED:
        raise DvaoError(f"unknown shipped model {name!r}; one of default, {', '.join(SHIPPED)}")
    path = Path(__file__).resolve().parent / name
    if not (path / WEIGHTS_FILE).is_file():
        raise DvaoError(f"the shipped model {name!r} is missing from this installation ({path})")
    return path


def default_model_dir() -> Path:
    """The folder of the shipped default model (``model.safetensors`` + ``config.json``)."""
    return shipped_model_dir("default")


def resolve_model(model: str | Path) -> Path:
    """A shipped model's name (``default``, ``denoiser``, ``paper``) → its folder; a denoiser run
    folder (``dvao denoiser train``'s ``RUN``) → ``RUN/best``; else the path."""
    if str(model) == "default" or str(model) in SHIPPED:
        return shipped_model_dir(str(model))
    path = Path(model)
    if not path.exists():
        raise DvaoError(
            f"{path}: no such model file or folder (shipped models: default, {', '.join(SHIPPED)})"
        )
    if (
        path.is_dir()
        and not (path / CONFIG_FILE).exists()
        and (path / "best" / CONFIG_FILE).exists()
    ):
        return path / "best"  # a denoiser run folder: its best weights
    return path


MAX_WEIGHTS_BYTES = 256 << 20
"""Refuse model files larger than this (the shipped ones are a few MB)."""


DENOISER = "denoiser"
"""The kind of an AO-denoiser folder (:mod:`dvao.nn.denoiser`)."""
PAPER = "paper"
"""The kind of a folder of the paper's network (:mod:`dvao.nn.unet`)."""
KINDS = (DENOISER, PAPER)


def model_kind(path: str | Path) -> str:
    """:data:`DENOISER` for an AO-denoiser folder, else :data:`PAPER` (the paper's network)."""
    import json

    cfg = Path(path) / CONFIG_FILE
    if Path(path).is_dir() and cfg.is_file():
        try:
            doc = json.loads(cfg.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError, OSError) as exc:
            raise DvaoError(f"{cfg}: not a readable model config ({exc})") from None
        if isinstance(doc, dict) and doc.get("kind") == DENOISER:
            return DENOISER
    return PAPER


_KIND_WORDS = {DENOISER: "an AO-denoiser model", PAPER: "a model of the paper's network"}


def require_kind(model: str | Path, kind: str, use: str) -> Path:
    """The folder of ``model`` (:func:`resolve_model`) when it is of ``kind``; else a one-line
    :class:`DvaoError` saying what it is and that ``use`` needs the other kind."""
    return _resolved_kind(model, kind, use)[0]


def _resolved_kind(model: str | Path, kind: str | None, use: str) -> tuple[Path, str]:
    """``(folder, kind)`` of ``model``, its config read once; refused unless of ``kind`` (if given)."""
    path = resolve_model(model)
    found = model_kind(path)
    if kind is not None and found != kind:
        raise DvaoError(f"{model}: {_KIND_WORDS[found]}; {use} needs {_KIND_WORDS[kind]}")
    return path, found


@dataclass(frozen=True)
class LoadedModel:
    """A model folder's network, loaded (:func:`load`)."""

    kind: str
    """:data:`DENOISER` or :data:`PAPER`."""
    network: Any
    """The ``torch.nn.Module``, float32, eval mode, on the device it was loaded to."""
    config: Any
    """Its architecture: :class:`dvao.nn.denoiser.DenoiserConfig` or :class:`dvao.nn.ModelConfig`."""
    doc: dict
    """The folder's ``config.json`` (training facts, scores)."""
    path: Path
    """The folder (or, for the paper's network, the weights file) it came from."""


def load(
    model: str | Path, device: Any = "cpu", kind: str | None = None, use: str = "this"
) -> LoadedModel:
    """Load a model of either kind: a shipped name (``default``, ``denoiser``, ``paper``...), a
    model folder, a training run (its best weights) or a ``.safetensors`` file of the paper's
    network. Weights come from safetensors only and are checked against the config. With
    ``kind``, a model of the other kind is refused in one line saying that ``use`` needs
    ``kind`` (:func:`require_kind`)."""
    path, found = _resolved_kind(model, kind, use)
    if found == DENOISER:
        network, doc = load_denoiser(path, device=str(device))
        return LoadedModel(DENOISER, network, network.config, doc, path)
    from dvao.models.folder import load_model

    network, config, meta = load_model(path, device=device)
    return LoadedModel(PAPER, network, config, meta, Path(meta["path"]))


def save_denoiser(folder: str | Path, model, doc: dict) -> Path:
    """Write an AO-denoiser model folder: ``model.safetensors`` (float32) and ``config.json``.

    ``doc`` holds training facts (data, steps, scores); ``kind`` and ``model`` are set here.
    """
    import json

    from safetensors.torch import save

    from dvao.atomic import atomic_write_bytes, atomic_write_text
    from dvao.serialize import json_default

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().float().contiguous().cpu() for k, v in model.state_dict().items()}
    atomic_write_bytes(folder / WEIGHTS_FILE, save(state, metadata={"kind": "denoiser"}))
    full = {**doc, "kind": "denoiser", "model": model.config.to_dict()}
    atomic_write_text(folder / CONFIG_FILE, json.dumps(full, indent=2, default=json_default) + "\n")
    return folder


def load_denoiser(folder: str | Path, device: str = "cpu"):
    """``(model, doc)``: the :class:`~dvao.nn.denoiser.AODenoiser` of a model folder, eval mode.

    Weights come from safetensors only; their names, shapes and values (finite) are checked
    against the config before use.
    """
    import json

    import torch
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    from dvao.nn.denoiser import AODenoiser, DenoiserConfig

    folder = Path(folder)
    file = folder / WEIGHTS_FILE
    if not file.is_file():
        raise DvaoError(f"{folder}: no {WEIGHTS_FILE} in this model folder")
    if file.stat().st_size > MAX_WEIGHTS_BYTES:
        raise DvaoError(f"{file}: larger than {MAX_WEIGHTS_BYTES >> 20} MiB; refused")
    try:
        doc = json.loads((folder / CONFIG_FILE).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DvaoError(f"{folder / CONFIG_FILE}: not a readable model config ({exc})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("model"), dict):
        raise DvaoError(f"{folder / CONFIG_FILE}: no 'model' object")
    model = AODenoiser(DenoiserConfig.from_dict(doc["model"]))
    try:
        weights = load_file(str(file))
    except (SafetensorError, OSError, ValueError) as exc:
        raise DvaoError(f"{file}: not a readable safetensors file ({exc})") from None
    for name, t in weights.items():
        if not bool(torch.isfinite(t).all()):
            raise DvaoError(f"{file}: weight {name} holds NaN or infinite values")
    try:
        model.load_state_dict({k: v.float() for k, v in weights.items()}, strict=True)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[0]
        raise DvaoError(f"{file}: weights do not fit the model config ({first})") from None
    return model.to(device).eval(), doc
