"""The dataset item file: one (volume, transfer function, ground-truth AO) training example.

One item is one ``.safetensors`` file (written atomically), holding

============== ========= =================== ==========================================================
tensor         dtype     shape               meaning
============== ========= =================== ==========================================================
``intensity``  float16   ``[N, N, N]``       normalised intensity, cropped to the TF's box, resized
``opacity``    float16   ``[N, N, N]``       ``classify(intensity, tf)`` of the float32 resized intensity
``ao``         float16   ``[N, N, N]``       ground-truth AO (1 = unoccluded) on the same grid
``tf_texture`` float32   ``[4096]``          the TF's opacity texture ``T`` (paper Sect. 3.1)
``tf_points``  float32   ``[P, 2]``          the TF's opacity point set ``S``: rows ``(x, opacity)``
============== ========= =================== ==========================================================

Volumes are stored as float16: values lie in ``[0, 1]``, where float16's rounding error is at most
``2.4e-4`` (half a unit in the last place just below 1), far below the network's error and the
Monte Carlo noise of the ground truth.

The file's safetensors metadata has one key, ``"dvao_item"``: a JSON object with everything needed to
regenerate the item (source path and sha256, window/normalisation, crop box, original and item
spacings, seeds, TF points and generator meta, AO settings, timings, dvao version). Reading the
metadata alone (``read_item_meta``) does not touch the tensors, so a manifest is cheap to rebuild.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dvao.atomic import atomic_path
from dvao.errors import DvaoError
from dvao.serialize import json_default

ITEM_SUFFIX = ".safetensors"
SKIP_SUFFIX = ".skip.json"
META_KEY = "dvao_item"
FORMAT_VERSION = 1
VOLUME_KEYS = ("intensity", "opacity", "ao")


def item_files(folder: str | Path, suffix: str = ITEM_SUFFIX) -> list[Path]:
    """The finished item files of ``folder``, sorted by name.

    Hidden names are left out: they are temporaries of a writer (``.NAME.part-PID-...``, which keep
    the target's suffix) or of safetensors, never finished items.
    """
    return sorted(p for p in Path(folder).glob(f"*{suffix}") if not p.name.startswith("."))


@dataclass
class Item:
    """One training example in memory (float32 arrays; see the module docstring for shapes)."""

    intensity: np.ndarray
    opacity: np.ndarray
    ao: np.ndarray
    tf_texture: np.ndarray
    tf_points: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        shapes = {k: np.shape(getattr(self, k)) for k in VOLUME_KEYS}
        first = shapes["intensity"]
        if len(first) != 3 or any(s != first for s in shapes.values()):
            raise DvaoError(f"item volumes must be three arrays of one 3-D shape, got {shapes}")
        if (
            np.ndim(self.tf_texture) != 1
            or np.ndim(self.tf_points) != 2
            or np.shape(self.tf_points)[1] != 2
        ):
            raise DvaoError(
                f"item TF: texture must be 1-D and points [P, 2], got {np.shape(self.tf_texture)} "
                f"and {np.shape(self.tf_points)}"
            )


def write_item(path: str | Path, item: Item) -> None:
    """Write ``item`` to ``path`` atomically (volumes as float16, TF as float32), read back before
    it replaces anything."""
    from safetensors.numpy import save_file

    tensors = {k: np.ascontiguousarray(getattr(item, k), dtype=np.float16) for k in VOLUME_KEYS}
    tensors["tf_texture"] = np.ascontiguousarray(item.tf_texture, dtype=np.float32)
    tensors["tf_points"] = np.ascontiguousarray(item.tf_points, dtype=np.float32)
    from safetensors import SafetensorError

    meta = {"format_version": FORMAT_VERSION, **item.meta}
    try:
        # read back before the rename: a short write (a full disk) must not become an item
        with atomic_path(path, verify=read_item) as tmp:
            save_file(
                tensors, str(tmp), metadata={META_KEY: json.dumps(meta, default=json_default)}
            )
    except SafetensorError as exc:
        raise DvaoError(f"cannot write {path}: {exc}") from None


def read_item(path: str | Path) -> Item:
    """Read an item file (arrays come back as float32)."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    path = Path(path)
    try:
        tensors = load_file(str(path))
    except (SafetensorError, OSError, ValueError) as exc:
        raise DvaoError(f"{path}: not a readable dataset item ({exc})") from None
    missing = [k for k in (*VOLUME_KEYS, "tf_texture", "tf_points") if k not in tensors]
    if missing:
        raise DvaoError(f"{path}: dataset item lacks tensor(s) {', '.join(missing)}")
    arrays = {k: tensors[k].astype(np.float32) for k in (*VOLUME_KEYS, "tf_texture", "tf_points")}
    return Item(**arrays, meta=read_item_meta(path))


def read_item_meta(path: str | Path) -> dict[str, Any]:
    """The item's JSON metadata, without reading its tensors."""
    from safetensors import SafetensorError, safe_open

    path = Path(path)
    try:
        with safe_open(str(path), framework="numpy") as f:
            raw = (f.metadata() or {}).get(META_KEY)
    except (SafetensorError, OSError, ValueError) as exc:
        raise DvaoError(f"{path}: not a readable dataset item ({exc})") from None
    if raw is None:
        raise DvaoError(f"{path}: safetensors file without dataset-item metadata")
    try:
        meta = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise DvaoError(f"{path}: corrupt item metadata ({exc})") from None
    if not isinstance(meta, dict):
        raise DvaoError(f"{path}: item metadata is not a JSON object")
    return meta
