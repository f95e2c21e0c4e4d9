"""Does keeping the denoiser within its hint's Monte Carlo error help? A study on tune items.

The hint is a mean of ``rays`` values in [0, 1], so its standard error is at most
``σ = sqrt(h · (1 − h) / rays)`` (plus a floor of half a ray, ``1 / (2 · rays)``, where the hint is
0 or 1, as in :func:`dvao.nn.denoiser.correction_ratio`). The *guard* clamps the network's AO to
``hint ± k · σ``: a correction larger than the hint's own noise can explain is cut back. For each
``k`` this prints the mean SSIM-2D and MSE over the items, the number of items below their hint,
and the worst item's margin against its hint; ``--json`` writes every item's figures.

    .venv/bin/python docs/research/hint_guard_study.py data-build/denoise/tune \
        --model denoiser --k 0.5 1 2 3 4 inf --json docs/benchmarks/hint-guard-tune.json
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import torch

from dvao.metrics.evaluate import ao_metrics
from dvao.models import load
from dvao.nn.denoiser import hint_key


def guard(ao: np.ndarray, hint: np.ndarray, rays: int, k: float) -> np.ndarray:
    if math.isinf(k):
        return ao
    sigma = np.sqrt(np.clip(hint * (1 - hint), 0, None) / rays) + 1.0 / (2 * rays)
    return np.clip(ao, hint - k * sigma, hint + k * sigma)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("items", type=Path)
    p.add_argument("--model", default="denoiser")
    p.add_argument("--k", type=float, nargs="+", default=[0.5, 1, 2, 3, 4, math.inf])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--json", type=Path)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    from dvao.data.denoise import read_item
    from dvao.data.item import item_files

    m = load(a.model, kind="denoiser")
    net, cfg = m.network, m.config
    key = hint_key(cfg.hint_rays, cfg.hint_step, cfg.hint_coarsen)
    rows = []
    for f in item_files(a.items):
        arrays = read_item(f)["arrays"]
        op = arrays["opacity"].astype(np.float32)
        hint = arrays[key].astype(np.float32)
        gt = arrays["ao"].astype(np.float32)
        with torch.inference_mode():
            ao = net(torch.from_numpy(op)[None, None], torch.from_numpy(hint)[None, None])
        ao = ao.float()[0, 0].numpy()
        row = {"item": f.name, "hint": ao_metrics(hint, gt)}
        for k in a.k:
            row[f"k={k:g}"] = ao_metrics(guard(ao, hint, cfg.hint_rays, k), gt)
        rows.append(row)
        print(f.name, {n: round(v["ssim2d"], 4) for n, v in row.items() if n != "item"})
    summary = {}
    for name in ["hint", *(f"k={k:g}" for k in a.k)]:
        s = np.array([r[name]["ssim2d"] for r in rows])
        e = np.array([r[name]["mse"] for r in rows])
        margin = s - np.array([r["hint"]["ssim2d"] for r in rows])
        summary[name] = {
            "ssim2d": float(s.mean()),
            "mse": float(e.mean()),
            "below_hint": int((margin < 0).sum()),
            "worst_margin": float(margin.min()),
        }
    print("| guard | SSIM-2D | MSE | items below their hint | worst item − its hint |")
    print("|---|---|---|---|---|")
    for name, v in summary.items():
        print(
            f"| {name} | {v['ssim2d']:.4f} | {v['mse']:.2e} | {v['below_hint']}/{len(rows)} | "
            f"{v['worst_margin']:+.4f} |"
        )
    if a.json:
        doc = {"items": str(a.items), "model": a.model, "summary": summary, "rows": rows}
        a.json.write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
