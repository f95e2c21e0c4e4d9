"""Ambient occlusion of volumes that need not fit in memory: OME-Zarr out, slab by slab and
brick by brick, resumable after Ctrl-C or SIGKILL.

:func:`ambient_occlusion_to_zarr` runs Monte Carlo (``mc``, ``mc-N``, ``mc-N@S``) or the learned
AO (``dvao``, a denoiser model) on a volume held in memory or read box by box from a ``.zarr``
store (:class:`dvao.volume.zarr_store.ChunkedVolume`), and writes the AO as a one-level
OME-Zarr image on the input's grid:

- **Monte Carlo** marches slabs of slices, each reading the rays' reach beyond it
  (:func:`dvao.ao.monte_carlo_ao_in_slabs`); the output's chunks are one slab deep, so a slab
  writes whole chunks of its own.
- **The learned AO** marches its few-ray hint the same way into a temporary zarr array (or, for
  a model whose hint is marched on a coarser grid, holds that grid in memory: ``1/f³`` of the
  volume), then runs the network brick by brick (:meth:`dvao.infer.Denoiser.run`); the output's
  chunks are the bricks' cores.
- **On a coarser grid** (``coarsen``, :mod:`dvao.ao.coarse`), either of them works on the grid
  that many times coarser, into an array of the work folder, and the AO is then read back on the
  volume's grid a few slices at a time (the output's chunks: that many slices).

Memory is one slab's (with its reach) or one brick's (with its halo), whatever the volume's size.
The work happens in a folder beside the output, ``.OUT.zarr.resume``, with a journal of finished
slabs and bricks (``journal.json``, rewritten atomically after each); the same command run again
continues where the last stopped, provided nothing it depends on changed (the journal's
fingerprint: input, TF, method, model weights, precision, brick and slab); otherwise it starts
afresh. When every part is done the output is read back chunk by chunk (finite, in ``[0, 1]``),
renamed into place (:func:`dvao.atomic.commit_folder`), and its record written beside it as
``OUT.zarr.json`` (and into the image's ``"dvao"`` attribute).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dvao.errors import DvaoError
from dvao.infer import DEFAULT_BRICK, TEXELS, Method, settings_for
from dvao.tf import TransferFunction
from dvao.volume import Volume
from dvao.volume.zarr_store import ChunkedVolume

JOURNAL = "journal.json"
NETWORK_BYTES_PER_VOXEL = 220
"""The denoiser's float32 working set per voxel of a brick (BENCHMARKS.md, "Learned AO at scale")."""


def resume_folder(output: str | Path) -> Path:
    """The work folder of an output: ``.NAME.resume`` beside it."""
    output = Path(output)
    return output.with_name(f".{output.name}.resume")


@dataclass
class Journal:
    """The finished slabs and bricks of one run (``FOLDER/journal.json``)."""

    folder: Path
    fingerprint: str
    slabs: set[tuple[int, int]] = field(default_factory=set)
    bricks: set[tuple[tuple[int, int], ...]] = field(default_factory=set)
    readback: set[tuple[int, int]] = field(default_factory=set)
    """Slices of the volume's grid read back from a coarser AO grid (``coarsen``)."""
    opaque: bool = False
    resumed: int = 0
    """Parts found finished when the run started."""

    @classmethod
    def open(cls, folder: Path, fingerprint: str) -> Journal:
        """The journal of ``folder`` when it is this run's; else a fresh, empty folder."""
        path = folder / JOURNAL
        if path.is_file():
            try:
                doc = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                doc = {}
            if doc.get("fingerprint") == fingerprint:
                j = cls(folder, fingerprint, opaque=bool(doc.get("opaque")))
                j.slabs = {tuple(s) for s in doc.get("slabs", [])}
                j.bricks = {tuple(tuple(a) for a in b) for b in doc.get("bricks", [])}
                j.readback = {tuple(s) for s in doc.get("readback", [])}
                j.resumed = len(j.slabs) + len(j.bricks) + len(j.readback)
                return j
        if folder.exists():
            shutil.rmtree(folder)  # another run's leftovers: nothing of it can be reused
        folder.mkdir(parents=True)
        j = cls(folder, fingerprint)
        j.save()
        return j

    def save(self) -> None:
        from dvao.atomic import atomic_write_text

        doc = {
            "fingerprint": self.fingerprint,
            "opaque": self.opaque,
            "slabs": sorted(self.slabs),
            "bricks": sorted(self.bricks),
            "readback": sorted(self.readback),
        }
        atomic_write_text(self.folder / JOURNAL, json.dumps(doc) + "\n")

    def forget(self, *, slabs: bool = False, bricks: bool = False, readback: bool = False) -> None:
        """Mark the slabs, bricks or read-back slices as not done (the array that held them was
        made afresh)."""
        if not ((slabs and self.slabs) or (bricks and self.bricks) or (readback and self.readback)):
            return  # nothing was done: nothing to write
        if slabs:
            self.slabs.clear()
        if bricks:
            self.bricks.clear()
        if readback:
            self.readback.clear()
        self.resumed = len(self.slabs) + len(self.bricks) + len(self.readback)
        self.save()

    def slab_done(self, z0: int, z1: int) -> bool:
        return (z0, z1) in self.slabs

    def mark_slab(self, z0: int, z1: int, opaque: bool = False) -> None:
        self.slabs.add((z0, z1))
        self.opaque = self.opaque or bool(opaque)
        self.save()

    def brick_done(self, brick) -> bool:
        return tuple(brick.core) in self.bricks

    def mark_brick(self, brick) -> None:
        self.bricks.add(tuple(brick.core))
        self.save()

    def readback_done(self, z0: int, z1: int) -> bool:
        return (z0, z1) in self.readback

    def mark_readback(self, z0: int, z1: int) -> None:
        self.readback.add((z0, z1))
        self.save()


def _sha256_of_files(paths) -> str:
    h = hashlib.sha256()
    for p in sorted(Path(p) for p in paths):
        h.update(p.name.encode())
        with open(p, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


def _source_identity(source: ChunkedVolume | Volume) -> dict[str, Any]:
    if isinstance(source, Volume):
        return {"sha256": hashlib.sha256(source.data.tobytes()).hexdigest()}
    path = Path(source.meta["source"])
    files = [p for p in path.rglob("*") if p.is_file()]
    stamp = sorted(
        (str(p.relative_to(path)), p.stat().st_size, p.stat().st_mtime_ns) for p in files
    )
    return {"path": str(path.resolve()), "files": hashlib.sha256(repr(stamp).encode()).hexdigest()}


def _reader(source: ChunkedVolume | Volume) -> Callable:
    """``read(slices)`` of normalised intensities."""
    if isinstance(source, Volume):
        data = source.data
        return lambda slices: data[tuple(slices)]
    norm = source.meta["normalization"]
    low, high = float(norm["low"]), float(norm["high"])
    return lambda slices: source.normalized(tuple(slices), low, high)


def ambient_occlusion_to_zarr(
    source: ChunkedVolume | Volume,
    tf: TransferFunction,
    method: Method,
    output: str | Path,
    *,
    step: float | None = None,
    device: str = "cpu",
    precision: str | None = None,
    brick: int = DEFAULT_BRICK,
    engine: str = "local",
    address: str | None = None,
    progress=False,
    cancel=None,
    record: dict[str, Any] | None = None,
    slab: int | None = None,
    runtime: str = "torch",
    coarsen: int = 1,
) -> dict[str, Any]:
    """AO of a normalised ``source`` under a normalised-space ``tf`` into the OME-Zarr image
    ``output`` (module docstring); returns the record written beside it.

    ``source``: a normalised :class:`~dvao.volume.Volume`, or a
    :class:`~dvao.volume.zarr_store.ChunkedVolume` whose ``meta["normalization"]`` is set.
    ``record``: fields to add to the record (the input's name, the TF's). ``slab``: slices per
    slab (default :func:`dvao.ao.monte_carlo.slab_for`). ``runtime``: where the denoiser's
    network runs (:func:`dvao.infer.ambient_occlusion`). ``coarsen`` (1, 2 or 4): the AO on the
    grid that many times coarser (:mod:`dvao.ao.coarse`; :meth:`dvao.infer.Denoiser.run`), held
    in an array of the work folder (``1/coarsen³`` of the volume) and read back on the volume's
    grid slice by slice; the journal records the coarse grid's bricks or slabs and the slices
    read back.
    """
    from dvao.ao.coarse import (
        READ_SLICES,
        READBACK_SLICES,
        check_coarsen,
        coarse_shape,
        march_slab,
    )
    from dvao.ao.monte_carlo import monte_carlo_ao_in_slabs, slab_for
    from dvao.atomic import atomic_path, commit_folder, set_aside
    from dvao.volume.bricks import brick_core_for
    from dvao.volume.zarr_store import create_image, open_image_for_writing

    if method.family not in ("mc", "dvao") or method.filter:
        raise DvaoError(
            f"{method.name} does not run in bricks; write a volume format (or use mc-N or dvao)"
        )
    if getattr(source, "meta", {}).get("normalization") is None:
        raise DvaoError("the volume is not normalised; normalise it first")
    output = Path(output)
    shape, spacing = tuple(source.shape), tuple(source.spacing)
    lut = tf.lookup_table(TEXELS)
    fingerprint_doc: dict[str, Any] = {
        "format": 1,
        "source": _source_identity(source),
        "shape": list(shape),
        "spacing": list(spacing),
        "normalization": source.meta["normalization"],
        "lut": hashlib.sha256(lut.tobytes()).hexdigest(),
        "method": method.name,
        "step": step,
        "device": device,
    }
    coarsen = check_coarsen(coarsen)
    if coarsen > 1:
        fingerprint_doc["coarsen"] = coarsen
    grid = coarse_shape(shape, coarsen)  # the grid the method works on
    rec: dict[str, Any] = {"method": method.name, "rays": method.rays, "device": device}
    rec.update(shape=list(shape), grid=int(max(shape)), spacing=list(spacing))
    net = None
    if method.family == "dvao":
        from dvao.infer.denoiser import _denoiser
        from dvao.models import DENOISER, require_kind
        from dvao.nn.precision import DEFAULT_PRECISION

        path = require_kind(
            method.model or "default",
            DENOISER,
            "AO at the scan's resolution in bricks (the paper's network works on one fixed grid)",
        )
        if step is not None:
            raise DvaoError("--step does not apply to a learned method")
        net = _denoiser(str(path), device, precision or DEFAULT_PRECISION, runtime)
        check_coarsen(coarsen, net.hint_coarsen)
        settings = settings_for(Method("mc", rays=net.hint_rays, step=net.hint_step))
        low, high = net.model.brick_halo
        core = brick_core_for(grid, max(low, high), brick**3, net.model.multiple)
        fingerprint_doc.update(
            model=_sha256_of_files(Path(path).rglob("*.safetensors")),
            precision=net.precision,
            runtime=net.runtime,
            brick=brick,
        )
        rec.update(model=str(path), kind="denoiser", precision=net.precision, rays=net.hint_rays)
        rec["runtime"] = net.runtime
        rec.update(model_config=net.model.config.to_dict(), brick=brick, engine=engine)
    else:
        settings = settings_for(method, step)
        rec["settings"] = settings.to_dict()
    slab = slab or slab_for(shape, spacing, settings)
    fingerprint_doc["slab"] = slab
    if coarsen > 1:
        rec["coarsen"] = coarsen
        # the coarse grid's parts: the network's bricks (chunks: their cores) or Monte Carlo's
        # slabs (chunks: one slab deep); the read-back writes READBACK_SLICES-deep chunks
        coarse_chunks = core if net is not None else (march_slab(shape, spacing, settings, coarsen),
                                                     128, 128)  # fmt: skip
        chunks = (READBACK_SLICES, 128, 128)
    else:
        chunks = core if net is not None else (slab, 128, 128)
    fingerprint = hashlib.sha256(json.dumps(fingerprint_doc, sort_keys=True).encode()).hexdigest()
    folder = resume_folder(output)
    journal = Journal.open(folder, fingerprint)
    image = folder / "image"
    geometry = (shape, spacing, source.origin, source.direction)
    if (image / ".zattrs").exists():
        out = open_image_for_writing(image)
    else:  # new, or killed while it was being created: made afresh, and nothing in it is done
        shutil.rmtree(image, ignore_errors=True)
        out = create_image(image, *geometry, chunks=chunks)
        if coarsen > 1:
            journal.forget(readback=True)
        else:
            journal.forget(bricks=True, slabs=net is None)
    coarse = None
    if coarsen > 1:
        import zarr

        coarse_path = folder / "coarse"
        if (coarse_path / ".zarray").exists():
            coarse = zarr.open_array(str(coarse_path), mode="r+")
        else:
            journal.forget(slabs=True, bricks=True, readback=True)  # all of it lived in there
            coarse = _work_array(coarse_path, grid, coarse_chunks, fill_value=1.0)
    read = _reader(source)
    t0 = time.perf_counter()
    if net is not None:
        import zarr

        hint_path = folder / "hint"
        if net.hint_coarsen > 1 or coarsen > 1:  # a coarse hint: in memory, marched on resume
            hint = None
        elif (hint_path / ".zarray").exists():
            hint = zarr.open_array(str(hint_path), mode="r+")
        else:
            journal.forget(slabs=True)  # the hint's slabs are in this array
            hint = _work_array(hint_path, shape, (slab, 64, 64), fill_value=1.0)
        net.run(
            read,
            shape,
            spacing,
            tf,
            out,
            hint,
            progress=progress,
            cancel=cancel,
            brick=brick,
            engine=engine,
            address=address,
            journal=journal,
            slab=slab,
            coarsen=coarsen,
            coarse_out=coarse,
            # chunks of the slices the hint's march reads at a time, so that each of its writes
            # fills whole chunks
            coarse_means=None
            if coarse is None
            else _work_array(folder / "means", grid, (READ_SLICES // coarsen, 128, 128)),
        )
    elif coarsen > 1:
        _monte_carlo_coarse(read, shape, lut, spacing, settings, coarsen, coarse, out, journal,
                            device, progress, cancel)  # fmt: skip
    else:
        from dvao.ao._slabs import ProgressMeter

        every = (slice(None), slice(None))
        meter = ProgressMeter(progress, -(-shape[0] // slab), desc="AO slabs", unit="slab")
        meter.update(len(journal.slabs))
        try:
            monte_carlo_ao_in_slabs(
                lambda z0, z1: np.ascontiguousarray(read((slice(z0, z1), *every)), np.float32),
                shape,
                lut,
                spacing,
                settings,
                out,
                slab=slab,
                skip=journal.slab_done,
                done=lambda z0, z1: (journal.mark_slab(z0, z1), meter.update(1)),
                cancel=cancel,
                device=device,
            )
        finally:
            meter.close()
    rec.update(
        seconds=time.perf_counter() - t0,
        slab=slab,
        resumed_parts=journal.resumed,
        output=str(output),
        format="OME-Zarr 0.4",
        **(record or {}),
    )
    _check_output(out, output)
    shutil.rmtree(folder / "hint", ignore_errors=True)
    from dvao.serialize import json_default

    text = json.dumps(rec, indent=2, default=json_default) + "\n"
    attrs = open_image_for_writing(image).attrs  # the array's attributes hold the record too
    attrs.update({"dvao": json.loads(text)})
    (folder / JOURNAL).unlink()
    sidecar = Path(str(output) + ".json")
    with atomic_path(sidecar) as tmp:
        tmp.write_text(text, encoding="utf-8")
        with set_aside(sidecar):
            commit_folder(image, output)
    shutil.rmtree(folder, ignore_errors=True)
    return rec


def _monte_carlo_coarse(read, shape, lut, spacing, settings, factor, coarse, out, journal,
                        device, progress, cancel) -> None:  # fmt: skip
    """Monte Carlo on the grid ``factor`` times coarser into the array ``coarse``, slab by slab,
    then read back into ``out``; the journal's slabs are the coarse grid's."""
    from dvao.ao._slabs import ProgressMeter
    from dvao.ao.coarse import march_coarse, march_slab, upsample_into

    every = (slice(None), slice(None))
    depth = coarse.shape[0]
    slab = march_slab(shape, spacing, settings, factor)
    parts = [(z, min(depth, z + slab)) for z in range(0, depth, slab)]
    meter = ProgressMeter(progress, len(parts), desc="AO slabs (coarse grid)", unit="slab")
    meter.update(sum(journal.slab_done(*z) for z in parts))
    try:
        if not all(journal.slab_done(*z) for z in parts):
            march_coarse(
                lambda z0, z1: np.ascontiguousarray(read((slice(z0, z1), *every)), np.float32),
                shape,
                lut,
                spacing,
                settings,
                factor,
                device=device,
                cancel=cancel,
                out=coarse,
                skip=journal.slab_done,
                done=lambda z0, z1: (journal.mark_slab(z0, z1), meter.update(1)),
            )
    finally:
        meter.close()
    upsample_into(coarse, factor, out, skip=journal.readback_done, done=journal.mark_readback,
                  cancel=cancel)  # fmt: skip


def _work_array(
    path: Path, shape: tuple[int, int, int], chunks: tuple[int, int, int], fill_value: float = 0.0
):
    """A new uncompressed float32 zarr array at ``path`` in the work folder (whatever was there
    removed), its chunks cut to the shape."""
    import zarr

    shutil.rmtree(path, ignore_errors=True)
    return zarr.create_array(
        str(path),
        shape=shape,
        chunks=tuple(max(1, min(c, n)) for c, n in zip(chunks, shape)),
        dtype="float32",
        compressors=None,
        fill_value=fill_value,
        zarr_format=2,
    )


CHECK_BYTES = 256 << 20
"""The most of the output :func:`_check_output` reads back at a time."""


def _check_output(out, output: Path) -> None:
    """Read the written AO back, whole chunks of slices at a time (at most
    :data:`CHECK_BYTES`): finite and in ``[0, 1]``, or a one-line error."""
    depth, plane = out.chunks[0], int(out.shape[1]) * int(out.shape[2])
    step = max(1, CHECK_BYTES // (4 * plane * depth)) * depth
    bad, lo, hi = 0, np.inf, -np.inf
    for z0 in range(0, out.shape[0], step):
        part = np.asarray(out[z0 : z0 + step])
        finite = np.isfinite(part)
        here = int(part.size - np.count_nonzero(finite))
        if here:
            bad, part = bad + here, part[finite]
        if part.size:
            lo, hi = min(lo, float(part.min())), max(hi, float(part.max()))
    if bad or lo < 0.0 or hi > 1.0:
        raise DvaoError(
            f"cannot write {output}: the AO read back holds {bad} non-finite voxel(s) and spans "
            f"{lo:g}…{hi:g}; nothing was written"
        )
