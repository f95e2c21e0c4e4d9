"""Shipped models and model folders.

Each shipped model is a folder beside this file (weights, ``config.json``, ``MODEL_CARD.md``):

- ``denoiser/``: the default learned AO (:mod:`dvao.nn.denoiser`; what ``--method dvao`` runs);
- ``denoiser-c2/``: the same network on a 32-ray hint marched on a grid twice as coarse
  (:mod:`dvao.ao.coarse`; ``--method dvao:denoiser-c2``), for scans whose hint would dominate;
- ``denoiser-mc8/``: the previous default, the same network on an 8-ray hint at the ground
  truth's step (``--method dvao:denoiser-mc8``; kept for the ablation on the validation set);
- ``paper/``: the paper's DVAO network (Preclassified U-Net, 64³ crops; ``--method dvao:paper``).

A model is named by one of these names, ``default``, or a path (model folder, training run or
``.safetensors`` file): :func:`resolve_model`. AO-denoiser folders are written and read here
(:func:`save_denoiser`, :func:`load_denoiser`); folders of the paper's network by
:mod:`dvao.models.folder` (``save_model_dir``, ``load_model``, ``model_info``).
"""

from __future__ import annotations

from pathlib import Path

from dvao.errors import DvaoError

WEIGHTS_FILE = "model.safetensors"
"""A model folder's weights (safetensors)."""
CONFIG_FILE = "config.json"
"""A model folder's config (JSON); a training run folder's config has the same name."""

DEFAULT_MODEL = "denoiser"
"""The shipped model that ``default`` names."""

SHIPPED = ("denoiser", "denoiser-c2", "denoiser-mc8", "paper")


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


def model_kind(path: str | Path) -> str:
    """``"denoiser"`` for an AO-denoiser folder, else ``"dvao"`` (the paper's network)."""
    import json

    cfg = Path(path) / CONFIG_FILE
    if Path(path).is_dir() and cfg.is_file():
        try:
            doc = json.loads(cfg.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError, OSError) as exc:
            raise DvaoError(f"{cfg}: not a readable model config ({exc})") from None
        if isinstance(doc, dict) and doc.get("kind") == "denoiser":
            return "denoiser"
    return "dvao"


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
