"""Shipped models. ``default/`` holds the default DVAO model (weights, config, model card)."""

from __future__ import annotations

from pathlib import Path

from dvao.errors import DvaoError


def default_model_dir() -> Path:
    """The folder of the shipped default model (``model.safetensors`` + ``config.json``)."""
    path = Path(__file__).resolve().parent / "default"
    if not (path / "model.safetensors").is_file():
        raise DvaoError(f"the default model is missing from this installation ({path})")
    return path
