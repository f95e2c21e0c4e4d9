"""Fit the guided-filter baseline's (radius, eps) per hint ray count on TRAINING items only.

    .venv/bin/python scripts/fit_guided_filter.py data-build/denoise/train [MAX_ITEMS]

Prints, per ray count, the mean SSIM-2D (TF box) of every (radius, eps) and the best pair; the
pairs go into ``dvao.ao.filter.FITTED`` by hand.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from dvao.ao.filter import guided_filter
from dvao.bench.quality import score
from dvao.data.denoise import read_item

folder, n = Path(sys.argv[1]), int(sys.argv[2]) if len(sys.argv) > 2 else 40
files = sorted(folder.glob("*.safetensors"))[
    :: max(1, len(sorted(folder.glob("*.safetensors"))) // n)
][:n]
items = [read_item(f)["arrays"] for f in files]
for rays in (4, 8, 16):
    results = {}
    for radius in (1, 2, 3):
        for eps in (1e-2, 3e-2, 1e-1, 3e-1):
            s = []
            for a in items:
                q = guided_filter(a[f"hint_{rays}"], a["opacity"], radius, eps)
                s.append(score(q, a["ao"], a["opacity"])["ssim2d"])
            results[(radius, eps)] = float(np.mean(s))
    base = np.mean([score(a[f"hint_{rays}"], a["ao"], a["opacity"])["ssim2d"] for a in items])
    best = max(results, key=results.get)
    print(
        f"rays {rays}: unfiltered {base:.4f}; best radius {best[0]} eps {best[1]:g}: {results[best]:.4f}"
    )
    print("   ", {f"{r},{e:g}": round(v, 4) for (r, e), v in results.items()})
