"""How a hint marched on a 2× coarser grid differs from the ground truth, for four ways of making
the coarse grid and a first-sample offset (the design choices of ``dvao.ao.coarse``).

    python docs/research/coarse_hint_study.py data-build/denoise/train \\
        --match bone_ fibers_ LIDC2 heptane T1- stent carotid --offsets 1.5 2.5 \\
        --json docs/benchmarks/coarse-hint-study.json

For each denoiser item whose name starts with one of ``--match`` (training items: a design
study, never the validation set), the item's volume is resampled to its grid again and its
32-ray, step-1 hint marched on the grid twice as coarse, with the coarse grid made from

- ``opacity``: the mean opacity ``lut(intensity)`` of each 2³ block (classification, then
  averaging),
- ``classified-mean``: the opacity of each block's mean intensity (averaging, then
  classification),
- ``blend``: the mean of those two, each marched through an identity table (the coarse opacity
  interpolated along the rays), or
- ``intensity``: the mean intensity of each block, classified at each sample along the rays
  (``classified-mean`` at 2.5 is what ``dvao.ao.coarse`` does),

each at every ``--offsets`` first-sample distance (AO units; the ground truth's is 1.5,
``dvao.ao.coarse``'s 2.5 at a factor of 2). Printed:
per item, the mean AO bias (hint − ground truth) and MSE of each; then the means.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from dvao.ao import GROUND_TRUTH, monte_carlo_ao
from dvao.ao.coarse import IDENTITY, block_mean, coarse_settings, upsample
from dvao.data.denoise import read_item
from dvao.data.item import item_files
from dvao.tf import lookup
from dvao.tf.formats import tf_from_document
from dvao.volume import load_volume
from dvao.volume.grid import resample_to_grid


def main() -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("items", help="a folder of denoiser items")
    p.add_argument("--match", nargs="+", default=["bone_", "fibers_"])
    p.add_argument("--offsets", nargs="+", type=float, default=[1.5, 2.5])
    p.add_argument("--json", default=None)
    a = p.parse_args()
    hint = GROUND_TRUTH.replace(rays=32, step=1.0)
    volumes, rows = {}, []
    for f in item_files(a.items):
        if not any(Path(f).name.startswith(m) for m in a.match):
            continue
        item = read_item(f)
        meta = item["meta"]
        src = meta["source"]
        if src not in volumes:
            volumes[src] = load_volume(src)
        v = resample_to_grid(volumes[src], meta["grid"])
        lut = tf_from_document(meta["tf"]).lookup_table()
        gt = item["arrays"]["ao"]
        unit = min(v.spacing)
        diagonal = math.sqrt(sum((n * s) ** 2 for n, s in zip(v.shape, v.spacing)))
        mean_opacity = block_mean(lookup(lut, v.data), 2)
        classified_mean = lookup(lut, block_mean(v.data, 2))
        grids = {
            "opacity": (mean_opacity, IDENTITY),
            "classified-mean": (classified_mean, IDENTITY),
            "blend": (0.5 * (mean_opacity + classified_mean), IDENTITY),
            "intensity": (block_mean(v.data, 2), lut),
        }
        row = {"item": Path(f).name, "grid": meta["grid"], "tf": meta["tf_origin"]["family"]}
        for name, (coarse, table) in grids.items():
            for offset in a.offsets:
                settings = coarse_settings(hint, 2).replace(offset=offset)
                ao = monte_carlo_ao(
                    coarse,
                    table,
                    tuple(2 * s for s in v.spacing),
                    settings,
                    unit=unit,
                    diagonal=diagonal,
                )
                fine = upsample(ao, 2, v.shape)
                row[f"{name}@{offset:g}"] = {
                    "bias": float(fine.mean() - gt.mean()),
                    "mse": float(((fine - gt) ** 2).mean()),
                }
        rows.append(row)
        cells = " | ".join(
            f"{k} {r['bias']:+.3f} {r['mse']:.1e}" for k, r in row.items() if isinstance(r, dict)
        )
        print(f"{row['item'][:34]} {row['grid']} {row['tf']}: {cells}", flush=True)
    keys = [k for k in rows[0] if isinstance(rows[0][k], dict)] if rows else []
    means = {
        k: {
            "bias": float(np.mean([r[k]["bias"] for r in rows])),
            "abs_bias": float(np.mean([abs(r[k]["bias"]) for r in rows])),
            "mse": float(np.mean([r[k]["mse"] for r in rows])),
        }
        for k in keys
    }
    for k, m in means.items():
        print(f"mean {k}: bias {m['bias']:+.4f}, |bias| {m['abs_bias']:.4f}, MSE {m['mse']:.2e}")
    if a.json:
        Path(a.json).write_text(json.dumps({"items": rows, "means": means}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
