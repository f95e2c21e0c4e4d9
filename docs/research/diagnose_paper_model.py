"""How the paper's network (the shipped `dvao:paper`) fails: error against AO reach in its grid's
voxels and against crop anisotropy, on the pinned validation set at one grid.

    .venv/bin/python docs/research/diagnose_paper_model.py docs/benchmarks/quality.json ../shared/data 128

For every (volume, TF) record of `dvao:paper` in the benchmark JSON: the crop box the network
sees (the TF's non-transparent box), resized to 64³; the AO reach (10 % of the grid's diagonal)
measured in voxels of that 64³ grid along its finest axis; the crop's anisotropy (longest / shortest
physical side); and the record's SSIM-2D and MSE. Prints the rows and Spearman's ρ of each factor
against SSIM-2D and MSE.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from dvao.tf.crop import crop_to_tf
from dvao.tf.formats import tf_from_document
from dvao.volume import load_volume
from dvao.volume.grid import resample_to_grid

bench, data, grid = json.loads(Path(sys.argv[1]).read_text()), Path(sys.argv[2]), sys.argv[3]
vset = json.loads((Path(__file__).parents[2] / "docs/benchmarks/validation.json").read_text())
tfs = {(v["name"], t["name"]): (v["path"], t["tf"]) for v in vset["volumes"] for t in v["tfs"]}
rows = []
for r in bench["records"]:
    if r["method"] != "dvao:paper" or str(r["grid"]) != grid:
        continue
    path, doc = tfs[(r["volume"], r["tf"])]
    v = resample_to_grid(load_volume(data / path), int(grid))
    c = crop_to_tf(v.data, tf_from_document(doc), 64)
    sides = [(hi - lo) * s for (lo, hi), s in zip(c.box, v.spacing)]  # mm
    diag = math.sqrt(sum((n * s) ** 2 for n, s in zip(v.shape, v.spacing)))
    reach_vox = 0.1 * diag / (max(sides) / 64)  # in 64-grid voxels along the longest crop side
    rows.append((r["volume"], r["tf"], reach_vox, max(sides) / min(sides), r["ssim2d"], r["mse"]))
print("| volume | TF | reach (64-grid voxels) | crop anisotropy | SSIM-2D | MSE |")
print("|---|---|---|---|---|---|")
for row in sorted(rows, key=lambda x: x[2]):
    print(f"| {row[0]} | {row[1]} | {row[2]:.1f} | {row[3]:.2f} | {row[4]:.3f} | {row[5]:.2e} |")
a = np.array([x[2:] for x in rows])
for i, name in ((0, "reach"), (1, "anisotropy")):
    print(
        f"Spearman {name}: SSIM-2D ρ = {spearmanr(a[:, i], a[:, 2])[0]:+.2f}, "
        f"MSE ρ = {spearmanr(a[:, i], a[:, 3])[0]:+.2f} ({len(rows)} items)"
    )
