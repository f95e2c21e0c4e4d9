"""The AO denoiser behind the front door: :class:`Denoiser` (few-ray Monte Carlo, then the
network of :mod:`dvao.nn.denoiser`), in memory, in bricks, out of core or on Dask."""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from dvao.errors import DvaoError
from dvao.infer.methods import resolve_device
from dvao.nn.precision import DEFAULT_PRECISION
from dvao.tf import TEXELS, TransferFunction
from dvao.volume import Volume

HINT_NS = 0.76
"""Estimated nanoseconds per ray sample of the hint (MC-16@1 at 256³ in 9.2 s; BENCHMARKS.md,
"Learned AO at scale"): only the progress fractions use it."""
NETWORK_NS = 800.0
"""Estimated nanoseconds per voxel of the denoiser's float32 forward pass on the CPU (13.6 s at
256³ there): only the progress fractions use it."""
READBACK_NS = 25.0
"""Estimated nanoseconds per voxel of the volume's grid read back from a coarser AO grid and
written (1024³ into a blosc-compressed ``.zarr``: 26 s; BENCHMARKS.md, "1024³ in 3 minutes"):
only the progress fractions use it."""

CONFIDENCE_SEED = 1
"""Seed of the rotation of the second hint's direction set (:meth:`Denoiser.confidence`)."""

DISAGREEMENT_THRESHOLD = 0.17
"""Above this disagreement (:meth:`Denoiser.confidence`) the learned AO is not trusted: the
threshold at which falling back to MC-64 gave the best mean SSIM-2D over 21 tune items at 128
voxels (NT, vase, five phantoms; any value in 0.152–0.185 does; ``docs/learned-ao.md`` §6.2.2)."""


def confidence_refusal(path, hint_coarsen: int) -> str | None:
    """Why a denoiser at ``path`` whose hint is marched ``hint_coarsen`` times coarser cannot
    report a confidence (:meth:`Denoiser.confidence` compares two full-size hints), or None."""
    if hint_coarsen == 1:
        return None
    return (
        "the confidence signal needs a model whose hint is marched on the volume's own grid; "
        f"{path} marches it {hint_coarsen}× coarser"
    )


DEFAULT_BRICK = 224
"""Largest brick edge (voxels, halo included) of the learned AO's network; larger volumes run in
bricks. In float32 on the CPU one piece of the default model takes about 220 bytes per voxel
(BENCHMARKS.md, "Learned AO at scale"). Bricks of 224³ rather than 256³ take a 256³ volume in
about the same time with 30 % less memory, and a 512³ one with ``denoiser-large`` in 1.15× the
time at 2.3–2.5 GiB instead of 3.1 GiB (BENCHMARKS.md, "The brick size")."""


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
        from dvao.models import DENOISER, load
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
        loaded = load(model, self.device, DENOISER, "the learned AO's denoiser path")
        self.path, self.model, self.doc = loaded.path, loaded.network, loaded.doc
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
        hint: np.ndarray | None = None,
        hint_seed: int | None = None,
        coarsen: int = 1,
    ) -> np.ndarray:
        """AO on ``volume``'s grid (normalised volume, normalised-space TF): :meth:`run` with the
        volume, the hint and the output in memory (``hint``: an array of the volume's shape to
        keep the hint in; ``hint_seed``, ``coarsen``: :meth:`run`'s)."""
        data = volume.data
        out = np.empty(volume.shape, np.float32)
        if hint is None and self.hint_coarsen == 1 and coarsen == 1:
            hint = np.empty(volume.shape, np.float32)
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
            hint_seed=hint_seed,
            coarsen=coarsen,
        )

    def check_confidence(self) -> None:
        """Refuses a model whose hint is not marched on the volume's own grid (no full-size
        hint to compare): :meth:`confidence` needs one (:func:`confidence_refusal`)."""
        why = confidence_refusal(self.path, self.hint_coarsen)
        if why is not None:
            raise DvaoError(why)

    def confidence(
        self, volume: Volume, tf: TransferFunction, ao: np.ndarray, hint: np.ndarray, **kw
    ) -> dict:
        """How far to trust ``ao``, the learned AO of ``volume`` from its ``hint`` (both of the
        volume's shape, from :meth:`__call__`): the network runs again on a second hint whose
        rays are the same Fibonacci set under a random rotation (independent noise of the same
        size), and the *disagreement* is how much of the hints' difference reaches the output,
        ``mean((ao − ao₂)²) / mean((hint − hint₂)²)`` over the TF's box. Where the network is in
        its element it removes most of the hints' noise (small values); where it is out of its
        depth the two outputs differ nearly as much as the hints do. ``trusted`` is the
        disagreement at most :data:`DISAGREEMENT_THRESHOLD` (chosen on tune volumes,
        ``docs/learned-ao.md`` §6.2.2). ``kw``: :meth:`__call__`'s brick, engine, progress…"""
        import time

        from dvao.tf import lookup, opacity_bounding_box

        self.check_confidence()
        t0 = time.perf_counter()
        hint2 = np.empty(volume.shape, np.float32)
        ao2 = self(volume, tf, hint=hint2, hint_seed=CONFIDENCE_SEED, **kw)
        box = opacity_bounding_box(lookup(tf.lookup_table(TEXELS), volume.data))
        if box is None:  # nothing occludes: both passes are exact
            value = 0.0
        else:
            sl = tuple(slice(lo, hi) for lo, hi in box)
            noise = float(np.mean((hint[sl].astype(np.float64) - hint2[sl]) ** 2))
            diff = float(np.mean((ao[sl].astype(np.float64) - ao2[sl]) ** 2))
            value = diff / noise if noise > 0 else 0.0
        return {
            "disagreement": value,
            "threshold": DISAGREEMENT_THRESHOLD,
            "trusted": bool(value <= DISAGREEMENT_THRESHOLD),
            "seconds": time.perf_counter() - t0,
        }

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
        hint_seed: int | None = None,
        coarsen: int = 1,
        coarse_out=None,
        coarse_means=None,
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
        :func:`dvao.ao.monte_carlo.slab_for`: the whole depth when it fits 1 GiB). ``hint_seed``:
        march the hint with the model's Fibonacci set turned by a random rotation of this seed
        (``AOSettings(directions="rotated")``; :meth:`confidence`). ``coarsen`` (1, 2 or 4): the
        network works on the grid that many times coarser (each block of voxels averaged, then
        classified, as the coarse hint's, :mod:`dvao.ao.coarse`), its hint marched
        ``coarsen · hint_coarsen`` times coarser in the volume's own units, and its AO is read back
        on the volume's grid trilinearly (:func:`dvao.ao.coarse.upsample`): AO is smooth within
        its reach, so this costs little quality for ``coarsen³`` fewer voxels (``docs/scale.md``).
        ``coarse_out``: where the coarse grid's AO goes before it is read back (anything of that
        shape taking slice assignment, e.g. a zarr array beside a ``journal``, which then records
        its bricks and the read-back slices as ``readback``; default an array in memory);
        ``coarse_means``: where the coarse grid's block means go as the hint's march reads the
        volume (the network's bricks read them there instead of the volume again; same shape and
        kinds of array). Returns ``out``.
        """
        from dvao.ao import GROUND_TRUTH, Cancelled, monte_carlo_ao_in_slabs
        from dvao.ao._slabs import ProgressMeter
        from dvao.ao.monte_carlo import slab_for
        from dvao.nn.inference import release_freed_memory
        from dvao.tf import lookup
        from dvao.volume.bricks import apply_in_bricks, brick_core_for, bricks

        if engine not in ("local", "dask"):
            raise DvaoError(f"unknown engine {engine!r}; use local or dask")
        from dvao.ao.coarse import (
            READBACK_SLICES,
            block_mean,
            check_coarsen,
            coarse_settings,
            coarse_shape,
            march_coarse,
            upsample,
            upsample_into,
        )

        coarsen = check_coarsen(coarsen, self.hint_coarsen)
        if coarsen > 1 and journal is not None and coarse_out is None:
            raise DvaoError("a journal of the AO on a coarser grid needs its coarse_out array")
        lut = tf.lookup_table(TEXELS)
        settings = GROUND_TRUTH.replace(rays=self.hint_rays, step=self.hint_step)
        if hint_seed is not None:
            settings = settings.replace(directions="rotated", seed=hint_seed)
        factor = self.hint_coarsen * coarsen  # the hint's grid, against the volume's
        grid = coarse_shape(shape, coarsen)  # the network's grid
        low, high = self.model.brick_halo
        halo, align = max(low, high), self.model.multiple
        core = brick_core_for(grid, halo, check_brick(brick) ** 3, align)
        parts = bricks(grid, core, halo, align)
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

        def readback_ms(z0: int, z1: int) -> int:
            return max(1, round((z1 - z0) * plane * READBACK_NS * 1e-6))

        readback = 0
        if coarsen > 1:
            readback = sum(readback_ms(z, min(shape[0], z + READBACK_SLICES))
                           for z in range(0, shape[0], READBACK_SLICES))  # fmt: skip
        meter = ProgressMeter(
            progress,
            total + sum(brick_ms(b) for b in parts) + readback,
            desc="learned AO (hint, network, read-back)" if coarsen > 1 else
            "learned AO (hint, then network)",
            unit="ms (est.)",
        )  # fmt: skip
        if journal is not None:
            meter.update(sum(slab_ms(*z) for z in journal.slabs)
                         + sum(readback_ms(*z) for z in journal.readback))  # fmt: skip
        opaque = [bool(journal.opaque) if journal is not None else False]
        every = (slice(None), slice(None))

        means = None  # the network's grid's block means, kept from the hint's one read
        if coarsen > 1:
            means = np.empty(grid, np.float32) if coarse_means is None else coarse_means
            if tuple(means.shape) != grid:
                raise DvaoError(f"coarse_means has shape {tuple(means.shape)}, not {grid}")

        def read_slab(z0: int, z1: int) -> np.ndarray:
            part = np.ascontiguousarray(read((slice(z0, z1), *every)), np.float32)
            opaque[0] = opaque[0] or bool(lookup(lut, part).any())
            if means is not None:  # the hint reads whole blocks of the coarser grids
                if z0 % coarsen or (z1 % coarsen and z1 != shape[0]):
                    raise DvaoError(f"slices {z0}…{z1} cut the {coarsen}³ blocks")
                means[z0 // coarsen : -(-z1 // coarsen)] = block_mean(part, coarsen)
            return part

        def slab_stored(z0: int, z1: int) -> None:
            if slabs > 1:
                release_freed_memory()
            meter.update(slab_ms(z0, z1))
            if journal is not None:
                journal.mark_slab(z0, z1, opaque[0])

        coarse = None
        todo = [b for b in parts if journal is None or not journal.brick_done(b)]
        # a resumed run whose bricks are all done needs no hint (a coarse hint is not kept)
        hint_needed = journal is None or factor == 1 or bool(todo) or not journal.bricks
        try:
            if not hint_needed:
                meter.update(total)
            elif factor == 1:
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
                opaque[0] = opaque[0] or bool(journal.opaque) or not hint_needed
            if not opaque[0]:  # nothing occludes: the hint is exact (AO = 1)
                for z0 in range(0, shape[0], slab):
                    out[z0 : z0 + slab] = 1.0 if coarse is not None else hint[z0 : z0 + slab]
                return out
            meter.update(sum(brick_ms(b) for b in parts if b not in todo))
            credited = {}  # brick → the units its network stages reported

            def stored(b) -> None:
                if len(parts) > 1:
                    release_freed_memory()
                meter.update(brick_ms(b) - credited.pop(b.core, 0))
                if journal is not None:
                    journal.mark_brick(b)

            def inputs(b) -> tuple:
                if coarsen == 1:
                    opacity = lookup(lut, np.asarray(read(b.outer_slices), np.float32))
                else:  # the box's block means (kept from the hint's read), classified
                    opacity = lookup(lut, np.asarray(means[b.outer_slices], np.float32))
                if coarse is not None:
                    return opacity, upsample(coarse, self.hint_coarsen, grid, b.outer_slices)
                return opacity, np.ascontiguousarray(hint[b.outer_slices], np.float32)

            if coarsen == 1:
                net_out = out
            elif coarse_out is not None:
                if tuple(coarse_out.shape) != grid:
                    raise DvaoError(f"coarse_out has shape {tuple(coarse_out.shape)}, not {grid}")
                net_out = coarse_out
            else:
                net_out = np.empty(grid, np.float32)

            if engine == "dask":
                from dvao.data.distributed import run_bricks_on_dask

                def remote(b) -> tuple:
                    return (str(self.path), self.device, self.precision, self.runtime, *inputs(b))

                run_bricks_on_dask(
                    _denoise_brick, remote, todo, net_out, address, None, cancel, stored=stored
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
                    run, todo, net_out, stored=stored
                )  # progress: per stage and stored brick
            if coarsen > 1:  # read back on the volume's grid, a few slices at a time

                def read_back(z0: int, z1: int) -> None:
                    meter.update(readback_ms(z0, z1))
                    if journal is not None:
                        journal.mark_readback(z0, z1)

                upsample_into(
                    net_out,
                    coarsen,
                    out,
                    skip=journal.readback_done if journal is not None else None,
                    done=read_back,
                    cancel=cancel,
                )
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
