"""Export a denoiser run's best weights as a shipped model folder, with its training curves.

    .venv/bin/python scripts/export_denoiser.py runs/denoiser-mc8 src/dvao/models/denoiser

Copies RUN/best (model.safetensors, config.json) and writes curves.csv and curves.png from
RUN/last.json's history (tune-split scores every eval_every steps). Commit the folder, never the
run's checkpoints.
"""

from __future__ import annotations

import csv
import json
import shutil
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

run, out = Path(sys.argv[1]), Path(sys.argv[2])
out.mkdir(parents=True, exist_ok=True)
for name in ("model.safetensors", "config.json"):
    shutil.copy2(run / "best" / name, out / name)
history = json.loads((run / "last.json").read_text())["history"]
model = json.loads((run / "best" / "config.json").read_text())["model"]
hint = f"MC-{model['hint_rays']}" + (
    f"@{model['hint_step']:g}" if model.get("hint_step", 0.5) != 0.5 else ""
)
keys = ["step", "minutes", "loss", "lr", "ssim2d", "ssim3d", "mse", "hint_ssim2d", "hint_mse"]
with open(out / "curves.csv", "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(keys)
    for h in history:
        w.writerow([h[k] for k in keys])
fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.4))
steps = [h["step"] for h in history]
a.plot(steps, [h["loss"] for h in history])
a.set_xlabel("step")
a.set_ylabel("training loss (DSSIM-2D + 10·MSE)")
b.plot(steps, [h["ssim2d"] for h in history], label="model")
b.plot(steps, [h["hint_ssim2d"] for h in history], "--", label=f"its {hint} hint")
b.set_xlabel("step")
b.set_ylabel("tune-split SSIM-2D")
b.legend()
fig.tight_layout()
fig.savefig(out / "curves.png", dpi=100)
print(f"exported {run / 'best'} → {out}")
