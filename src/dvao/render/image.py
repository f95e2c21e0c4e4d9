"""Images: linear RGB in ``[0, 1]`` to 8-bit PNG (no gamma), written atomically."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from dvao.atomic import atomic_path
from dvao.errors import DvaoError


def to_uint8(image: np.ndarray) -> np.ndarray:
    """``round(clip(x, 0, 1) · 255)`` as uint8, same shape."""
    arr = np.asarray(image, dtype=np.float32)
    if not np.all(np.isfinite(arr)):
        raise DvaoError("image holds NaN or infinite values")
    return np.round(np.clip(arr, 0.0, 1.0) * 255.0).astype(np.uint8)


def save_png(image: np.ndarray, path: str | os.PathLike, metadata: dict | None = None) -> None:
    """Write an ``(H, W, 3)`` RGB or ``(H, W, 4)`` RGBA float image in ``[0, 1]`` as 8-bit PNG.

    The values are written as they are (linear, no gamma); the file appears atomically.
    ``metadata`` (JSON-serialisable, e.g. the camera and render settings) is stored in a PNG text
    chunk named ``dvao``.
    """
    import json

    from PIL import Image, PngImagePlugin

    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4) or min(arr.shape[:2]) < 1:
        raise DvaoError(f"an image must be (H, W, 3) or (H, W, 4), got shape {arr.shape}")
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise DvaoError(f"{path.name}: a PNG image needs a name ending in .png")
    if path.is_dir():
        raise DvaoError(f"{path} is a folder; give the PNG file's name")
    pixels = arr if arr.dtype == np.uint8 else to_uint8(arr)
    info = None
    if metadata is not None:
        info = PngImagePlugin.PngInfo()
        info.add_text("dvao", json.dumps(metadata, default=str))

    def verify(written: Path) -> None:
        try:
            with Image.open(written) as back:
                back.load()
                ok = back.size == (pixels.shape[1], pixels.shape[0])
        except (OSError, ValueError):
            ok = False
        if not ok:
            raise DvaoError(f"cannot write {path}: the PNG does not read back (disk full?)")

    try:
        with atomic_path(path, verify=verify) as tmp:
            Image.fromarray(pixels).save(tmp, format="PNG", pnginfo=info)
    except OSError as exc:
        raise DvaoError(f"cannot write {path}: {exc.strerror or exc}") from None


def read_png(path: str | os.PathLike) -> np.ndarray:
    """Read an 8-bit PNG as float32 ``(H, W, C)`` in ``[0, 1]``."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as img:
            return np.asarray(img, dtype=np.float32) / 255.0
    except (UnidentifiedImageError, OSError) as exc:
        raise DvaoError(f"cannot read PNG {path}: {exc}") from None
