"""Training items for the AO denoiser: opacity, few-ray Monte Carlo hints and 512-ray ground truth.

Unlike the paper's items (:mod:`dvao.data.build`: crop to the TF's box, resize to N³), a denoiser
item is a whole volume resampled so that its longest axis has ``grid`` voxels — a scan in its own
right (:func:`dvao.volume.grid.resample_to_grid`): AO unit = its smallest spacing, reach = 10 % of
its diagonal. That is exactly what the network sees at inference, on any grid, so there is no
crop-to-cube stretching and no scale the network is not told about: the hint carries the reach.

One item = one ``.safetensors`` file (atomic), tensors float16 ``[Z, Y, X]``:

=============== ====================================================================
``opacity``     ``lut(intensity)``: the TF's opacity at each voxel (reference step)
``hint_K``      Monte Carlo AO with K Fibonacci rays (K in 4, 8, 16), same settings otherwise
``hint_K_stepS`` the same with K rays at step S (16 and 32 at step 1, 24 at 1.5; :func:`hint_key`)
``hint_K_stepS_cF`` marched on a grid F times as coarse: F = 2 (16, 32 rays), F = 4 (32, 64), step 1
``ao``          ground truth: 512 rays (``dvao.ao.GROUND_TRUTH``)
=============== ====================================================================

metadata ``dvao_denoise_item``: source path and sha256, grid, shape, spacing, TF document and how it
was drawn, seeds, timings. Items are deterministic given the dataset seed, the file's sha256 and
the item index, so an interrupted build resumes by skipping files that exist.

TFs are drawn per item from three families (:func:`draw_tf`): the paper's random generator
(trapezoids on histogram peaks), a single ramp, and a step — the shapes users make by hand.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dvao.atomic import atomic_write_bytes
from dvao.errors import DvaoError
from dvao.serialize import json_default

META_KEY = "dvao_denoise_item"
HINTS = (
    (4, 0.5),
    (8, 0.5),
    (16, 0.5),
    (16, 1.0),
    (32, 1.0),
    (24, 1.5),
    (16, 1.0, 2),
    (32, 1.0, 2),
    (32, 1.0, 4),
    (64, 1.0, 4),
)
"""``(rays, step[, coarsen])`` of the few-ray hints an item holds
(:func:`dvao.nn.denoiser.hint_key`; ``coarsen``: marched on a grid that many times coarser,
:mod:`dvao.ao.coarse`)."""
HINT_RAYS = (4, 8, 16)
"""Ray counts of the hints at the ground truth's step (the first items' set)."""


@dataclass(frozen=True)
class GridPlan:
    """How many items of a volume to build on grids drawn from ``[low, high]`` (longest axis)."""

    low: int
    high: int
    items: int
    first: int | None = None
    """Index of the range's first item; None: the one after the ranges before it."""


DEFAULT_PLAN = (
    GridPlan(48, 80, 10),
    GridPlan(80, 112, 3),
    GridPlan(112, 144, 1),
    GridPlan(160, 224, 0, first=1000),
)
"""Per volume: 10 items at 48–80 voxels, 3 at 80–112, 1 at 112–144, none at 160–224 unless asked
(cost grows as grid⁴: a 200-voxel item's ground truth takes about 6× a 130-voxel one's). The
large range's items are numbered from 1000 whatever the counts before it, so they can join a
folder of items of the other ranges, and a build that adds them leaves those as they are."""


def item_rng(seed: int, sha256: str, k: int) -> np.random.Generator:
    """The generator of item ``k`` of a volume (independent of build order)."""
    digest = hashlib.sha256(f"denoise:{int(seed)}:{sha256}:{int(k)}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little") >> 1)


def draw_tf(intensity: np.ndarray, rng: np.random.Generator):
    """A random TF for ``intensity`` (normalised): paper generator, ramp or step.

    Returns ``(tf, origin)`` where ``origin`` says how it was drawn. Ramps and steps start at a
    random quantile of the non-background voxels, so they always cut through the data.
    """
    from dvao.tf import TransferFunction, random_transfer_function

    family = str(rng.choice(["paper", "paper", "ramp", "step"]))
    if family == "paper":
        seed = int(rng.integers(0, 2**31))
        try:
            return random_transfer_function(intensity, seed), {"family": "paper", "seed": seed}
        except DvaoError:
            family = "ramp"  # no usable histogram peak: fall back to a ramp
    fg = intensity[intensity > 0.02]
    values = fg if fg.size > 100 else intensity.ravel()
    q = float(rng.uniform(0.3, 0.97))
    a = float(np.quantile(values, q))
    top = float(rng.uniform(0.3, 1.0))
    if family == "ramp":
        width = float(rng.uniform(0.02, 0.4))
        points = [(0.0, 0.0), (min(a, 0.98), 0.0), (min(a + width, 0.99), top), (1.0, top)]
    else:
        points = [(0.0, 0.0), (min(a, 0.98), 0.0), (min(a + 0.005, 0.99), top), (1.0, top)]
    tf = TransferFunction(points, [], name=f"{family}-{q:.3f}")
    return tf, {"family": family, "quantile": q, "opacity": top}


def build_item(volume, sha256: str, source: str, k: int, grid: int, seed: int) -> dict[str, Any]:
    """Arrays and metadata of item ``k`` of ``volume`` (normalised) on a grid of ``grid`` voxels."""
    from dvao.ao import GROUND_TRUTH, monte_carlo_ao
    from dvao.tf import lookup
    from dvao.tf.formats import tf_to_document
    from dvao.volume.grid import resample_to_grid

    rng = item_rng(seed, sha256, k)
    v = resample_to_grid(volume, grid)
    for _ in range(8):  # redraw TFs that leave (almost) nothing visible
        tf, origin = draw_tf(v.data, rng)
        lut = tf.lookup_table()
        opacity = lookup(lut, v.data)
        if float((opacity > 0.05).mean()) > 0.002:
            break
    else:
        raise DvaoError(f"{source}: no TF of 8 draws leaves anything visible")
    t0 = time.perf_counter()
    ao = monte_carlo_ao(v.data, lut, v.spacing, GROUND_TRUTH)
    timings = {"ground_truth": time.perf_counter() - t0}
    arrays = {"opacity": opacity, "ao": ao}
    arrays.update(compute_hints(v, lut, HINTS, timings))
    meta = {
        "source": source,
        "sha256": sha256,
        "k": k,
        "grid": grid,
        "shape": list(v.shape),
        "spacing": list(v.spacing),
        "seed": seed,
        "tf": tf_to_document(tf),
        "tf_origin": origin,
        "settings": GROUND_TRUTH.to_dict(),
        "hints": [list(h) for h in HINTS],
        "seconds": timings,
    }
    return {"arrays": arrays, "meta": meta}


def compute_hints(v, lut, hints, timings: dict | None = None) -> dict[str, np.ndarray]:
    """Monte Carlo hints ``{hint_key: AO}`` of a resampled volume ``v`` for ``(rays, step[,
    coarsen])``s: what the denoiser computes at inference for the same settings."""
    from dvao.ao import GROUND_TRUTH
    from dvao.ao.coarse import monte_carlo_ao_coarse
    from dvao.nn.denoiser import hint_key

    out = {}
    for rays, step, *coarsen in hints:
        factor = coarsen[0] if coarsen else 1
        key = hint_key(rays, step, factor)
        t0 = time.perf_counter()
        out[key] = monte_carlo_ao_coarse(
            v.data, lut, v.spacing, GROUND_TRUTH.replace(rays=rays, step=step), factor
        )
        if timings is not None:
            timings[key] = time.perf_counter() - t0
    return out


def add_missing_hints(path: str | Path, volume) -> bool:
    """Give an item built before :data:`HINTS` grew the hints it lacks (rewritten atomically).

    The item's grid, TF and source volume fix them; opacity and ground truth are kept as they are.
    Returns whether the file was rewritten.
    """
    from dvao.nn.denoiser import hint_key
    from dvao.tf.formats import tf_from_document
    from dvao.volume.grid import resample_to_grid

    item = read_item(path)
    missing = [h for h in HINTS if hint_key(*h) not in item["arrays"]]
    if not missing:
        return False
    meta = item["meta"]
    v = resample_to_grid(volume, meta["grid"])
    if list(v.shape) != meta["shape"]:
        raise DvaoError(f"{path}: its volume now resamples to {list(v.shape)}, not {meta['shape']}")
    lut = tf_from_document(meta["tf"]).lookup_table()
    item["arrays"].update(compute_hints(v, lut, missing, meta.setdefault("seconds", {})))
    meta["hints"] = [list(h) for h in HINTS]
    write_item(path, item)
    return True


def write_item(path: str | Path, item: dict[str, Any]) -> None:
    """Write an item (float16 volumes) atomically."""
    from safetensors.numpy import save

    tensors = {k: np.ascontiguousarray(a, dtype=np.float16) for k, a in item["arrays"].items()}
    meta = {META_KEY: json.dumps(item["meta"], default=json_default)}
    # Bytes through dvao.atomic (not safetensors' own temporary file, which is mode 0600).
    atomic_write_bytes(path, save(tensors, metadata=meta))


def read_item(path: str | Path) -> dict[str, Any]:
    """``{"arrays": {name: float32 array}, "meta": {...}}`` of an item file."""
    from safetensors import SafetensorError, safe_open

    try:
        with safe_open(str(path), framework="numpy") as f:
            meta = json.loads((f.metadata() or {})[META_KEY])
            arrays = {k: f.get_tensor(k).astype(np.float32) for k in f.keys()}
    except (SafetensorError, OSError, ValueError, KeyError) as exc:
        raise DvaoError(f"{path}: not a readable denoiser item ({exc})") from None
    return {"arrays": arrays, "meta": meta}


def _lacks_hints(path: Path) -> bool:
    from safetensors import SafetensorError, safe_open

    from dvao.nn.denoiser import hint_key

    try:
        with safe_open(str(path), framework="numpy") as f:
            keys = set(f.keys())
    except (SafetensorError, OSError) as exc:
        raise DvaoError(f"{path}: not a readable denoiser item ({exc})") from None
    return any(hint_key(*h) not in keys for h in HINTS)


def plan_items(plan=DEFAULT_PLAN, seed: int = 0, sha256: str = "") -> list[tuple[int, int]]:
    """``(k, grid)`` for every item of one volume: grids drawn per item from the plan's ranges."""
    out = []
    k = 0
    for part in plan:
        if part.first is not None:
            k = part.first
        for _ in range(part.items):
            rng = item_rng(seed + 7919, sha256, k)
            out.append((k, int(rng.integers(part.low, part.high + 1))))
            k += 1
    if len({k for k, _ in out}) != len(out):
        raise DvaoError("the plan's ranges give two items the same index")
    return out


def build_items(
    sources: list[str | Path],
    out: str | Path,
    plan=DEFAULT_PLAN,
    seed: int = 0,
    shard: tuple[int, int] = (0, 1),
    log=print,
) -> int:
    """Build every planned item of ``sources`` into ``out``; existing items are kept (resume).

    ``shard = (i, n)`` builds every n-th item starting at i, so n processes can share a build.
    Items written before :data:`HINTS` grew get the hints they lack. Returns the number of item
    files written (or rewritten) by this call.
    """
    from dvao.data.build import source_sha256
    from dvao.data.item import item_files
    from dvao.data.pinned import check_training_sources
    from dvao.volume import load_volume

    check_training_sources((str(s), source_sha256(s)) for s in map(Path, sources) if s.exists())
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = 0
    index = 0
    before = item_files(out)  # items of earlier builds (new ones get every hint when written)
    for src in sources:
        src = Path(src)
        try:
            sha = source_sha256(src)
            volume = None
            for k, grid in plan_items(plan, seed, sha):
                index += 1
                if (index - 1) % shard[1] != shard[0]:
                    continue
                name = f"{src.name.split('.')[0]}-{sha[:10]}-{k:03d}.safetensors"
                if (out / name).exists():
                    continue
                if volume is None:
                    volume = load_volume(src)
                t0 = time.perf_counter()
                item = build_item(volume, sha, str(src), k, grid, seed)
                write_item(out / name, item)
                written += 1
                log(f"{name}: grid {grid} {item['meta']['shape']} {time.perf_counter() - t0:.1f} s")
            # Items of this volume that lack a hint of HINTS (built by any plan) get it.
            for path in before:
                if not path.name.startswith(f"{src.name.split('.')[0]}-{sha[:10]}-"):
                    continue
                if shard[1] > 1 and int(path.stem.rsplit("-", 1)[-1]) % shard[1] != shard[0]:
                    continue
                if _lacks_hints(path):
                    volume = volume if volume is not None else load_volume(src)
                    if add_missing_hints(path, volume):
                        written += 1
                        log(f"{path.name}: hints added")
        except DvaoError as exc:
            log(f"skipped {src}: {exc}")
    return written
