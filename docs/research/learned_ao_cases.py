"""Pictures of the learned AO's best and worst validation items (for docs/learned-ao.md).

    .venv/bin/python docs/research/learned_ao_cases.py docs/benchmarks/quality.json ../shared/data 128 \
        docs/learned-ao-cases.png

Picks, among the benchmark's `dvao` records at the grid, the items with the lowest and highest
SSIM-2D; for each, shows the middle z-slice (of the TF box) of the 512-ray ground truth, MC-16@1
(the network's hint), the network's output, MC-64, and |output − ground truth| × 5.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from dvao.bench.quality import ground_truth
from dvao.infer import ambient_occlusion
from dvao.tf import lookup, opacity_bounding_box
from dvao.tf.formats import tf_from_document
from dvao.volume import load_volume
from dvao.volume.grid import resample_to_grid

bench, data, grid, out = (
    json.loads(Path(sys.argv[1]).read_text()),
    Path(sys.argv[2]),
    sys.argv[3],
    sys.argv[4],
)
vset = json.loads((Path(__file__).parents[2] / "docs/benchmarks/validation.json").read_text())
tfs = {(v["name"], t["name"]): (v["path"], t["tf"]) for v in vset["volumes"] for t in v["tfs"]}
recs = sorted(
    (r for r in bench["records"] if r["method"] == "dvao" and str(r["grid"]) == grid),
    key=lambda r: r["ssim2d"],
)
picks = [("worst", recs[0]), ("second worst", recs[1]), ("best", recs[-1])]
cols = [
    "ground truth (512 rays)",
    "MC-16@1 (the hint)",
    "learned (dvao)",
    "MC-64",
    "|dvao − GT| × 5",
]
fig, axes = plt.subplots(len(picks), len(cols), figsize=(3 * len(cols), 3.1 * len(picks)))
for row, (what, r) in zip(axes, picks):
    path, doc = tfs[(r["volume"], r["tf"])]
    v = resample_to_grid(load_volume(data / path), int(grid))
    tf = tf_from_document(doc)
    gt, _ = ground_truth(v, tf, Path("data-build/gt-cache"))
    mc8 = ambient_occlusion(v, tf, "mc-16@1").ao
    dv = ambient_occlusion(v, tf, "dvao").ao
    mc64 = ambient_occlusion(v, tf, "mc-64").ao
    box = opacity_bounding_box(lookup(tf.lookup_table(), v.data))
    z = (box[0][0] + box[0][1]) // 2
    sl = (z, slice(*box[1]), slice(*box[2]))
    for ax, img, title in zip(row, (gt, mc8, dv, mc64, np.abs(dv - gt) * 5), cols):
        ax.imshow(img[sl], cmap="gray", vmin=0, vmax=1)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(title, fontsize=8)
    row[0].set_ylabel(f"{what}: {r['volume']} / {r['tf']}\nSSIM-2D {r['ssim2d']:.3f}", fontsize=8)
fig.tight_layout()
fig.savefig(out, dpi=90)
print(f"wrote {out}")
