"""Do the denoiser's confidence signals rank its bad items first? Over the pinned validation set
at one grid, per item, against the cached 512-ray ground truth (``dvao bench quality``'s items,
scores and cache): the learned AO's SSIM-2D, its hint's (MC-16@1) and MC-64's, and three signals
over the TF's box, each computed from the volume and TF alone (no ground truth):

- ``correction_ratio`` (``dvao.nn.denoiser.correction_ratio``): mean |AO − hint| over the
  hint's binomial standard-error bound;
- ``excess``: the correction's mean square ``mean((f(h₁) − h₁)²)`` over the hint's own noise
  estimated from a second, independent hint ``h₂`` (the same 16 Fibonacci rays under a random
  rotation, ``directions="rotated"``): ``mean((h₁ − h₂)²) / 2``. A network that removes only the
  hint's noise gives about 1 (plus the step-1 hint's bias); one that adds error gives more;
- ``disagreement``: how much of the hint's noise reaches the output,
  ``mean((f(h₁) − f(h₂))²) / mean((h₁ − h₂)²)`` (small where the network is in its element).

Also scored: ``hint pair``, the mean of the two hints (32 rays, a fallback that costs nothing more).
Then Spearman's ρ between each signal and (a) the SSIM-2D loss ``1 − SSIM-2D``, (b) the
shortfall against the hint, (c) against MC-64.

    python docs/research/denoiser_confidence.py --data ../shared/data --grid 128 \\
        --cache data-build/gt-cache --json docs/benchmarks/denoiser-confidence.json
    python docs/research/denoiser_confidence.py VOLUME ... --tfs 3 --grid 128  # other volumes
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from _items import add_item_arguments, chosen_items


def main(argv: list[str] | None = None) -> int:
    from scipy.stats import spearmanr

    from dvao.ao import GROUND_TRUTH, monte_carlo_ao
    from dvao.bench.quality import (
        _grid_volume,
        ground_truth,
        score,
    )
    from dvao.infer import ambient_occlusion
    from dvao.infer.denoiser import Denoiser
    from dvao.nn.denoiser import correction_ratio
    from dvao.tf import TEXELS, lookup, opacity_bounding_box
    from dvao.volume.io import load_volume

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_item_arguments(p)
    p.add_argument("--model", default="default", help="the denoiser (a model name or folder)")
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    items = chosen_items(args)
    net = Denoiser(args.model, precision="float32")
    method = "dvao" if args.model == "default" else f"dvao:{args.model}"
    rows = []
    for name, path, tfs in items:
        volume = _grid_volume(load_volume(path), args.grid)
        for tf_name, tf in tfs:
            gt, _ = ground_truth(volume, tf, args.cache)
            opacity = lookup(tf.lookup_table(), volume.data)
            learned = ambient_occlusion(volume, tf, method, precision="float32").ao
            hint = ambient_occlusion(volume, tf, "mc-16@1").ao  # the denoiser's hint, bit for bit
            lut = tf.lookup_table(TEXELS)
            turned = GROUND_TRUTH.replace(rays=16, step=1.0, directions="rotated", seed=1)
            hint2 = monte_carlo_ao(volume.data, lut, volume.spacing, turned)
            plain = monte_carlo_ao(
                volume.data, lut, volume.spacing, turned.replace(directions="fibonacci")
            )
            if not np.array_equal(plain, hint):
                raise SystemExit("the second hint is not marched as the first one is")
            f1, f2 = net.network(opacity, hint), net.network(opacity, hint2)
            if np.abs(f1 - learned).max() > 1e-4:
                raise SystemExit("the network on the hint is not what --method dvao gives")
            box = tuple(slice(lo, hi) for lo, hi in opacity_bounding_box(opacity))
            noise = float(np.mean((hint[box] - hint2[box]) ** 2))
            row = {
                "volume": name,
                "tf": tf_name,
                "correction_ratio": correction_ratio(learned, hint, 16, opacity),
                "excess": float(np.mean((f1[box] - hint[box]) ** 2)) / max(noise / 2, 1e-12),
                "disagreement": float(np.mean((f1[box] - f2[box]) ** 2)) / max(noise, 1e-12),
                "dvao": score(learned, gt, opacity)["ssim2d"],
                "mc-16@1": score(hint, gt, opacity)["ssim2d"],
            }
            row["hint pair"] = score((hint + hint2) / 2, gt, opacity)["ssim2d"]
            row["mc-64"] = score(ambient_occlusion(volume, tf, "mc-64").ao, gt, opacity)["ssim2d"]
            rows.append(row)
            print(
                f"{name:>10s} {tf_name:>10s} ratio {row['correction_ratio']:6.2f}  excess "
                f"{row['excess']:6.2f}  disagreement {row['disagreement']:6.3f}  dvao "
                f"{row['dvao']:.3f}  hint {row['mc-16@1']:.3f}  mc-64 {row['mc-64']:.3f}",
                flush=True,
            )
    out = {
        "command": " ".join(sys.argv),
        "model": args.model,
        "grid": args.grid,
        "items": len(rows),
        "rows": rows,
        "spearman": {},
    }
    for signal in ("correction_ratio", "excess", "disagreement"):
        values = [r[signal] for r in rows]
        out["spearman"][signal] = {}
        for key, loss in {
            "1 - ssim2d": [1 - r["dvao"] for r in rows],
            "hint - dvao": [r["mc-16@1"] - r["dvao"] for r in rows],
            "mc-64 - dvao": [r["mc-64"] - r["dvao"] for r in rows],
        }.items():
            rho, pvalue = spearmanr(values, loss)
            out["spearman"][signal][key] = {"rho": float(rho), "p": float(pvalue)}
            print(f"Spearman rho({signal}, {key}) = {rho:.2f} (p = {pvalue:.3f})")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
