"""What one ``dvao view`` server shows: the open volume, its display and AO grids, and AO jobs.

*Display grid.* The intensity texture is the normalised volume, resized (trilinear, same box) when
an axis is longer than ``max_display`` voxels.

*AO grid.* AO is computed on the volume resized so that its longest physical axis has at most
``max_ao`` voxels (default 256) and its voxels are near-cubic in mm, never finer than the scan's
(:func:`dvao.volume.grid.extent_grid_shape`: a 46 × 512 × 512 CT at 3 × 0.84 × 0.84 mm gets
46 × 256 × 256, and 21 × 64 × 64 at ``max_ao = 64``), on the same world box, following the ground-truth spec's rules for other
resolutions: the world unit and the ray length stay those of the original volume (``unit`` =
min original spacing, ``diagonal`` = original box diagonal), and the ground truth's step grows to
half an AO-grid voxel with opacity correction. The UI says when the AO grid is reduced.

*Preview grid.* Where the AO grid is larger than ``preview_ao`` (default 64), each edit's mode
runs on that coarser grid first (:data:`dvao.viewer.jobs.PREVIEW` stages), then on the AO grid.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dvao.errors import DvaoError
from dvao.nn.precision import DEFAULT_PRECISION
from dvao.samples import SAMPLE_VOLUME
from dvao.tf.transfer_function import TransferFunction
from dvao.viewer import protocol
from dvao.viewer.jobs import AOJobs, Unavailable
from dvao.volume.resample import resize_trilinear
from dvao.volume.volume import Volume, normalize

SAMPLE = SAMPLE_VOLUME


@dataclass(frozen=True)
class SessionConfig:
    """Settings of a viewer session."""

    max_ao: int = 256
    """Longest axis of the AO grid, in voxels (never finer than the scan): the grid the final AO
    of every edit lives on."""
    preview_ao: int = 64
    """Longest axis of the preview grid: where the AO grid is finer, each edit's mode runs here
    first and is replaced by the AO grid's answer; 0 = no preview."""
    max_display: int = 256
    """Longest axis of the intensity texture, in voxels."""
    lao_preset: str = "lao-32"
    """LAO settings (``dvao.ao.LAO_PRESETS``) used by the LAO mode."""
    gt_rays: int = 512
    """Rays of the ground truth computed in the background."""
    window: tuple[float, float] | None = None
    """Intensity window ``(low, high)`` in data values; None = min-max."""
    model: str = "default"
    """The DVAO mode's model (``dvao:MODEL`` of :func:`dvao.infer.ambient_occlusion`): ``"default"``
    or a model folder, run or file."""
    precision: str = DEFAULT_PRECISION
    """Learned-AO precision (:data:`dvao.nn.precision.PRECISIONS`); ``auto``, the one default of
    every learned method, is bf16 on a CPU with AMX or a GPU with bf16 and float32 elsewhere."""
    device: str = "cpu"
    """Where AO and DVAO run: ``cpu`` or ``cuda``."""
    confidence: bool = False
    """The learned AO of the AO grid also reports its confidence (a second pass on an independent
    hint, :meth:`dvao.infer.denoiser.Denoiser.confidence`: about twice its time); an untrusted
    AO's event says so, and ``auto`` then shows MC-64's instead."""
    start_mode: str = "auto"
    """The AO mode a page starts in (:data:`dvao.viewer.protocol.AO_MODES`): ``auto`` (the quality benchmark's pick)
    computes AO for the first TF without a click; ``none`` starts with AO off."""


def fit_shape(shape: tuple[int, int, int], longest: int) -> tuple[int, int, int]:
    """``shape`` scaled down (never up) so that no axis exceeds ``longest``; at least 2 per axis."""
    factor = min(1.0, longest / max(shape))
    return tuple(max(2, round(n * factor)) for n in shape)  # type: ignore[return-value]


AO_GRID_RANGE = (8, 1024)
"""Least and largest AO grid (longest axis, voxels) that the page may ask for."""
GT_RAYS_RANGE = (16, 4096)
"""Least and most ground-truth rays that the page may ask for."""


class Session:
    """The open volume with everything derived from it; replaced whole when another volume opens
    or its settings (intensity window, AO grid, ground-truth rays, LAO preset) change.

    ``volume`` may be the data as read (it is normalised with ``config.window`` and kept, so that
    the window can change later) or already normalised (then the window is fixed). ``kept_tf`` is
    a TF in data space (``data_range`` set) that the page carries over a settings change.
    """

    def __init__(
        self,
        volume: Volume,
        name: str,
        config: SessionConfig = SessionConfig(),
        kept_tf: TransferFunction | None = None,
    ) -> None:
        self.source: Volume | None = None  # the data as read, when the window may change
        if "normalization" not in volume.meta:
            self.source = volume
            volume = normalize(volume, config.window)
        self.volume = volume
        self.name = name
        self.config = config
        self.kept_tf = kept_tf
        self._value_range: tuple[float, float] | None = None
        display_shape = fit_shape(volume.shape, config.max_display)
        self.display = resize_trilinear(volume.data, display_shape)
        # The AO grid: the volume itself, or resampled (same box) when its longest axis is longer.
        from dvao.volume.grid import resample_to_grid

        reduce = max(volume.shape) > config.max_ao
        self.ao_volume = (
            resample_to_grid(volume, config.max_ao, by_extent=True) if reduce else volume
        )
        self.reduced = self.ao_volume.shape != volume.shape
        # The preview grid: a coarser one, when the AO grid is larger than it.
        preview = 0 < config.preview_ao < max(self.ao_volume.shape)
        self.preview_volume = (
            resample_to_grid(volume, config.preview_ao, by_extent=True) if preview else None
        )
        self.unit = min(volume.spacing)
        self.diagonal = float(math.sqrt(sum(e * e for e in volume.extent_mm)))
        self.histogram = protocol.histogram(volume.data)
        self._auto: tuple[str, str] | None = None  # auto_method's choice, made once
        self._first_tf: TransferFunction | None = None  # first_tf's choice, made once
        self.jobs = AOJobs(self.compute_ao, reduced=self.reduced, preview=preview)

    @classmethod
    def open(cls, path: str | Path | None, config: SessionConfig = SessionConfig()) -> Session:
        """Open ``path`` (None = the built-in sample)."""
        path = Path(path) if path is not None else SAMPLE
        if not path.exists():
            raise DvaoError(f"no such volume: {path}")
        from dvao.volume.io import read_volume

        return cls(read_volume(path), path.name, config)

    @classmethod
    def from_upload(
        cls, body: bytes, filename: str, config: SessionConfig = SessionConfig()
    ) -> Session:
        """Open an uploaded single-file volume; the file's suffixes choose the reader."""
        suffix = "".join(Path(filename).suffixes)[-16:]
        if not suffix or not all(c.isalnum() or c == "." for c in suffix):
            raise DvaoError(f"cannot tell the format of {filename!r}: name it with its extension")
        folder = Path(tempfile.mkdtemp(prefix="dvao-upload-"))
        try:
            path = folder / f"upload{suffix}"
            path.write_bytes(body)
            from dvao.volume.io import read_volume

            volume = read_volume(path)
        finally:
            shutil.rmtree(folder, ignore_errors=True)
        return cls(volume, Path(filename).name[:200], config)

    def close(self) -> None:
        self.jobs.close()

    def with_settings(
        self,
        *,
        window: Sequence[float] | None | str = "keep",
        max_ao: int | None = None,
        gt_rays: int | None = None,
        lao_preset: str | None = None,
        tf: TransferFunction | None = None,
    ) -> Session:
        """This volume with other settings (None / ``"keep"``: unchanged; ``window=None``: the
        volume's min–max). ``tf``, normalised on this session's window, is carried over in data
        values: the next page TF (:meth:`page_tf`) is it on the new window."""
        from dvao.ao import LAO_PRESETS

        changes: dict[str, Any] = {}
        if window != "keep":  # its values are checked by normalize, in the new session
            if self.source is None:
                raise DvaoError("this volume came normalised; its intensity window cannot change")
            changes["window"] = None if window is None else tuple(float(w) for w in window)
        if max_ao is not None:
            lo, hi = AO_GRID_RANGE
            if not lo <= int(max_ao) <= hi:
                raise DvaoError(f"the AO grid must be {lo} … {hi} voxels, got {max_ao}")
            changes["max_ao"] = int(max_ao)
        if gt_rays is not None:
            lo, hi = GT_RAYS_RANGE
            if not lo <= int(gt_rays) <= hi:
                raise DvaoError(f"the ground truth needs {lo} … {hi} rays, got {gt_rays}")
            changes["gt_rays"] = int(gt_rays)
        if lao_preset is not None:
            if lao_preset not in LAO_PRESETS:
                raise DvaoError(
                    f"no LAO preset {lao_preset!r}; one of {', '.join(sorted(LAO_PRESETS))}"
                )
            changes["lao_preset"] = lao_preset
        config = dataclasses.replace(self.config, **changes)
        kept = self.in_data_values(tf) if tf is not None else None
        base = self.source if self.source is not None else self.volume
        return Session(base, self.name, config, kept_tf=kept)

    def page_tf(self, given: TransferFunction | None = None) -> TransferFunction:
        """The TF a page opens with: the one carried over a settings change, else ``given``
        (``--tf``), else :meth:`first_tf`; on this volume's normalisation."""
        return self.normalized_tf(self.kept_tf or given or self.first_tf())

    # ------------------------------------------------------------------ TFs
    def in_data_values(self, tf: TransferFunction) -> TransferFunction:
        """A TF on this volume's normalisation, said in data values (``data_range`` = the
        normalisation's low … high), so that another window or a data-space file format can
        re-express it; unchanged for a constant volume (no range to say it in)."""
        norm = self.volume.meta.get("normalization") or {}
        if not norm.get("high", 0) > norm.get("low", 0):
            return tf
        return dataclasses.replace(tf, data_range=(float(norm["low"]), float(norm["high"])))

    def normalized_tf(self, tf: TransferFunction) -> TransferFunction:
        """A TF in data space (``data_range`` set) re-expressed on this volume's normalisation."""
        from dvao.tf.space import tf_on_volume

        return tf_on_volume(tf, self.volume)

    def first_tf(self) -> TransferFunction:
        """The TF this volume opens with when the user gave none: chosen from its data range and
        histogram (:func:`dvao.tf.first.first_tf`: ``ct-bone`` for CT in HU, else a ramp over the
        brightest tenth of the voxels), so that every volume opens showing structure."""
        if self._first_tf is None:
            from dvao.tf.first import first_tf

            self._first_tf = first_tf(self.volume)
        return self._first_tf

    def info(self) -> dict[str, Any]:
        from dvao.ao import LAO_PRESETS
        from dvao.tf.first import looks_like_hu

        norm = self.volume.meta.get("normalization", {})
        return {
            "name": self.name,
            "shape": list(self.volume.shape),
            "spacing": list(self.volume.spacing),
            "display_shape": list(self.display.shape),
            "ao_shape": list(self.ao_volume.shape),
            "ao_reduced": self.reduced,
            "preview_shape": (
                list(self.preview_volume.shape) if self.preview_volume is not None else None
            ),
            "normalization": {k: norm.get(k) for k in ("rule", "low", "high")},
            # The unit of the data values (the TF editor's x axis): "HU" when the data range
            # looks like a CT in Hounsfield units (the first-TF rule), else unknown (None).
            "data_unit": "HU" if looks_like_hu(self.volume) else None,
            "methods": available_methods(self.config.model),
            "auto": dict(zip(("method", "why"), self.auto_method())),
            "gt_rays": self.config.gt_rays,
            "lao": self.config.lao_preset,
            "lao_presets": sorted(LAO_PRESETS),
            "ao_grid": self.config.max_ao,
            "window": list(self.config.window) if self.config.window else None,
            "value_range": [float(v) for v in self.value_range()],
            "can_window": self.source is not None,
            "start_mode": self.start_mode(),
        }

    def value_range(self) -> tuple[float, float]:
        """The data's own min and max (the full-range window)."""
        if self._value_range is None:
            if self.source is not None:
                data = self.source.data
                known = self.source.meta.get("value_range")  # the readers record it
                low, high = known if known else (np.min(data), np.max(data))
                self._value_range = (float(low), float(high))
            else:
                norm = self.volume.meta["normalization"]
                self._value_range = (float(norm["low"]), float(norm["high"]))
        return self._value_range

    def start_mode(self) -> str:
        """The mode a page starts in: the configured one where it can run here, else ``auto``."""
        mode = self.config.start_mode
        return mode if available_methods(self.config.model).get(mode) == "ok" else "auto"

    # ------------------------------------------------------------------- AO
    def auto_method(self) -> tuple[str, str]:
        """``(method, why)`` of the ``auto`` mode: the committed benchmark's pick for the AO grid
        (:func:`dvao.infer.choose_method`); Monte Carlo with 32 rays when there is no benchmark.
        Chosen once per session (the AO grid does not change), not on every edit."""
        if self._auto is None:
            from dvao.infer import choose_method

            try:
                self._auto = choose_method(self.ao_volume.shape)
            except DvaoError as exc:
                self._auto = ("mc-32", f"auto: mc-32 ({exc})")
        return self._auto

    def front_door_method(self, mode: str):
        """The :class:`dvao.infer.Method` behind a viewer AO mode (``auto``, ``lao``, ``mc``,
        ``dvao``)."""
        from dvao.ao import LAO_PRESETS
        from dvao.infer import Method, parse_method

        if mode == "auto":
            m = parse_method(self.auto_method()[0])
            if m.family == "dvao" and m.model in (None, "default"):
                return Method("dvao", model=self.config.model)
            return m
        if mode == "dvao":
            return Method("dvao", model=self.config.model)
        if mode == "lao":
            return Method("lao", rays=LAO_PRESETS[self.config.lao_preset].rays)
        if mode == "mc":
            return Method("mc", rays=self.config.gt_rays)
        raise DvaoError(f"unknown AO method {mode!r}")

    def compute_ao(self, method: str, tf: TransferFunction, cancel, progress=False):
        """AO for ``tf`` in viewer mode ``method`` (a job stage: ``MODE`` on the AO grid,
        ``MODE/preview`` on the preview grid), through the one front door;
        ``progress(done, total)`` hears the kernel's progress (:mod:`dvao.viewer.jobs`). With
        ``config.confidence`` a learned AO of the AO grid comes as ``(AO, info)``: its confidence
        and a note when it is not trusted (:data:`dvao.viewer.jobs.Compute`)."""
        from dvao.infer import ambient_occlusion
        from dvao.viewer.jobs import stage_mode

        method, preview = stage_mode(method)
        grid = (
            self.preview_volume if preview and self.preview_volume is not None else self.ao_volume
        )
        m = self.front_door_method(method)
        kw: dict[str, Any] = {"cancel": cancel, "progress": progress, "device": self.config.device}
        if m.family == "dvao":
            from dvao.infer import AUTO_FALLBACK, has_confidence

            try:
                confidence = self.config.confidence and not preview and has_confidence(m)
                fallback = AUTO_FALLBACK if method == "auto" else None
                r = ambient_occlusion(
                    grid, tf, m, precision=self.config.precision, confidence=confidence,
                    fallback=fallback, **kw,
                )  # fmt: skip
            except DvaoError as exc:
                raise Unavailable(f"no model installed: {exc}") from None
            c = r.record.get("confidence")
            if c is None:
                return r.ao
            note = "" if c["trusted"] else (
                f" · the learned AO is not trusted here (disagreement {c['disagreement']:.3f} > "
                f"{c['threshold']})" + (f": {AUTO_FALLBACK} shown" if "fallback" in r.record else "")
            )  # fmt: skip
            shown = AUTO_FALLBACK if "fallback" in r.record else None
            return r.ao, {"confidence": {**c, "fallback": shown}, "note": note}
        step = None
        if grid.shape != self.volume.shape:
            voxel = min(grid.spacing) / self.unit  # AO-grid voxel in world units
            step = max(0.5, 0.5 * voxel)
        return ambient_occlusion(
            grid, tf, m, step=step, unit=self.unit, diagonal=self.diagonal, **kw
        ).ao


def available_methods(model: str = "default") -> dict[str, str]:
    """Each AO mode → ``"ok"`` or why it cannot run here."""
    from dvao.infer import resolve_model

    try:
        resolve_model(model)
        dvao_ok = "ok"
    except DvaoError as exc:
        dvao_ok = f"no model installed: {exc}"
    from dvao.viewer.protocol import AO_MODES

    return {mode: dvao_ok if mode == "dvao" else "ok" for mode in AO_MODES}


# ---------------------------------------------------------------------- TF files and generators
EXPORT_FORMATS = {"json": ".json", "paraview": "-paraview.json", "itf": ".itf"}
"""Export formats → file name ending (``json`` is dvao's native ParaView-compatible JSON; the
ParaView export gets its own name, so that saving both keeps both)."""


def default_tf() -> TransferFunction:
    """The TF shown before the user picks one: a soft ramp over the upper intensities."""
    return TransferFunction(
        np.array([[0.0, 0.0], [0.35, 0.0], [0.7, 0.6], [1.0, 0.9]]),
        np.array([[0.0, 0.9, 0.6, 0.4], [0.5, 0.95, 0.85, 0.7], [1.0, 1.0, 1.0, 1.0]]),
        name="default",
    )


def preset_names() -> list[str]:
    from dvao.tf.presets import PRESETS

    return sorted(PRESETS)


def preset_tf(name: str) -> TransferFunction:
    from dvao.tf.presets import preset

    return preset(name)


def random_tf(intensity: np.ndarray, seed: int, variant: str = "paper") -> TransferFunction:
    from dvao.tf.random import random_transfer_function

    return random_transfer_function(intensity, seed, variant=variant)


def _tf_source(filename: str) -> str:
    """``tf`` plus the file's suffixes (which choose the format), refusing a name without one."""
    name = Path(filename).name
    suffix = "".join(Path(name).suffixes)[-16:]
    if not suffix or not all(c.isalnum() or c == "." for c in suffix):
        raise DvaoError(f"cannot tell the format of {filename!r}: name it with its extension")
    return f"tf{suffix}"


def read_tf_bytes(body: bytes, filename: str, name: str | None = None) -> TransferFunction:
    """Parse an uploaded TF file with :func:`dvao.tf.formats.loads_tf` (suffix chooses the format;
    ``name`` picks a preset of a list)."""
    from dvao.tf.formats import format_for_path, loads_tf

    source = _tf_source(filename)
    return loads_tf(body, format_for_path(source), source=source, name=name)


def read_colors_bytes(body: bytes, filename: str, name: str | None = None):
    """The colour map of an uploaded file (:func:`dvao.tf.formats.loads_colors`)."""
    from dvao.tf.formats import format_for_path, loads_colors

    source = _tf_source(filename)
    return loads_colors(body, format_for_path(source), source=source, name=name)


def tf_file_presets(body: bytes, filename: str):
    """The presets of an uploaded preset list (:func:`dvao.tf.formats.preset_entries`)."""
    from dvao.tf.formats import format_for_path, preset_entries

    source = _tf_source(filename)
    return preset_entries(body, format_for_path(source), source=source)


def write_tf_bytes(tf: TransferFunction, fmt: str) -> tuple[bytes, str]:
    """The TF serialised by :func:`dvao.tf.formats.dumps_tf` in ``fmt`` → (file bytes, file name)."""
    from dvao.tf.formats import dumps_tf, format_for_path

    suffix = EXPORT_FORMATS[fmt]
    stem = "".join(c if c.isalnum() or c in "-_" else "_" for c in (tf.name or "tf"))[:60] or "tf"
    filename = f"{stem}{suffix}"
    written = "paraview" if fmt == "paraview" else format_for_path(filename, writing=True)
    return dumps_tf(tf, written).encode("utf-8"), filename
