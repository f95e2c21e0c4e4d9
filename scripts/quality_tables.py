"""Markdown tables of a quality-benchmark JSON: the summary per grid, the learned-AO target check
(issue "A learned AO that beats Monte Carlo at equal time") and a per-volume breakdown.

    .venv/bin/python scripts/quality_tables.py docs/benchmarks/quality.json [METHOD]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from dvao.bench.quality import table

doc = json.loads(Path(sys.argv[1]).read_text())
learned = sys.argv[2] if len(sys.argv) > 2 else "dvao"
s = doc["summary"]
print(table(s))
print()
print("| grid | learned SSIM-2D ≥ MC-64's | learned MSE ≤ MC-16's | learned s ≤ ½ MC-64's |")
print("|---|---|---|---|")
for grid, m in s.items():
    if learned not in m or "mc-64" not in m or "mc-16" not in m:
        continue
    d, m64, m16 = m[learned], m["mc-64"], m["mc-16"]
    print(
        f"| {grid} | {d['ssim2d']:.4f} vs {m64['ssim2d']:.4f}: "
        f"{'yes' if d['ssim2d'] >= m64['ssim2d'] else 'no'} | {d['mse']:.2e} vs {m16['mse']:.2e}: "
        f"{'yes' if d['mse'] <= m16['mse'] else 'no'} | {d['seconds']:.3f} vs "
        f"{m64['seconds'] / 2:.3f}: {'yes' if d['seconds'] <= m64['seconds'] / 2 else 'no'} |"
    )
print()
methods = [learned, "mc-8", "mc-16", "mc-32", "mc-64", "mc-8+filter", "dvao:paper"]
print("| grid | volume | " + " | ".join(methods) + " |")
print("|---|---|" + "---|" * len(methods))
recs = doc["records"]
for grid in s:
    for vol in dict.fromkeys(r["volume"] for r in recs):
        row = []
        for m in methods:
            v = [r["ssim2d"] for r in recs if r["volume"] == vol and str(r["grid"]) == grid
                 and r["method"] == m]  # fmt: skip
            row.append(f"{np.mean(v):.3f}" if v else "–")
        if any(x != "–" for x in row):
            print(f"| {grid} | {vol} | " + " | ".join(row) + " |")
