"""Markdown tables of a quality-benchmark JSON: the summary per grid, the learned AO against
MC-64 and MC-16 (SSIM-2D ≥ MC-64's, MSE ≤ MC-16's, time ≤ half of MC-64's), its place on the
Monte Carlo quality–time front, and a per-volume breakdown.

    .venv/bin/python docs/research/quality_tables.py docs/benchmarks/quality.json [METHOD]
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
# Against the whole Monte Carlo front, both steps (mc-N and mc-N@S, no filter): the best Monte
# Carlo SSIM-2D within the learned method's time, and the fastest Monte Carlo at least as good.
print("| grid | learned SSIM-2D / s | best MC within its time | fastest MC at least as good |")
print("|---|---|---|---|")
for grid, m in s.items():
    if learned not in m:
        continue
    d = m[learned]
    mc = {k: v for k, v in m.items() if k.startswith("mc-") and "+" not in k}
    within = [(v["ssim2d"], k) for k, v in mc.items() if v["seconds"] <= d["seconds"]]
    better = [(v["seconds"], k) for k, v in mc.items() if v["ssim2d"] >= d["ssim2d"]]
    w = max(within, default=None)
    b = min(better, default=None)
    print(
        f"| {grid} | {d['ssim2d']:.4f} / {d['seconds']:.3f} | "
        + (f"{w[1]}: {w[0]:.4f}" if w else "none")
        + " | "
        + (f"{b[1]}: {mc[b[1]]['ssim2d']:.4f} in {b[0]:.3f} s" if b else "none")
        + " |"
    )
print()
methods = [
    learned,
    "mc-16@1",
    "mc-16",
    "mc-32",
    "mc-64",
    "mc-64@1",
    "dvao:denoiser-mc8",
    "dvao:paper",
]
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
