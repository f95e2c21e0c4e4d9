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
                j.resumed = len(j.slabs) + len(j.bricks)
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
        }
        atomic_write_text(self.folder / JOURNAL, json.dumps(doc) + "\n")

    def forget(self, *, slabs: bool = False, bricks: bool = False) -> None:
        """Mark the slabs or bricks as not done (the array that held them was made afresh)."""
        if not ((slabs and self.slabs) or (bricks and self.bricks)):
            return  # nothing was done: nothing to write
        if slabs:
            self.slabs.clear()
        if bricks:
            self.bricks.clear()
        self.resumed = len(self.slabs) + len(self.bricks)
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
) -> dict[str, Any]:
    """AO of a normalised ``source`` under a normalised-space ``tf`` into the OME-Zarr image
    ``output`` (module docstring); returns the record written beside it.

    ``source``: a normalised :class:`~dvao.volume.Volume`, or a
    :class:`~dvao.volume.zarr_store.ChunkedVolume` whose ``meta["normalization"]`` is set.
    ``record``: fields to add to the record (the input's name, the TF's). ``slab``: slices per
    slab (default :func:`dvao.ao.monte_carlo.slab_for`). ``runtime``: where the denoiser's
    network runs (:func:`dvao.infer.ambient_occlusion`).
    """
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
        settings = settings_for(Method("mc", rays=net.hint_rays, step=net.hint_step))
        low, high = net.model.brick_halo
        core = brick_core_for(shape, max(low, high), brick**3, net.model.multiple)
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
    fingerprint = hashlib.sha256(json.dumps(fingerprint_doc, sort_keys=True).encode()).hexdigest()
    folder = resume_folder(output)
    journal = Journal.open(folder, fingerprint)
    image = folder / "image"
    geometry = (shape, spacing, source.origin, source.direction)
    if (image / ".zattrs").exists():
        out = open_image_for_writing(image)
    else:  # new, or killed while it was being created: made afresh, and nothing in it is done
        shutil.rmtree(image, ignore_errors=True)
        out = create_image(image, *geometry, chunks=core if net is not None else (slab, 128, 128))
        journal.forget(bricks=True, slabs=net is None)
    read = _reader(source)
    t0 = time.perf_counter()
    if net is not None:
        import zarr

        hint_path = folder / "hint"
        if net.hint_coarsen > 1:  # the coarse hint is held in memory and marched again on resume
            hint = None
        elif (hint_path / ".zarray").exists():
            hint = zarr.open_array(str(hint_path), mode="r+")
        else:
            shutil.rmtree(hint_path, ignore_errors=True)
            journal.forget(slabs=True)  # the hint's slabs are in this array
            hint = zarr.create_array(
                str(hint_path),
                shape=shape,
                chunks=(slab, 64, 64),
                dtype="float32",
                compressors=None,
                fill_value=1.0,
                zarr_format=2,
            )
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
        )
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


def _check_output(out, output: Path) -> None:
    """Read the written AO back chunk by chunk: finite and in ``[0, 1]``, or a one-line error."""
    import dask.array as da

    d = da.from_array(out, chunks=out.chunks)
    bad = int(da.count_nonzero(~da.isfinite(d)).compute())
    lo, hi = (float(v) for v in da.compute(d.min(), d.max()))
    if bad or lo < 0.0 or hi > 1.0:
        raise DvaoError(
            f"cannot write {output}: the AO read back holds {bad} non-finite voxel(s) and spans "
            f"{lo:g}…{hi:g}; nothing was written"
        )
