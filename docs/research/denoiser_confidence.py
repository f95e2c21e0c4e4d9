"""Does the denoiser's correction ratio (``dvao.nn.denoiser.correction_ratio``, from the
learned AO and its hint ``mc-16@1``) rank its bad items first? Over the pinned validation set at one grid: per item the ratio, the learned AO's
SSIM-2D, its hint's (MC-16@1) and MC-64's, against the cached 512-ray ground truth
(``dvao bench quality``'s items, scores and cache); then Spearman's ρ between the ratio and
(a) the SSIM-2D loss ``1 − SSIM-2D``, (b) the shortfall against the hint, (c) against MC-64.

    python docs/research/denoiser_confidence.py --data ../shared/data --grid 128 \\
        --cache data-build/gt-cache --json docs/benchmarks/denoiser-confidence.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    from scipy.stats import spearmanr

    from dvao.bench.quality import _grid_volume, ground_truth, items_from_set, score
    from dvao.infer import ambient_occlusion
    from dvao.nn.denoiser import correction_ratio
    from dvao.tf import lookup
    from dvao.volume.io import load_volume

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--set", type=Path, default=Path("docs/benchmarks/validation.json"))
    p.add_argument("--grid", default="128")
    p.add_argument("--cache", type=Path, default=None)
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    items, _ = items_from_set(args.set, args.data, None)
    rows = []
    for name, path, tfs in items:
        volume = _grid_volume(load_volume(path), args.grid)
        for tf_name, tf in tfs:
            gt, _ = ground_truth(volume, tf, args.cache)
            opacity = lookup(tf.lookup_table(), volume.data)
            learned = ambient_occlusion(volume, tf, "dvao", precision="float32").ao
            hint = ambient_occlusion(volume, tf, "mc-16@1").ao  # the denoiser's hint, bit for bit
            row = {
                "volume": name,
                "tf": tf_name,
                "correction_ratio": correction_ratio(learned, hint, 16, opacity),
                "dvao": score(learned, gt, opacity)["ssim2d"],
                "mc-16@1": score(hint, gt, opacity)["ssim2d"],
            }
            row["mc-64"] = score(ambient_occlusion(volume, tf, "mc-64").ao, gt, opacity)["ssim2d"]
            rows.append(row)
            print(
                f"{name:>10s} {tf_name:>10s} ratio {row['correction_ratio']:6.2f}  dvao "
                f"{row['dvao']:.3f}  hint {row['mc-16@1']:.3f}  mc-64 {row['mc-64']:.3f}",
                flush=True,
            )
    ratio = np.array([r["correction_ratio"] for r in rows])
    out = {"grid": args.grid, "items": len(rows), "rows": rows, "spearman": {}}
    for key, loss in {
        "1 - ssim2d": [1 - r["dvao"] for r in rows],
        "hint - dvao": [r["mc-16@1"] - r["dvao"] for r in rows],
        "mc-64 - dvao": [r["mc-64"] - r["dvao"] for r in rows],
    }.items():
        rho, pvalue = spearmanr(ratio, loss)
        out["spearman"][key] = {"rho": float(rho), "p": float(pvalue)}
        print(f"Spearman rho(ratio, {key}) = {rho:.2f} (p = {pvalue:.3f})")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
