"""Does a decorrelated hint pay? The fast kernel casts one shared direction set from every voxel,
so the hint's error is a smooth, structured function of the opacity that the network must
unlearn; with a direction set drawn per voxel (one of K rotations of the same 16 Fibonacci
rays, the rotation picked at random per voxel) the error turns into noise that neighbouring
voxels do not share, which a convolutional denoiser can average away. Measured here without
fast-kernel support: the one-ray-at-a-time oracle (``dvao.ao.reference.plain_monte_carlo_ao``
with ``direction_sets``) writes the hints, the default network is fine-tuned on them,
and both hints are scored on whole-grid tune items.

    # 1. items: the same training items with ``hint_16_step1`` replaced by the decorrelated hint
    python docs/research/decorrelated_hints.py items data-build/denoise/train-mix2 OUT
    # 2. train: dvao denoiser train OUT ... --init src/dvao/models/denoiser (as the control)
    # 3. curves: the runs' tune validations
    python docs/research/decorrelated_hints.py curves shipped=runs/denoiser-ph2 voxel=RUN ... --json OUT
    # 4. score: whole-grid tune items, each model on its own kind of hint
    python docs/research/decorrelated_hints.py score VOLUME ... --tfs 3 --grid 128 \\
        --cache data-build/gt-cache --model shared=MODEL --model decorrelated=MODEL --json OUT
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from _items import add_item_arguments, chosen_items

ROTATIONS = 64
"""Rotations of the 16-ray set drawn from SO(3); each voxel uses one of them."""


def per_voxel_hint(
    intensity, lut, spacing, rays=16, step=1.0, rotations=ROTATIONS, seed=0, pattern="voxel"
):
    """MC-``rays`` at ``step`` (the ground truth's settings otherwise) with the direction set of
    each voxel one of ``rotations`` rotations of the Fibonacci set, picked at random per voxel
    (``pattern="voxel"``), per group of 4 rows ``(k, j … j+3)`` (``"rows"``: the unit the fast
    kernel's row groups share tables in) or per tile of 4 rows × 16 voxels along x (``"tiles"``,
    the fast kernel's SIMD tile); ``rotations=1``: the plain Fibonacci set, the fast
    kernel's hint."""
    from dvao.ao import GROUND_TRUTH
    from dvao.ao.directions import fibonacci_directions, rotated_fibonacci_directions
    from dvao.ao.reference import plain_monte_carlo_ao

    settings = GROUND_TRUTH.replace(rays=rays, step=step)
    if rotations == 1:
        dirs = fibonacci_directions(rays)[None]
    else:
        dirs = np.stack(
            [rotated_fibonacci_directions(rays, seed * 1000 + r) for r in range(rotations)]
        )
    rng = np.random.default_rng(seed)
    if pattern == "voxel":
        which = rng.integers(0, len(dirs), intensity.shape).astype(np.int32)
    elif pattern in ("rows", "tiles"):
        Z, Y, X = intensity.shape
        wide = 1 if pattern == "rows" else -(-X // 16)
        groups = rng.integers(0, len(dirs), (Z, -(-Y // 4), wide)).astype(np.int32)
        groups = np.repeat(groups, 4, axis=1)[:, :Y]
        if pattern == "rows":
            which = np.broadcast_to(groups, (Z, Y, X))
        else:
            which = np.repeat(groups, 16, axis=2)[:, :, :X]
        which = np.ascontiguousarray(which)
    else:
        raise ValueError(f"unknown pattern {pattern!r}")
    return plain_monte_carlo_ao(intensity, lut, spacing, settings, direction_sets=(dirs, which))


def _scalar_kernel():
    """A per-voxel marcher in float32 over a zero-padded copy (no bounds checks, ``prange`` over
    slices): what a plain scalar kernel costs, against the fast kernel's shared-direction tiles."""
    from numba import njit, prange

    @njit(parallel=True, fastmath=False, cache=True)
    def kernel(vp, lut, sets, which, s, box, offset, step, n_samples, early_stop):
        Z, Y, X = vp.shape[0] - 2, vp.shape[1] - 2, vp.shape[2] - 2
        n = lut.shape[0]
        top = np.float32(n - 1)
        out = np.empty((Z, Y, X), np.float32)
        one = np.float32(1.0)
        for k in prange(Z):
            for j in range(Y):
                for i in range(X):
                    dirs = sets[which[k, j, i]]
                    total = np.float32(0.0)
                    for r in range(dirs.shape[0]):
                        # index-space position of sample m: (centre + t d) / s - 0.5, padded + 1
                        ux = np.float32(dirs[r, 0] / s[2])
                        uy = np.float32(dirs[r, 1] / s[1])
                        uz = np.float32(dirs[r, 2] / s[0])
                        occ = np.float32(0.0)
                        for m in range(n_samples):
                            if occ >= early_stop:
                                break
                            t = offset + m * step
                            px = (i + 0.5) * s[2] + t * dirs[r, 0]
                            py = (j + 0.5) * s[1] + t * dirs[r, 1]
                            pz = (k + 0.5) * s[0] + t * dirs[r, 2]
                            if not (0.0 < px < box[2] and 0.0 < py < box[1] and 0.0 < pz < box[0]):
                                break
                            qx = np.float32(i + 1) + np.float32(t) * ux
                            qy = np.float32(j + 1) + np.float32(t) * uy
                            qz = np.float32(k + 1) + np.float32(t) * uz
                            x0, y0, z0 = int(qx), int(qy), int(qz)
                            fx, fy, fz = qx - x0, qy - y0, qz - z0
                            c00 = vp[z0, y0, x0] + fx * (vp[z0, y0, x0 + 1] - vp[z0, y0, x0])
                            c01 = vp[z0, y0 + 1, x0] + fx * (
                                vp[z0, y0 + 1, x0 + 1] - vp[z0, y0 + 1, x0]
                            )
                            c10 = vp[z0 + 1, y0, x0] + fx * (
                                vp[z0 + 1, y0, x0 + 1] - vp[z0 + 1, y0, x0]
                            )
                            c11 = vp[z0 + 1, y0 + 1, x0] + fx * (
                                vp[z0 + 1, y0 + 1, x0 + 1] - vp[z0 + 1, y0 + 1, x0]
                            )
                            c0 = c00 + fy * (c01 - c00)
                            c1 = c10 + fy * (c11 - c10)
                            v = min(max(c0 + fz * (c1 - c0), np.float32(0.0)), one)
                            pos = v * top
                            tt = min(int(pos), n - 2)
                            a = lut[tt] + (pos - tt) * (lut[tt + 1] - lut[tt])
                            occ = occ + (one - occ) * a
                        total += one - occ
                    out[k, j, i] = total / dirs.shape[0]
        return out

    return kernel


def scalar_hint(intensity, lut, spacing, sets, which, rays=16, step=1.0):
    """:func:`per_voxel_hint`'s AO with :func:`_scalar_kernel` (float32) instead of the oracle."""
    from dvao.ao import GROUND_TRUTH
    from dvao.ao.settings import check_inputs, corrected_lut, ray_geometry

    settings = GROUND_TRUTH.replace(rays=rays, step=step)
    intensity, lut = check_inputs(intensity, lut)
    geo = ray_geometry(intensity.shape, spacing, settings)
    vp = np.pad(intensity, 1)
    return _scalar_kernel()(
        vp,
        corrected_lut(lut, settings),
        np.ascontiguousarray(sets, dtype=np.float64),
        np.ascontiguousarray(which, dtype=np.int32),
        np.array(geo.world_spacing),
        np.array(geo.box),
        geo.offset,
        geo.step,
        geo.samples,
        np.float32(settings.early_stop),
    )


def time_kernels(volume_path: str, grid: str, repeats: int, out: Path | None) -> int:
    """Seconds of the shared-direction fast kernel and of the scalar float32 per-voxel march of
    the same MC-16@1 (a random TF; ``dvao.bench``'s harness: one warm-up, median and range of
    ``repeats``, one after the other in one process), the oracle's per-voxel march once, and the largest
    difference of the two per-voxel ones."""
    import os
    import time

    from dvao.ao import GROUND_TRUTH, monte_carlo_ao
    from dvao.ao.directions import rotated_fibonacci_directions
    from dvao.ao.reference import plain_monte_carlo_ao
    from dvao.bench._method import machine_info, measure, write_json
    from dvao.bench.quality import _grid_volume
    from dvao.tf import random_transfer_function
    from dvao.volume.io import load_volume

    v = _grid_volume(load_volume(volume_path), grid)
    lut = random_transfer_function(v.data, 1).lookup_table()
    st = GROUND_TRUTH.replace(rays=16, step=1.0)
    sets = np.stack([rotated_fibonacci_directions(16, 1000 + r) for r in range(ROTATIONS)])
    which = np.random.default_rng(1).integers(0, ROTATIONS, v.shape)
    fast = measure(lambda: monte_carlo_ao(v.data, lut, v.spacing, st), repeats=repeats)
    scalar = measure(lambda: scalar_hint(v.data, lut, v.spacing, sets, which), repeats=repeats)
    t0 = time.perf_counter()
    oracle = plain_monte_carlo_ao(v.data, lut, v.spacing, st, direction_sets=(sets, which))
    t_oracle = time.perf_counter() - t0
    diff = float(np.abs(scalar_hint(v.data, lut, v.spacing, sets, which) - oracle).max())
    print(
        f"{v.shape}: fast (shared set) {fast.median:.3f} s ({fast.min:.3f}–{fast.max:.3f}), "
        f"scalar per-voxel {scalar.median:.3f} s ({scalar.min:.3f}–{scalar.max:.3f}; "
        f"{scalar.median / fast.median:.1f}x), oracle per-voxel {t_oracle:.2f} s (one run); "
        f"scalar vs oracle max |diff| {diff:.1e}"
    )
    if out:
        write_json(
            out,
            {
                "command": " ".join(sys.argv),
                "machine": machine_info(),
                "threads": os.environ.get("NUMBA_NUM_THREADS"),
                "shape": list(v.shape),
                "fast_shared_set": fast.to_dict(),
                "scalar_per_voxel": scalar.to_dict(),
                "oracle_per_voxel_seconds": t_oracle,
                "ratio_scalar_to_fast": scalar.median / fast.median,
                "scalar_vs_oracle_max_abs": diff,
            },
        )
    return 0


def items(src: Path, out: Path, pattern: str = "voxel") -> int:
    """Copy every item of ``src`` into ``out`` with ``hint_16_step1`` decorrelated (the item's
    intensities rebuilt from its source, checked against its stored opacity)."""
    from dvao.data.denoise import read_item, write_item
    from dvao.tf import lookup
    from dvao.tf.formats import tf_from_document
    from dvao.volume import load_volume
    from dvao.volume.grid import resample_to_grid

    out.mkdir(parents=True, exist_ok=True)
    cache: dict[str, object] = {}
    for n, path in enumerate(sorted(src.glob("*.safetensors"))):
        target = out / path.name
        if target.exists():
            continue
        item = read_item(path)
        meta = item["meta"]
        if meta["source"] not in cache:
            cache.clear()
            cache[meta["source"]] = load_volume(meta["source"])
        v = resample_to_grid(cache[meta["source"]], int(meta["grid"]))
        lut = tf_from_document(meta["tf"]).lookup_table()
        opacity = item["arrays"]["opacity"].astype(np.float32)
        if v.data.shape != opacity.shape or np.abs(lookup(lut, v.data) - opacity).max() > 2e-3:
            raise SystemExit(f"{path.name}: the rebuilt volume does not give the item's opacity")
        arrays = dict(item["arrays"])
        arrays["hint_16_step1"] = per_voxel_hint(
            v.data, lut, v.spacing, seed=n, pattern=pattern
        ).astype(np.float16)
        meta = {
            **meta,
            "hint_16_step1": f"decorrelated: {ROTATIONS} rotations per {pattern}, seed {n}",
        }
        write_item(target, {"arrays": arrays, "meta": meta})
        print(f"{path.name}: {v.data.shape}", flush=True)
    return 0


def score_items(args) -> int:
    from dvao.atomic import atomic_write_text
    from dvao.bench.quality import (
        _grid_volume,
        ground_truth,
        score,
    )
    from dvao.infer.denoiser import Denoiser
    from dvao.tf import lookup
    from dvao.volume.io import load_volume

    models = dict(m.split("=", 1) for m in args.model)
    nets = {k: Denoiser(v, precision="float32") for k, v in models.items()}
    rows = []
    for name, path, tfs in chosen_items(args):
        volume = _grid_volume(load_volume(path), args.grid)
        for tf_name, tf in tfs:
            gt, _ = ground_truth(volume, tf, args.cache)
            lut = tf.lookup_table()
            opacity = lookup(lut, volume.data)
            kinds = {label.split("-")[0] for label in nets} | {"shared"}
            hints = {
                kind: per_voxel_hint(
                    volume.data,
                    lut,
                    volume.spacing,
                    rotations=1 if kind == "shared" else ROTATIONS,
                    seed=1,
                    pattern=kind if kind in ("rows", "tiles") else "voxel",
                )
                for kind in sorted(kinds)
            }
            row = {"volume": name, "tf": tf_name}
            for kind, h in hints.items():
                row[f"hint {kind}"] = score(h, gt, opacity)
            for label, net in nets.items():
                kind = label.split("-")[0]
                row[label] = score(net.network(opacity, hints[kind]), gt, opacity)
            rows.append(row)
            print(
                f"{name:>12s} {tf_name:>9s} "
                + "  ".join(
                    f"{k} {v['ssim2d']:.4f}/{v['mse']:.1e}"
                    for k, v in row.items()
                    if isinstance(v, dict)
                ),
                flush=True,
            )
    keys = [k for k in rows[0] if isinstance(rows[0][k], dict)]
    summary = {
        k: {m: float(np.mean([r[k][m] for r in rows])) for m in ("ssim2d", "mse")} for k in keys
    }
    for k, s in summary.items():
        print(f"{k:>24s}: SSIM-2D {s['ssim2d']:.4f}  MSE {s['mse']:.2e}")
    if args.json:
        out = {
            "command": " ".join(sys.argv),
            "models": models,
            "grid": args.grid,
            "items": len(rows),
            "summary": summary,
            "rows": rows,
        }
        atomic_write_text(args.json, json.dumps(out, indent=2) + "\n")
    return 0


def curves(runs: list[str], out: Path | None) -> int:
    """The tune validations of fine-tune runs (``LABEL=RUN_FOLDER``), from their ``log.jsonl``."""
    from dvao.atomic import atomic_write_text

    doc = {"command": " ".join(sys.argv), "runs": {}}
    for spec in runs:
        label, folder = spec.split("=", 1)
        lines = (json.loads(line) for line in (Path(folder) / "log.jsonl").open())
        doc["runs"][label] = [
            {
                "step": r["step"],
                **{k: r["val"][k] for k in ("ssim2d", "mse", "hint_ssim2d", "hint_mse")},
            }
            for r in lines
            if "val" in r
        ]
        best = max(doc["runs"][label], key=lambda r: r["ssim2d"])
        print(
            f"{label:>12s}: best step {best['step']}, SSIM-2D {best['ssim2d']:.4f}, MSE {best['mse']:.2e}"
        )
    if out:
        atomic_write_text(out, json.dumps(doc, indent=1) + "\n")
    return 0


def compare(score_json: Path, mc64_json: Path, grid: str) -> int:
    """Per model of a ``score`` JSON: mean SSIM-2D and MSE, the worst item, and the items below
    its own hint and below MC-64 on that item (MC-64 read from a ``dvao bench quality`` JSON's
    records at ``grid``, or from the rows of ``denoiser_confidence.py``'s JSON)."""
    doc = json.loads(score_json.read_text())
    ref = json.loads(mc64_json.read_text())
    if "records" in ref:
        mc = {
            (r["volume"], r["tf"]): r["ssim2d"]
            for r in ref["records"]
            if r["method"] == "mc-64" and str(r["grid"]) == grid
        }
    else:
        mc = {(r["volume"], r["tf"]): r["mc-64"] for r in ref["rows"]}
    rows = doc["rows"]
    models = [k for k in rows[0] if isinstance(rows[0][k], dict) and not k.startswith("hint ")]
    for m in models:
        hint = "hint " + m.split("-")[0]  # each model reads its kind of hint
        s = [r[m]["ssim2d"] for r in rows]
        below_hint = [
            f"{r['volume']}/{r['tf']}" for r in rows if r[m]["ssim2d"] < r[hint]["ssim2d"]
        ]
        below_mc = [r for r in rows if r[m]["ssim2d"] < mc[(r["volume"], r["tf"])]]
        print(
            f"{m:>12s}: SSIM-2D {np.mean(s):.4f}, MSE {np.mean([r[m]['mse'] for r in rows]):.2e}, "
            f"worst {min(s):.3f}, below its hint {len(below_hint)} {below_hint}, "
            f"below MC-64 {len(below_mc)} of {len(rows)}"
        )
    print(f"{'MC-64':>12s}: SSIM-2D {np.mean([mc[(r['volume'], r['tf'])] for r in rows]):.4f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("items")
    a.add_argument("src", type=Path)
    a.add_argument("out", type=Path)
    a.add_argument("--pattern", choices=("voxel", "rows", "tiles"), default="voxel")
    b = sub.add_parser("score")
    add_item_arguments(b)
    b.add_argument(
        "--model",
        action="append",
        default=[],
        help="LABEL=MODEL; a label starting 'shared' reads the shared-set hint, "
        "'decorrelated' the per-voxel one, 'rows' and 'tiles' those patterns",
    )
    b.add_argument("--json", type=Path)
    t = sub.add_parser("time")
    t.add_argument("volume")
    t.add_argument("--grid", default="128")
    t.add_argument("--repeats", type=int, default=3)
    t.add_argument("--json", type=Path)
    q = sub.add_parser("compare")
    q.add_argument("score_json", type=Path)
    q.add_argument("mc64_json", type=Path)
    q.add_argument("--grid", default="128")
    c = sub.add_parser("curves")
    c.add_argument("runs", nargs="+", help="LABEL=RUN_FOLDER")
    c.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    if args.cmd == "time":
        return time_kernels(args.volume, args.grid, args.repeats, args.json)
    if args.cmd == "compare":
        return compare(args.score_json, args.mc64_json, args.grid)
    if args.cmd == "curves":
        return curves(args.runs, args.json)
    if args.cmd == "items":
        return items(args.src, args.out, args.pattern)
    return score_items(args)


if __name__ == "__main__":
    sys.exit(main())
