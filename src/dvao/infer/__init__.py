"""Orchestration of AO: one front door for every method (:func:`ambient_occlusion`), and the
learned models behind it.

- :mod:`dvao.infer.methods`: the method names (:func:`parse_method`) and what they mean;
- :mod:`dvao.infer.paper`: the paper's network (:class:`Predictor`);
- :mod:`dvao.infer.denoiser`: the AO denoiser (:class:`Denoiser`);
- :mod:`dvao.infer.auto`: ``--method auto`` from the committed benchmark (:func:`choose_method`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from dvao.errors import DvaoError
from dvao.infer.auto import AUTO_FALLBACK, AUTO_MIN_SSIM, FRONT_FILE, choose_method
from dvao.infer.denoiser import (
    DEFAULT_BRICK,
    Denoiser,
    _denoiser,
    check_brick,
    confidence_refusal,
)
from dvao.infer.methods import (
    MAX_WORK,
    METHOD_HELP,
    Method,
    check_work,
    filter_of,
    march_method,
    parse_method,
    resolve_device,
    settings_for,
)
from dvao.infer.paper import Prediction, Predictor, _predictor
from dvao.models import resolve_model
from dvao.nn.precision import DEFAULT_PRECISION, PRECISIONS
from dvao.tf import TEXELS, TransferFunction
from dvao.volume import Volume, normalization_of

__all__ = [
    "AOResult",
    "AUTO_FALLBACK",
    "AUTO_MIN_SSIM",
    "DEFAULT_BRICK",
    "DEFAULT_PRECISION",
    "FRONT_FILE",
    "MAX_WORK",
    "METHOD_HELP",
    "PRECISIONS",
    "Denoiser",
    "Method",
    "Prediction",
    "Predictor",
    "ambient_occlusion",
    "check_brick",
    "check_work",
    "choose_method",
    "has_confidence",
    "march_method",
    "parse_method",
    "resolve_device",
    "resolve_model",
    "settings_for",
]


@dataclass
class AOResult:
    """An AO volume on the input's grid with the record of how it was made."""

    ao: np.ndarray
    """float32 ``[z, y, x]`` in ``[0, 1]``, 1 = unoccluded."""
    record: dict[str, Any]
    """``method``, ``rays``, ``device``, ``shape``, ``grid``, ``seconds`` (all compute from the
    loaded volume and TF to the AO on the volume's grid; no file I/O, no model loading),
    ``settings`` and, for learned methods, ``model`` and ``precision``."""


def has_confidence(method: str | Method) -> bool:
    """Whether ``method`` can report a confidence (``ambient_occlusion(..., confidence=True)``):
    an AO denoiser whose hint is marched on the volume's own grid."""
    from dvao.models import DENOISER, model_kind
    from dvao.models.folder import read_json_object

    m = parse_method(method) if not isinstance(method, Method) else method
    if m.family != "dvao":
        return False
    path = resolve_model(m.model or "default")
    if model_kind(path) != DENOISER:
        return False
    coarsen = read_json_object(path / "config.json").get("model", {}).get("hint_coarsen", 1)
    return confidence_refusal(path, coarsen) is None


def ambient_occlusion(
    volume: Volume,
    tf: TransferFunction,
    method: str | Method = "dvao",
    *,
    rays: int | None = None,
    step: float | None = None,
    device: str = "cpu",
    precision: str = DEFAULT_PRECISION,
    progress=False,
    cancel=None,
    unit: float | None = None,
    diagonal: float | None = None,
    brick: int = DEFAULT_BRICK,
    engine: str = "local",
    address: str | None = None,
    allow_slow: bool = False,
    runtime: str = "torch",
    confidence: bool = False,
    fallback: str | None = None,
    coarsen: int = 1,
) -> AOResult:
    """AO of a normalised ``volume`` under a normalised-space ``tf`` by any method (default: the
    learned AO, :data:`dvao.models.DEFAULT_MODEL`).

    ``unit`` and ``diagonal`` (mm) let Monte Carlo and LAO on a reduced grid keep the world
    units of the volume it was reduced from (:func:`dvao.ao.ray_geometry`); learned methods
    always work on the grid they are given, as a scan in its own right. ``brick``: the largest brick edge
    (voxels, halo included) of the denoiser's network (:meth:`Denoiser.__call__`): memory is
    one brick's, the result the same; ``allow_slow``: Monte Carlo and LAO above
    :data:`MAX_WORK` samples run instead of being refused (:func:`check_work`); ``engine="dask"`` runs those bricks on the Dask
    scheduler at ``address`` (:meth:`Denoiser.__call__`). ``runtime``: where the denoiser's
    network runs (:data:`dvao.nn.onnx.RUNTIMES`: PyTorch, or onnxruntime on the model's exported
    ``model.onnx``, the same result to :data:`dvao.nn.onnx.EXPORT_TOLERANCE`). ``confidence``:
    the denoiser runs a second time on an independent hint and the record's ``confidence`` says
    how far to trust its AO (:meth:`Denoiser.confidence`); an untrusted learned AO is then
    replaced by the AO of method ``fallback`` when one is given (``method="auto"``:
    :data:`AUTO_FALLBACK`), the record saying so. ``coarsen`` (1, 2 or 4): the denoiser or Monte
    Carlo (``mc-N``) works on the grid that many times coarser, each block of voxels averaged,
    then classified, the rays in the volume's own units, and the AO is read back on the volume's
    grid trilinearly (:mod:`dvao.ao.coarse`; :meth:`Denoiser.run`); the record says ``coarsen``.

    >>> import numpy as np
    >>> from dvao.volume import Volume, normalize
    >>> from dvao.tf import preset
    >>> v = normalize(Volume(np.random.default_rng(0).random((16, 16, 16), np.float32)))
    >>> r = ambient_occlusion(v, preset("ramp"), "mc-8")
    >>> r.ao.shape, r.record["method"], r.record["rays"]
    ((16, 16, 16), 'mc-8', 8)
    """
    chosen = None
    if method == "auto":
        method, chosen = choose_method(volume.shape)
        fallback = fallback or AUTO_FALLBACK
    m = parse_method(method, rays) if not isinstance(method, Method) else method
    normalization_of(volume)
    record: dict[str, Any] = {
        "method": m.name,
        "rays": m.rays,
        "device": device,
        "shape": list(volume.shape),
        "grid": int(max(volume.shape)),
    }
    if chosen is not None:
        record["auto"] = chosen
    if engine not in ("local", "dask"):
        raise DvaoError(f"unknown engine {engine!r}; use local or dask")
    if confidence and m.family != "dvao":
        raise DvaoError(f"--confidence is the learned AO's; {m.name} is not learned")
    from dvao.ao.coarse import check_coarsen

    coarsen = check_coarsen(coarsen)
    if coarsen > 1:
        if confidence:
            raise DvaoError("--confidence needs the learned AO on the volume's own grid")
        if m.family == "lao" or m.filter:
            raise DvaoError(f"{m.name} runs on the volume's own grid only (coarsen 1)")
        if unit is not None or diagonal is not None:
            raise DvaoError("a coarser AO grid keeps the volume's own units: give no unit")
        record["coarsen"] = coarsen
    if m.family == "dvao":
        if step is not None:
            raise DvaoError("--step does not apply to a learned method")
        path = resolve_model(m.model or "default")
        from dvao.models import DENOISER, model_kind

        kind = model_kind(path)
        if confidence and kind != DENOISER:
            raise DvaoError(f"--confidence is the AO denoiser's; {path} is {kind}")
        if kind != DENOISER and coarsen > 1:
            raise DvaoError(f"{path} predicts on its own grid; coarsen applies to the denoiser")
        if kind == DENOISER:
            net = _denoiser(str(path), device, precision, runtime)
            if confidence:
                net.check_confidence()  # before any work
            hint = np.empty(volume.shape, np.float32) if confidence else None
            kw = dict(cancel=cancel, brick=brick, engine=engine, address=address)
            t0 = time.perf_counter()
            ao = net(volume, tf, progress=progress, hint=hint, coarsen=coarsen, **kw)
            seconds = time.perf_counter() - t0
            record.update(rays=net.hint_rays, model_config=net.model.config.to_dict())
            record["runtime"] = net.runtime
            if confidence:
                record["confidence"] = net.confidence(volume, tf, ao, hint, **kw)
                if fallback is not None and not record["confidence"]["trusted"]:
                    c = record["confidence"]
                    why = (
                        f"{m.name} not trusted here (disagreement {c['disagreement']:.3f} > "
                        f"{c['threshold']}): {fallback} instead"
                    )
                    other = ambient_occlusion(
                        volume, tf, fallback, device=device, progress=progress, cancel=cancel,
                        allow_slow=allow_slow,
                    )  # fmt: skip
                    other.record.update(fallback=why, confidence=c)
                    if chosen is not None:
                        other.record["auto"] = chosen
                    other.record["seconds"] += seconds + c["seconds"]
                    return other
        else:
            if runtime != "torch":
                raise DvaoError(f"the {runtime} runtime runs the AO denoiser; {path} is {kind}")
            if engine != "local":
                raise DvaoError("the dask engine runs the denoiser's bricks; use it with dvao")
            pred = net = _predictor(str(path), device, precision)
            t0 = time.perf_counter()
            p = pred.predict(volume, tf)
            seconds = time.perf_counter() - t0
            ao = p.ao
            record.update(grid=pred.size, network_seconds=p.seconds, box=p.box)
            record.update(model_config=pred.config.to_dict(), injection=pred.config.injection)
        record.update(model=str(path), kind=kind, precision=net.precision, seconds=seconds)
        return AOResult(ao, record)
    if runtime != "torch":
        raise DvaoError(f"the {runtime} runtime runs learned methods; {m.name} is not one")
    if engine != "local":
        raise DvaoError("the dask engine runs the learned AO's bricks; use it with dvao")

    from dvao.ao.coarse import monte_carlo_ao_coarse

    settings = settings_for(m, step)
    _, warning = check_work(
        volume.shape,
        volume.spacing,
        settings,
        unit=unit,
        diagonal=diagonal,
        coarsen=coarsen,
        allow_slow=allow_slow,
        explicit_step=step is not None or m.step is not None,
    )
    if warning is not None:
        import warnings

        warnings.warn(warning, stacklevel=2)
    t0 = time.perf_counter()
    lut = tf.lookup_table(TEXELS)
    if coarsen > 1:
        ao = monte_carlo_ao_coarse(
            volume.data, lut, volume.spacing, settings, coarsen, device=device, cancel=cancel
        )
    else:
        kw = dict(device=device, progress=progress, cancel=cancel, unit=unit, diagonal=diagonal)
        ao = march_method(m, volume.data, lut, volume.spacing, settings, **kw)
    if m.filter:
        record["filter"] = filter_of(m)
    record.update(seconds=time.perf_counter() - t0, settings=settings.to_dict())
    return AOResult(ao, record)
