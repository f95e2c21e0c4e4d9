"""Orchestration of AO: one front door for every method (:func:`ambient_occlusion`), and the
learned models behind it (:class:`Predictor` for the paper's network, :class:`Denoiser` for the
AO denoiser).

The paper's network (DVAO, :class:`Predictor`):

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
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dvao.errors import DvaoError
from dvao.models import resolve_model
from dvao.nn.precision import DEFAULT_PRECISION, PRECISIONS  # noqa: F401 (the CLI reads both here)
from dvao.tf import TEXELS, TransferFunction
from dvao.tf.crop import crop_to_tf
from dvao.volume import Volume, normalization_of, resize_trilinear


def resolve_device(device: str) -> str:
    """``device`` when a network can run there: a device that this machine has
    (:func:`dvao.ao.devices.check_device`), but the AO marcher's own ``torch-cpu``."""
    from dvao.ao.devices import check_device

    if device == "torch-cpu":
        raise DvaoError("torch-cpu names an AO marcher; a network runs on cpu, cuda or cuda:N")
    return check_device(device)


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
        from dvao.models.folder import load_model
        from dvao.nn.inference import prepare_model
        from dvao.nn.precision import resolve_precision

        self.device = resolve_device(device)
        precision = resolve_precision(precision, self.device)  # once: "auto" becomes concrete
        self.path = resolve_model(model)
        model_, self.config, self.meta = load_model(self.path, device=self.device)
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


# --- the AO denoiser ------------------------------------------------------------------------------


HINT_NS = 0.76
"""Estimated nanoseconds per ray sample of the hint (MC-16@1 at 256³ in 9.2 s; BENCHMARKS.md,
"Learned AO at scale"): only the progress fractions use it."""
NETWORK_NS = 800.0
"""Estimated nanoseconds per voxel of the denoiser's float32 forward pass on the CPU (13.6 s at
256³ there): only the progress fractions use it."""

DEFAULT_BRICK = 256
"""Largest brick edge (voxels, halo included) of the learned AO's network; larger volumes run in
bricks. In float32 on the CPU one piece takes about 220 bytes per voxel (BENCHMARKS.md, "Learned
AO at scale"), so a 256³ brick about 3.7 GB."""


def check_brick(brick: int) -> int:
    """``brick`` when it is a usable brick edge, else a one-line :class:`DvaoError`."""
    if isinstance(brick, bool) or not isinstance(brick, int) or not 16 <= brick <= 4096:
        raise DvaoError(
            f"the brick edge must be a whole number of voxels in 16…4096, got {brick!r}"
        )
    return brick


class Denoiser:
    """A loaded AO denoiser (:mod:`dvao.nn.denoiser`): few-ray Monte Carlo, then the network."""

    def __init__(
        self,
        model: str | Path = "default",
        device: str = "cpu",
        precision: str = DEFAULT_PRECISION,
        runtime: str = "torch",
    ):
        from dvao.models import load_denoiser
        from dvao.nn.inference import keep_freed_memory
        from dvao.nn.onnx import ONNX_FILE, OnnxNetwork, check_onnx_matches, parse_runtime
        from dvao.nn.precision import parse_precision, resolve_precision

        self.device = resolve_device(device)
        self.runtime = parse_runtime(runtime)
        self.onnx = None
        if self.runtime == "onnxruntime":
            if self.device != "cpu":
                raise DvaoError("the onnxruntime runtime runs on the CPU; use --device cpu")
            if parse_precision(precision) not in ("auto", "float32"):
                raise DvaoError("the onnxruntime runtime runs float32; use --precision float32")
            precision = "float32"
        precision = resolve_precision(precision, self.device)  # once: "auto" becomes concrete
        self.path = resolve_model(model)
        self.model, self.doc = load_denoiser(self.path, device=self.device)
        if self.runtime == "onnxruntime":
            graph = Path(self.path) / ONNX_FILE
            if not graph.is_file():
                raise DvaoError(
                    f"{self.path} has no {ONNX_FILE}: make it with `dvao model export "
                    f"{self.path} --onnx {graph}`"
                )
            check_onnx_matches(graph, Path(self.path) / "model.safetensors")
            self.onnx = OnnxNetwork(graph)
        from dvao.nn.inference import use_channels_last

        self.channels_last = use_channels_last(precision, self.device, "denoiser")
        if self.channels_last:
            import torch

            self.model = self.model.to(memory_format=torch.channels_last_3d)
        if self.device == "cpu":
            from dvao.ao.numba_backend import start_thread_pool

            keep_freed_memory()
            start_thread_pool()  # the same float32 bits in every process (its docstring)
        self.precision = precision
        self.hint_rays = self.model.config.hint_rays
        self.hint_step = self.model.config.hint_step
        self.hint_coarsen = self.model.config.hint_coarsen

    def __call__(
        self,
        volume: Volume,
        tf: TransferFunction,
        progress=False,
        cancel=None,
        brick: int = DEFAULT_BRICK,
        engine: str = "local",
        address: str | None = None,
    ) -> np.ndarray:
        """AO on ``volume``'s grid (normalised volume, normalised-space TF): :meth:`run` with the
        volume, the hint and the output in memory."""
        data = volume.data
        out = np.empty(volume.shape, np.float32)
        hint = np.empty(volume.shape, np.float32) if self.hint_coarsen == 1 else None
        return self.run(
            lambda slices: data[slices],
            volume.shape,
            volume.spacing,
            tf,
            out,
            hint,
            progress=progress,
            cancel=cancel,
            brick=brick,
            engine=engine,
            address=address,
        )

    def run(
        self,
        read,
        shape: tuple[int, int, int],
        spacing: tuple[float, float, float],
        tf: TransferFunction,
        out,
        hint,
        *,
        progress=False,
        cancel=None,
        brick: int = DEFAULT_BRICK,
        engine: str = "local",
        address: str | None = None,
        journal=None,
        slab: int | None = None,
    ):
        """AO of a volume read box by box, into ``out``.

        ``read(slices)`` gives the normalised intensities of a box; ``out`` and ``hint`` take
        slice assignment (NumPy arrays, memory maps, zarr arrays). The hint is marched slab by
        slab (:func:`dvao.ao.monte_carlo_ao_in_slabs`: each slab reads the rays' reach beyond
        it, and the values are the whole grid's); a model whose hint is marched on a coarser
        grid (``hint_coarsen``, :mod:`dvao.ao.coarse`) reads the volume slab by slab to average
        it, holds only the coarse grid and reads each brick's hint back from it (``hint`` is
        then unused and may be None; a resumed run marches it again); the network runs on
        bricks of at most ``brick``³ voxels, halo included (:mod:`dvao.volume.bricks`), whose halo holds the
        network's whole reach (:attr:`dvao.nn.denoiser.AODenoiser.brick_halo`), so the result is
        the one-piece result and memory is one slab's or one brick's. ``engine="dask"`` sends
        the bricks to the Dask scheduler at ``address`` (a local cluster when None;
        :func:`dvao.data.distributed.run_bricks_on_dask`): each worker loads the model itself
        (the same path must exist there) and runs :meth:`network`, so with the same torch thread
        count the result is the same bit for bit. ``journal`` (optional) records finished slabs
        and bricks and says which are finished already (``slab_done(z0, z1)``,
        ``mark_slab(z0, z1)``, ``brick_done(brick)``, ``mark_brick(brick)``, ``opaque``): a
        resumed run does only the rest. ``slab``: slices per hint slab (default
        :func:`dvao.ao.monte_carlo.slab_for`: the whole depth when it fits 1 GiB). Returns ``out``.
        """
        from dvao.ao import GROUND_TRUTH, Cancelled, monte_carlo_ao_in_slabs
        from dvao.ao._slabs import ProgressMeter
        from dvao.ao.monte_carlo import slab_for
        from dvao.nn.inference import release_freed_memory
        from dvao.tf import lookup
        from dvao.volume.bricks import apply_in_bricks, brick_core_for, bricks

        if engine not in ("local", "dask"):
            raise DvaoError(f"unknown engine {engine!r}; use local or dask")
        from dvao.ao.coarse import coarse_settings, coarse_shape, march_coarse, upsample

        lut = tf.lookup_table(TEXELS)
        settings = GROUND_TRUTH.replace(rays=self.hint_rays, step=self.hint_step)
        factor = self.hint_coarsen
        low, high = self.model.brick_halo
        halo, align = max(low, high), self.model.multiple
        core = brick_core_for(shape, halo, check_brick(brick) ** 3, align)
        parts = bricks(shape, core, halo, align)
        slab = slab or slab_for(shape, spacing, settings)
        slabs = -(-shape[0] // slab)
        # Progress in estimated milliseconds of work, so that it moves as the time does: a slab
        # of the hint by its ray samples, a brick by its voxels, and within a brick each stage of
        # the network by its share (:meth:`network`'s ``step``).
        from dvao.ao import ray_geometry

        samples = ray_geometry(shape, spacing, settings).samples
        plane = shape[1] * shape[2]

        def slab_ms(z0: int, z1: int) -> int:
            return max(1, round((z1 - z0) * plane * settings.rays * samples * HINT_NS * 1e-6))

        def brick_ms(b) -> int:
            return max(1, round(math.prod(b.outer_shape) * NETWORK_NS * 1e-6))

        if factor == 1:
            total = sum(slab_ms(z, min(shape[0], z + slab)) for z in range(0, shape[0], slab))
        else:  # the coarse grid's voxels and its rays' samples, in the fine grid's units
            small, marched = coarse_shape(shape, factor), coarse_settings(settings, factor)
            fine_unit = min(spacing)
            n = ray_geometry(small, tuple(s * factor for s in spacing), marched, fine_unit)
            total = max(1, round(math.prod(small) * settings.rays * n.samples * HINT_NS * 1e-6))
        meter = ProgressMeter(
            progress,
            total + sum(brick_ms(b) for b in parts),
            desc="learned AO (hint, then network)",
            unit="ms (est.)",
        )
        if journal is not None:
            meter.update(sum(slab_ms(*z) for z in journal.slabs))
        opaque = [bool(journal.opaque) if journal is not None else False]
        every = (slice(None), slice(None))

        def read_slab(z0: int, z1: int) -> np.ndarray:
            part = np.ascontiguousarray(read((slice(z0, z1), *every)), np.float32)
            opaque[0] = opaque[0] or bool(lookup(lut, part).any())
            return part

        def slab_stored(z0: int, z1: int) -> None:
            if slabs > 1:
                release_freed_memory()
            meter.update(slab_ms(z0, z1))
            if journal is not None:
                journal.mark_slab(z0, z1, opaque[0])

        coarse = None
        try:
            if factor == 1:
                monte_carlo_ao_in_slabs(
                    read_slab,
                    shape,
                    lut,
                    spacing,
                    settings,
                    hint,
                    slab=slab,
                    skip=journal.slab_done if journal is not None else None,
                    done=slab_stored,
                    cancel=cancel,
                    device=self.device,
                )
            else:
                coarse = march_coarse(
                    read_slab,
                    shape,
                    lut,
                    spacing,
                    settings,
                    factor,
                    device=self.device,
                    cancel=cancel,
                )
                release_freed_memory()
                meter.update(total)
            if journal is not None:
                opaque[0] = opaque[0] or bool(journal.opaque)
            if not opaque[0]:  # nothing occludes: the hint is exact (AO = 1)
                for z0 in range(0, shape[0], slab):
                    out[z0 : z0 + slab] = 1.0 if coarse is not None else hint[z0 : z0 + slab]
                return out
            todo = [b for b in parts if journal is None or not journal.brick_done(b)]
            meter.update(sum(brick_ms(b) for b in parts if b not in todo))
            credited = {}  # brick → the units its network stages reported

            def stored(b) -> None:
                if len(parts) > 1:
                    release_freed_memory()
                meter.update(brick_ms(b) - credited.pop(b.core, 0))
                if journal is not None:
                    journal.mark_brick(b)

            def inputs(b) -> tuple:
                opacity = lookup(lut, np.asarray(read(b.outer_slices), np.float32))
                if coarse is not None:
                    return opacity, upsample(coarse, factor, shape, b.outer_slices)
                return opacity, np.ascontiguousarray(hint[b.outer_slices], np.float32)

            if engine == "dask":
                from dvao.data.distributed import run_bricks_on_dask

                def remote(b) -> tuple:
                    return (str(self.path), self.device, self.precision, self.runtime, *inputs(b))

                run_bricks_on_dask(
                    _denoise_brick, remote, todo, out, address, None, cancel, stored=stored
                )
            else:

                def run(b) -> np.ndarray:
                    if cancel is not None and cancel():
                        raise Cancelled("cancelled")
                    units, given = brick_ms(b), [0.0]

                    def step(share: float) -> None:  # a stage of the network is done
                        given[0] += share * units
                        whole = int(given[0]) - credited.get(b.core, 0)
                        if whole > 0:
                            credited[b.core] = credited.get(b.core, 0) + whole
                            meter.update(whole)

                    return _finite(self.network(*inputs(b), step=step), self.path)

                apply_in_bricks(
                    run, todo, out, stored=stored
                )  # progress: per stage and stored brick
        finally:
            meter.close()
        return out

    def network(self, opacity: np.ndarray, hint: np.ndarray, step=None) -> np.ndarray:
        """The network alone on one box: float32 AO from its opacity and hint (same shape).

        ``step(share)`` (optional) is called as each stage of the network finishes, with that
        stage's share of the network's work (:meth:`stage_shares`; the shares sum to 1).
        """
        if self.onnx is not None:  # the exported graph under onnxruntime: one stage
            out = self.onnx(opacity, hint)
            if step is not None:
                step(1.0)
            return out
        import torch

        from dvao.nn.precision import autocast

        dev = torch.device(self.device)
        fmt = torch.channels_last_3d if self.channels_last else torch.contiguous_format

        def tensor(a: np.ndarray) -> torch.Tensor:
            t = torch.from_numpy(np.ascontiguousarray(a, np.float32))[None, None]
            return t.to(dev).to(memory_format=fmt)

        hooks = []
        if step is not None:
            for module, share in zip(self._stages(), self.stage_shares()):
                hooks.append(module.register_forward_hook(lambda *_, s=share: step(s)))
        try:
            with torch.inference_mode(), autocast(dev, self.precision):
                out = self.model(tensor(opacity), tensor(hint))
        finally:
            for h in hooks:
                h.remove()
        return out[0, 0].float().cpu().numpy()

    def _stages(self) -> list:
        """The network's stages in order: its top-level modules, lists opened."""
        import torch

        out = []
        for child in self.model.children():
            out.extend(child if isinstance(child, torch.nn.ModuleList) else [child])
        return out

    @functools.cache  # noqa: B019 (one Denoiser per model, kept for the process)
    def stage_shares(self) -> tuple[float, ...]:
        """Each stage's share of the network's work: its output's size (voxels × channels) over
        the sum, measured once on a small box (the shares do not depend on the box's size)."""
        import torch

        sizes, stages = [], self._stages()
        hooks = [m.register_forward_hook(lambda _m, _i, o: sizes.append(o.numel())) for m in stages]
        n = 4 * self.model.multiple
        try:
            with torch.inference_mode():
                x = torch.zeros((1, 1, n, n, n), device=self.device)
                self.model(x, torch.ones_like(x))
        finally:
            for h in hooks:
                h.remove()
        if len(sizes) != len(stages):  # a stage ran twice or not at all: one share for all
            return tuple(1.0 / len(stages) for _ in stages)
        total = float(sum(sizes))
        return tuple(v / total for v in sizes)


def _finite(ao: np.ndarray, path) -> np.ndarray:
    if not np.isfinite(ao).all():
        raise DvaoError(f"{path}: the model produced non-finite AO")
    return ao


@functools.lru_cache(maxsize=4)
def _denoiser(model: str, device: str, precision: str, runtime: str = "torch") -> Denoiser:
    return Denoiser(model, device, precision, runtime)


def _denoise_brick(
    model: str, device: str, precision: str, runtime: str, opacity, hint, inner
) -> np.ndarray:
    """One brick on a Dask worker: the network on its outer box (the model stays loaded in the
    worker process), its core back."""
    net = _denoiser(model, device, precision, runtime)
    return _finite(net.network(opacity, hint)[inner], model)


# --- one front door for every AO method ---------------------------------------------------------


METHOD_HELP = (
    "mc (ground truth, 512 rays), mc-N (Monte Carlo with N rays; mc-N@S: at step S, default "
    "0.5), mc-N+filter (then a guided "
    "filter), lao / lao-N (Hernell's LAO, spread light; default 32 rays), lao-boundary[-N] "
    "(= mc-N), dvao[:MODEL] (learned; MODEL = default, denoiser, denoiser-c2, denoiser-mc8, paper or a path), auto "
    "(the fastest method whose benchmarked SSIM-2D ≥ 0.95 at the nearest grid)"
)


@dataclass(frozen=True)
class Method:
    """A parsed AO method name (:func:`parse_method`)."""

    family: str
    """``mc``, ``lao`` or ``dvao``."""
    rays: int | None = None
    """Rays per voxel (mc, lao)."""
    filter: bool = False
    """Guided filter after Monte Carlo (``mc-N+filter``)."""
    model: str | None = None
    """Learned model name or path (dvao)."""
    step: float | None = None
    """Ray-marching step in AO units (mc, lao; ``mc-64@1``); None = the method's own (0.5)."""

    @property
    def name(self) -> str:
        """The canonical name (``mc-512`` for ``mc``, ``mc-32`` for ``lao-boundary``)."""
        if self.family == "dvao":
            return "dvao" if self.model in (None, "default") else f"dvao:{self.model}"
        at = f"@{self.step:g}" if self.step is not None else ""
        return f"{self.family}-{self.rays}{at}" + ("+filter" if self.filter else "")


def _rays(text: str, name: str) -> int:
    from dvao.ao.settings import MAX_RAYS

    try:
        n = int(text)
    except ValueError:
        raise DvaoError(f"unknown AO method {name!r}: {text!r} is not a ray count") from None
    if not 1 <= n <= MAX_RAYS:
        raise DvaoError(f"AO method {name!r}: rays must be between 1 and {MAX_RAYS}, got {n}")
    return n


def _step(text: str, name: str) -> float | None:
    from dvao.ao.settings import AOSettings

    if not text:
        return None
    try:
        step = float(text)
    except ValueError:
        raise DvaoError(f"unknown AO method {name!r}: {text!r} is not a step") from None
    if not np.isfinite(step) or step <= 0:
        raise DvaoError(f"AO method {name!r}: the step must be a positive number, got {text}")
    AOSettings(step=step)  # its own bounds
    return None if step == AOSettings().step else step


def parse_method(name: str, rays: int | None = None) -> Method:
    """Parse an AO method name (see :data:`METHOD_HELP`); ``rays`` overrides the ray count.

    ``@S`` after the ray count sets the ray-marching step (AO units; default 0.5, the ground
    truth's): ``mc-64@1`` is 64 rays at step 1, half the samples of ``mc-64``.

    >>> parse_method("lao-boundary").name, parse_method("mc").name, parse_method("mc-8+filter").name
    ('mc-32', 'mc-512', 'mc-8+filter')
    >>> parse_method("mc-64@1").name, parse_method("mc-64@1").step, parse_method("mc-8@0.5").name
    ('mc-64@1', 1.0, 'mc-8')
    """
    if rays is not None and (isinstance(rays, bool) or not isinstance(rays, int) or rays <= 0):
        raise DvaoError(f"--rays must be a positive number of rays, got {rays}")
    text = str(name).strip()
    if text == "dvao" or text.startswith("dvao:"):
        model = text[5:] or "default"
        if rays is not None:
            raise DvaoError("--rays does not apply to a learned method (its model fixes it)")
        return Method("dvao", model=model)
    filt = text.endswith("+filter")
    base = text[: -len("+filter")] if filt else text
    base, at, step_text = base.partition("@")
    if at and not step_text:
        raise DvaoError(f"unknown AO method {name!r}: '@' needs a step (e.g. mc-64@1)")
    for prefix, family, default in (
        ("lao-boundary", "mc", 32),
        ("lao", "lao", 32),
        ("mc", "mc", 512),
    ):
        if base == prefix or base.startswith(prefix + "-"):
            n = _rays(base[len(prefix) + 1 :], text) if base != prefix else default
            if filt and family != "mc":
                raise DvaoError(f"unknown AO method {name!r}: +filter applies to mc-N only")
            step = _step(step_text, text)
            return Method(family, rays if rays is not None else n, filt, step=step)
    raise DvaoError(f"unknown AO method {name!r}; use {METHOD_HELP}")


def settings_for(method: Method, step: float | None = None):
    """The :class:`dvao.ao.AOSettings` of a Monte Carlo or LAO method: the ground truth's (or
    LAO-32's) with the method's ray count and, if given, another ``step``."""
    from dvao.ao import GROUND_TRUTH, LAO_PRESETS

    if method.family not in ("mc", "lao"):
        raise DvaoError(f"{method.name} is a learned method: its model fixes its settings")
    if step is not None and method.step is not None and float(step) != method.step:
        raise DvaoError(f"{method.name} sets step {method.step:g}; --step {step:g} contradicts it")
    step = step if step is not None else method.step
    base = GROUND_TRUTH if method.family == "mc" else LAO_PRESETS["lao-32"]
    return base.replace(rays=method.rays, **({"step": step} if step is not None else {}))


GT_128_WORK = 128**3 * 512 * 45
"""Samples of the 128³ ground truth (512 rays × 45 steps), the unit of work in messages."""
MAX_WORK = 1e13
"""More samples than this (≈ 200× the 128³ ground truth) are refused
unless the caller allows slow work (``allow_slow``, ``--allow-slow``)."""


def check_work(
    shape: tuple[int, int, int],
    spacing: tuple[float, float, float],
    settings,
    *,
    unit: float | None = None,
    diagonal: float | None = None,
    allow_slow: bool = False,
    explicit_step: bool = False,
) -> tuple[float, str | None]:
    """``(samples, warning)`` of marching ``settings`` on a grid: refuses more than
    :data:`MAX_WORK` samples unless ``allow_slow``, and an explicit step so long that every ray
    takes one sample (binary AO); the warning (None below ten 128³ ground truths) says how much
    work it is."""
    from dvao.ao import ray_geometry
    from dvao.ao.monte_carlo import nominal_samples

    geo = ray_geometry(shape, spacing, settings, unit, diagonal)
    if explicit_step and geo.samples < 2:
        raise DvaoError(
            f"step {settings.step:g} is as long as the rays ({geo.samples} sample each, "
            "AO would be 0 or 1); use a shorter step"
        )
    work = nominal_samples(shape, settings.rays, geo.samples)
    if work > MAX_WORK and not allow_slow:
        raise DvaoError(
            f"{work:.3g} samples ({list(shape)} voxels × {settings.rays} rays × "
            f"{geo.samples} steps) is {work / GT_128_WORK:.0f}× the work of the 128³ ground "
            "truth; use a larger step or fewer rays, or allow slow work (--allow-slow)"
        )
    warning = None
    if work > 10 * GT_128_WORK:
        warning = f"{work:.3g} samples, {work / GT_128_WORK:.0f}× the work of the 128³ ground truth"
    return work, warning


@dataclass
class AOResult:
    """An AO volume on the input's grid with the record of how it was made."""

    ao: np.ndarray
    """float32 ``[z, y, x]`` in ``[0, 1]``, 1 = unoccluded."""
    record: dict[str, Any]
    """``method``, ``rays``, ``device``, ``shape``, ``grid``, ``seconds`` (all compute from the
    loaded volume and TF to the AO on the volume's grid; no file I/O, no model loading),
    ``settings`` and, for learned methods, ``model`` and ``precision``."""


def ambient_occlusion(
    volume: Volume,
    tf: TransferFunction,
    method: str | Method = "mc",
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
) -> AOResult:
    """AO of a normalised ``volume`` under a normalised-space ``tf`` by any method.

    ``unit`` and ``diagonal`` (mm) let Monte Carlo and LAO on a reduced grid keep the world
    units of the volume it was reduced from (:func:`dvao.ao.ray_geometry`); learned methods
    always work on the grid they are given, as a scan in its own right. ``brick``: the largest brick edge
    (voxels, halo included) of the denoiser's network (:meth:`Denoiser.__call__`): memory is
    one brick's, the result the same; ``allow_slow``: Monte Carlo and LAO above
    :data:`MAX_WORK` samples run instead of being refused (:func:`check_work`); ``engine="dask"`` runs those bricks on the Dask
    scheduler at ``address`` (:meth:`Denoiser.__call__`). ``runtime``: where the denoiser's
    network runs (:data:`dvao.nn.onnx.RUNTIMES`: PyTorch, or onnxruntime on the model's exported
    ``model.onnx``, the same result to :data:`dvao.nn.onnx.EXPORT_TOLERANCE`).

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
    if m.family == "dvao":
        if step is not None:
            raise DvaoError("--step does not apply to a learned method")
        path = resolve_model(m.model or "default")
        from dvao.models import model_kind

        kind = model_kind(path)
        if kind == "denoiser":
            net = _denoiser(str(path), device, precision, runtime)
            t0 = time.perf_counter()
            ao = net(
                volume,
                tf,
                progress=progress,
                cancel=cancel,
                brick=brick,
                engine=engine,
                address=address,
            )
            seconds = time.perf_counter() - t0
            record.update(rays=net.hint_rays, model_config=net.model.config.to_dict())
            record["runtime"] = net.runtime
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
    from dvao.ao import local_ambient_occlusion, monte_carlo_ao  # not needed by a learned method

    if runtime != "torch":
        raise DvaoError(f"the {runtime} runtime runs learned methods; {m.name} is not one")
    if engine != "local":
        raise DvaoError("the dask engine runs the learned AO's bricks; use it with dvao")

    settings = settings_for(m, step)
    _, warning = check_work(
        volume.shape,
        volume.spacing,
        settings,
        unit=unit,
        diagonal=diagonal,
        allow_slow=allow_slow,
        explicit_step=step is not None or m.step is not None,
    )
    if warning is not None:
        import warnings

        warnings.warn(warning, stacklevel=2)
    t0 = time.perf_counter()
    lut = tf.lookup_table(TEXELS)
    kw = dict(device=device, progress=progress, cancel=cancel, unit=unit, diagonal=diagonal)
    if m.family == "mc":
        ao = monte_carlo_ao(volume.data, lut, volume.spacing, settings, **kw)
    else:
        ao = local_ambient_occlusion(volume.data, lut, volume.spacing, settings, **kw)
    if m.filter:
        from dvao.ao.filter import fitted_parameters, guided_filter
        from dvao.tf import lookup

        radius, eps = fitted_parameters(m.rays)
        ao = guided_filter(ao, lookup(lut, volume.data), radius, eps)
        record["filter"] = {"kind": "guided", "radius": radius, "eps": eps, "guide": "opacity"}
    record.update(seconds=time.perf_counter() - t0, settings=settings.to_dict())
    return AOResult(ao, record)


# --- the default method, from the committed quality benchmark ------------------------------------

FRONT_FILE = Path(__file__).with_name("models") / "front.json"
"""Per grid, each method's mean SSIM-2D and median seconds on the pinned validation set: written
by ``dvao bench quality --front`` (see BENCHMARKS.md, "Quality against time")."""

AUTO_MIN_SSIM = 0.95
"""The bar of ``auto``: MC-64's class of quality. At 0.90 it picked ``mc-32@1`` (SSIM-2D 0.92,
visibly noisy) at grid 128, where the learned method gives 0.97 in 18 % more time."""


AUTO_TIME_TIE = 1.10
"""Benchmarked times within this factor of the fastest qualifying method count as a tie (the
spread of warm medians between runs); among tied methods ``auto`` takes the best SSIM-2D."""


def choose_method(
    shape: tuple[int, ...], min_ssim: float = AUTO_MIN_SSIM, front: Path = FRONT_FILE
) -> tuple[str, str]:
    """``(method, why)``: the fastest benchmarked method with mean SSIM-2D ≥ ``min_ssim`` at the
    benchmarked grid nearest to ``max(shape)`` (ground truth when none qualifies); methods within
    :data:`AUTO_TIME_TIE` of the fastest are tied, and the best SSIM-2D among them wins."""
    import json

    try:
        doc = json.loads(Path(front).read_text(encoding="utf-8"))
        grids = {int(g): m for g, m in doc["grids"].items()}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DvaoError(
            f"{front}: no usable committed benchmark for --method auto ({exc})"
        ) from None
    longest = int(max(shape))
    grid = min(grids, key=lambda g: (abs(np.log(g / longest)), g))
    ok = [
        (s["seconds"], m) for m, s in grids[grid].items() if s["ssim2d"] >= min_ssim and _usable(m)
    ]
    if not ok:
        return "mc", f"auto: mc (no benchmarked method reaches SSIM-2D {min_ssim} at grid {grid})"
    fastest = min(t for t, _ in ok)
    tied = [m for t, m in ok if t <= fastest * AUTO_TIME_TIE]
    method = max(tied, key=lambda m: (grids[grid][m]["ssim2d"], -grids[grid][m]["seconds"]))
    s = grids[grid][method]
    seconds = s["seconds"]
    return method, (
        f"auto: {method} (fastest, within {AUTO_TIME_TIE - 1:.0%}, with mean SSIM-2D ≥ "
        f"{min_ssim:.2f} at grid {grid} in the committed benchmark: {s['ssim2d']:.3f}, "
        f"{seconds:.2f} s)"
    )


def _usable(method: str) -> bool:
    """A benchmarked method that this installation can run (its model is installed)."""
    try:
        m = parse_method(method)
        if m.family == "dvao":
            resolve_model(m.model or "default")
    except DvaoError:
        return False
    return True
