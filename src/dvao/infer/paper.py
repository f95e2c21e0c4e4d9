"""The paper's network (DVAO) behind the front door: :class:`Predictor`.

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

from dvao.infer.methods import resolve_device
from dvao.models import resolve_model
from dvao.nn.precision import DEFAULT_PRECISION
from dvao.tf import TEXELS, TransferFunction
from dvao.tf.crop import crop_to_tf
from dvao.volume import Volume, normalization_of, resize_trilinear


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

    def __init__(
        self, model: str | Path = "paper", device: str = "cpu", precision: str = DEFAULT_PRECISION
    ):
        from dvao.models import PAPER, load
        from dvao.nn.inference import prepare_model
        from dvao.nn.precision import resolve_precision

        self.device = resolve_device(device)
        precision = resolve_precision(precision, self.device)  # once: "auto" becomes concrete
        self.path = resolve_model(model)
        loaded = load(self.path, self.device, PAPER, "the paper's network predictor")
        model_, self.config, self.meta = loaded.network, loaded.config, loaded.doc
        # Mixed precision as in training (normalisation stays float32); the memory layout follows.
        self.model = prepare_model(model_, self.device, precision)
        self.precision = precision
        self._cache_key: tuple | None = None
        self._encoding = None

    @property
    def size(self) -> int:
        """The model's grid size N (inputs are N³)."""
        return int(self.config.size)

    def _autocast(self):
        from dvao.nn.precision import autocast

        return autocast(self.device, self.precision)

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
