"""Predict AO for any volume and TF with a trained DVAO model.

The pipeline mirrors dataset building (:mod:`dvao.data.build`, paper Sect. 3.1):

1. classify the full-resolution normalised volume and crop it to the TF's non-transparent box;
2. resize the crop to the model's grid ``N³`` and classify it there (the Preclassified input);
3. run the network (``[1, 1, N, N, N]`` tensors, plus the TF texture and point set for the explicit
   injection strategies);
4. resize the prediction back to the crop box and place it on the input's grid, with AO = 1
   (unoccluded) outside the box, where every voxel is transparent.

:class:`Predictor` keeps the model loaded and, for the explicit strategies, caches the encoder's
output: a TF edit that leaves the crop box unchanged re-runs only the TF extractor and the decoder
(the paper's argument for those strategies).
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dvao.errors import DvaoError
from dvao.tf import TEXELS, TransferFunction
from dvao.tf.crop import crop_to_tf
from dvao.volume import Volume, normalization_of, resize_trilinear

DEFAULT_MODEL = Path(__file__).with_name("models") / "default"
"""The model shipped with dvao (see its MODEL_CARD.md)."""


def resolve_model(model: str | Path) -> Path:
    """``"default"`` → the shipped model folder; anything else is a path (model folder, run, file)."""
    if str(model) == "default":
        if not (DEFAULT_MODEL / "model.safetensors").is_file():
            raise DvaoError(
                f"no default model is installed (expected {DEFAULT_MODEL}/model.safetensors); "
                "train one with `dvao train` and pass --model RUN"
            )
        return DEFAULT_MODEL
    path = Path(model)
    if not path.exists():
        raise DvaoError(f"{path}: no such model file or folder")
    return path


def resolve_device(device: str) -> str:
    """Check that ``device`` exists here ("cpu", "cuda", "cuda:N")."""
    import torch

    if device.startswith("cuda") and not torch.cuda.is_available():
        raise DvaoError("--device cuda was asked for, but PyTorch sees no CUDA GPU on this machine")
    if device != "cpu" and not device.startswith("cuda"):
        raise DvaoError(f"unknown device {device!r}; use cpu or cuda")
    return device


@dataclass
class Prediction:
    """A predicted AO volume with the facts of how it was made.

    Attributes:
        ao: float32 AO on the input's grid, in [0, 1], 1 = unoccluded.
        seconds: wall time of the network alone (extractor + encoder + decoder, or the cached part).
        box: the crop box on the input grid, or ``None`` when the TF is fully transparent.
        encoder_cached: True when the encoder's output was reused.
        info: model path and config, grid size, device, precision.
    """

    ao: np.ndarray
    seconds: float
    box: Any
    encoder_cached: bool = False
    info: dict[str, Any] = field(default_factory=dict)


class Predictor:
    """A loaded DVAO model that predicts AO volumes (state: the model and the encoder cache)."""

    def __init__(self, model: str | Path = "default", device: str = "cpu", precision: str = "bf16"):
        import torch

        from dvao.nn.inference import prepare_model
        from dvao.train.checkpoint import load_model

        if precision not in ("float32", "bf16", "fp16"):
            raise DvaoError(f"unknown precision {precision!r}; use float32, bf16 or fp16")
        self.device = resolve_device(device)
        self.path = resolve_model(model)
        model_, self.config, self.meta = load_model(self.path, device=self.device)
        # Mixed precision as in training (normalisation stays float32); the memory layout follows.
        self.model = prepare_model(model_, self.device, precision)
        self.precision = precision
        self._dtype = {"bf16": torch.bfloat16, "fp16": torch.float16}.get(precision)
        self._cache_key: tuple | None = None
        self._encoding = None

    @property
    def size(self) -> int:
        """The model's grid size N (inputs are N³)."""
        return int(self.config.size)

    def _autocast(self):
        import torch

        if self._dtype is None:
            return torch.autocast(torch.device(self.device).type, enabled=False)
        return torch.autocast(torch.device(self.device).type, dtype=self._dtype)

    def predict(self, volume: Volume, tf: TransferFunction) -> Prediction:
        """AO for a normalised ``volume`` and a normalised-space ``tf``, on the volume's grid."""
        import torch

        from dvao.nn.inference import prepare_inputs

        normalization_of(volume)  # refuses volumes that were never normalised
        info = {
            "model": str(self.path),
            "size": self.size,
            "device": self.device,
            "precision": self.precision,
            "injection": self.config.injection,
        }
        tfc = crop_to_tf(volume.data, tf, self.size)
        if tfc is None:
            return Prediction(np.ones(volume.shape, np.float32), 0.0, None, info=info)
        dev = torch.device(self.device)
        tensors = {
            "intensity": torch.from_numpy(tfc.intensity)[None, None],
            "opacity": torch.from_numpy(tfc.opacity)[None, None],
            "tf_texture": torch.from_numpy(tf.lookup_table(TEXELS))[None],
            "tf_points": torch.from_numpy(tf.opacity_points.astype(np.float32))[None],
            "tf_points_mask": torch.ones(1, len(tf.opacity_points), dtype=torch.bool),
        }
        inputs = prepare_inputs({k: tensors[k] for k in self.model.inputs}, dev, self.precision)
        # Strategies whose encoder reads the intensity alone (all but Preclassified) can reuse the
        # encoding while the volume and the crop box stay the same.
        cacheable = self.model.injection.encoder_input == "intensity"
        key = _fingerprint(tfc.intensity) if cacheable else None
        cached = cacheable and key == self._cache_key and self._encoding is not None
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)
        t0 = time.perf_counter()
        with torch.inference_mode(), self._autocast():
            if cacheable:
                if not cached:
                    source = self.model.injection.encoder_input
                    self._encoding = self.model.encode(**{source: inputs[source]})
                    self._cache_key = key
                tf_inputs = {k: inputs[k] for k in self.model.decode_inputs}
                out = self.model.decode(self._encoding, **tf_inputs)
            else:
                out = self.model(**inputs)
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)
        seconds = time.perf_counter() - t0
        pred = out[0, 0].float().cpu().numpy()
        (z0, z1), (y0, y1), (x0, x1) = tfc.box
        ao = np.ones(volume.shape, np.float32)
        ao[z0:z1, y0:y1, x0:x1] = np.clip(resize_trilinear(pred, (z1 - z0, y1 - y0, x1 - x0)), 0, 1)
        return Prediction(ao, seconds, tfc.box, encoder_cached=bool(cached), info=info)


def _fingerprint(array: np.ndarray) -> bytes:
    """A digest of the encoder's input: equal digests mean the cached encoding is valid."""
    import hashlib

    return hashlib.blake2b(np.ascontiguousarray(array).view(np.uint8), digest_size=16).digest()


@functools.lru_cache(maxsize=4)
def _predictor(model: str, device: str, precision: str) -> Predictor:
    return Predictor(model, device, precision)


def predict_ao(
    volume: Volume,
    tf: TransferFunction,
    model: str | Path = "default",
    device: str = "cpu",
    precision: str = "bf16",
) -> np.ndarray:
    """Predicted AO (float32, volume's grid, 1 = unoccluded); the model stays loaded between calls."""
    return _predictor(str(model), device, precision).predict(volume, tf).ao
