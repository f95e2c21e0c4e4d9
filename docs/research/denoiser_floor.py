"""Where the learned AO's remaining error lives, and whether a per-voxel blend with its hint
removes some of it. Per item (volume × TF at one grid, against the cached 512-ray ground truth,
over the TF's box as ``dvao bench quality`` scores):

- the MSE of the learned AO ``f`` and of its hint ``h`` (MC-16@1), split by the hint's value
  (bins of ``h``) so that the error on nearly open or nearly closed voxels, where the hint's
  Monte Carlo noise is small, shows apart from the rest;
- the error's parts: its mean (the level), its smooth part (a Gaussian of σ = 2 voxels of the
  residual ``f − gt``) and what is left (fine structure, noise), and the stride-2 pattern: the
  spread of the residual's mean over the eight parities ``(z, y, x) mod 2`` (the footprint a
  transposed 2³ convolution leaves);
- blends ``f + w (h − f)`` with ``w = c / (c + σ²)``, ``σ² = max(h (1 − h), ε) / 16`` the hint's
  binomial variance bound (the weight on the hint is large where its noise is small), for
  several ``c``: SSIM-2D and MSE per ``c``.

    python docs/research/denoiser_floor.py VOLUME ... --tfs 3 --grid 128 \\
        --cache data-build/gt-cache --json OUT.json
    python docs/research/denoiser_floor.py --data ../shared/data --grid 128 --cache ... # the set
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from _items import add_item_arguments, chosen_items

BLENDS = (0.0, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3)
BINS = ((0.0, 0.05), (0.05, 0.5), (0.5, 0.95), (0.95, 1.0001))


def parts(residual: np.ndarray) -> dict[str, float]:
    """The mean square of ``residual`` and of its level, smooth and fine parts and the share of
    its stride-2 parity pattern."""
    from scipy.ndimage import gaussian_filter

    total = float(np.mean(residual**2))
    level = float(np.mean(residual)) ** 2
    smooth = gaussian_filter(residual, 2.0, mode="nearest")
    fine = residual - smooth
    n = [s - s % 2 for s in residual.shape]
    r = residual[: n[0], : n[1], : n[2]]
    parity = np.array(
        [r[i::2, j::2, k::2].mean() for i in range(2) for j in range(2) for k in range(2)]
    )
    return {
        "mse": total,
        "level": level,
        "smooth": float(np.mean((smooth - np.mean(residual)) ** 2)),
        "fine": float(np.mean(fine**2)),
        "parity": float(np.mean((parity - parity.mean()) ** 2)),
    }


def error_summary(rows: list[dict]) -> dict:
    """Medians over the items of each part's share of the learned AO's MSE, and per bin of the
    hint's value: the voxels' and the squared error's mean shares, the median MSEs."""
    out = {"parts": {}, "bins": []}
    for k in ("level", "smooth", "fine", "parity"):
        shares = [r["learned"][k] / r["learned"]["mse"] for r in rows]
        out["parts"][k] = {"median": float(np.median(shares)), "max": float(max(shares))}
        print(f"{k:>7s} share of the MSE: median {np.median(shares):.3f}, max {max(shares):.3f}")
    for i in range(len(rows[0]["bins"])):
        b = [r["bins"][i] for r in rows]
        entry = {
            "hint_range": b[0]["hint_range"],
            "voxels": float(np.mean([x["share"] for x in b])),
            "squared_error": float(np.mean([x["learned_sse_share"] for x in b])),
            "learned_mse": float(np.median([x["learned_mse"] for x in b if x["learned_mse"]])),
            "hint_mse": float(np.median([x["hint_mse"] for x in b if x["hint_mse"]])),
        }
        out["bins"].append(entry)
        print(
            f"hint in {entry['hint_range']}: {entry['voxels']:.0%} of the voxels, "
            f"{entry['squared_error']:.0%} of the squared error, MSE learned "
            f"{entry['learned_mse']:.1e} hint {entry['hint_mse']:.1e} (medians)"
        )
    return out


def main(argv: list[str] | None = None) -> int:
    from dvao.atomic import atomic_write_text
    from dvao.bench.quality import (
        _grid_volume,
        _widen,
        ground_truth,
        score,
    )
    from dvao.infer import ambient_occlusion
    from dvao.tf import lookup, opacity_bounding_box
    from dvao.volume.io import load_volume

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_item_arguments(p)
    p.add_argument("--method", default="dvao", help="the learned method (dvao or dvao:MODEL)")
    p.add_argument("--json", type=Path)
    p.add_argument("--summarize", type=Path, help="only summarise this script's JSON (rewritten)")
    args = p.parse_args(argv)
    if args.summarize:
        doc = json.loads(args.summarize.read_text())
        doc["error_summary"] = error_summary(doc["rows"])
        atomic_write_text(args.summarize, json.dumps(doc, indent=2) + "\n")
        return 0
    items = chosen_items(args)
    rows = []
    for name, path, tfs in items:
        volume = _grid_volume(load_volume(path), args.grid)
        for tf_name, tf in tfs:
            gt, _ = ground_truth(volume, tf, args.cache)
            opacity = lookup(tf.lookup_table(), volume.data)
            f = ambient_occlusion(volume, tf, args.method, precision="float32").ao
            h = ambient_occlusion(volume, tf, "mc-16@1").ao
            box = opacity_bounding_box(opacity)
            sl = tuple(slice(*_widen(lo, hi, n)) for (lo, hi), n in zip(box, f.shape))
            fb, hb, gb = (a[sl].astype(np.float64) for a in (f, h, gt))
            row = {"volume": name, "tf": tf_name, "learned": parts(fb - gb), "hint": parts(hb - gb)}
            row["bins"] = []
            for lo, hi in BINS:
                m = (hb >= lo) & (hb < hi)
                row["bins"].append(
                    {
                        "hint_range": [lo, min(hi, 1.0)],
                        "share": float(m.mean()),
                        "learned_sse_share": float(
                            ((fb - gb) ** 2)[m].sum() / ((fb - gb) ** 2).sum()
                        ),
                        "learned_mse": float(np.mean((fb - gb)[m] ** 2)) if m.any() else None,
                        "hint_mse": float(np.mean((hb - gb)[m] ** 2)) if m.any() else None,
                    }
                )
            var = np.maximum(h * (1.0 - h), 1.0 / 64) / 16.0
            row["blends"] = {}
            for c in BLENDS:
                w = c / (c + var)
                s = score((f + w * (h - f)).astype(np.float32), gt, opacity)
                row["blends"][str(c)] = {"ssim2d": s["ssim2d"], "mse": s["mse"]}
            row["hint_score"] = score(h, gt, opacity)["ssim2d"]
            rows.append(row)
            lf, hf = row["learned"], row["hint"]
            print(
                f"{name:>12s} {tf_name:>14s} learned {lf['mse']:.1e} (level {lf['level'] / lf['mse']:.0%}"
                f" smooth {lf['smooth'] / lf['mse']:.0%} fine {lf['fine'] / lf['mse']:.0%} parity "
                f"{lf['parity'] / lf['mse']:.1%}) hint {hf['mse']:.1e}  SSIM "
                + " ".join(f"{v['ssim2d']:.4f}" for v in row["blends"].values())
                + f"  hint {row['hint_score']:.4f}",
                flush=True,
            )
    summary = {
        c: {
            "ssim2d": float(np.mean([r["blends"][str(c)]["ssim2d"] for r in rows])),
            "mse": float(np.mean([r["blends"][str(c)]["mse"] for r in rows])),
            "below_hint": int(sum(r["blends"][str(c)]["ssim2d"] < r["hint_score"] for r in rows)),
        }
        for c in BLENDS
    }
    for c, s in summary.items():
        print(
            f"c = {c:g}: SSIM-2D {s['ssim2d']:.4f}  MSE {s['mse']:.2e}  below hint {s['below_hint']}"
        )
    error = error_summary(rows)
    out = {
        "command": " ".join(sys.argv),
        "method": args.method,
        "grid": args.grid,
        "items": len(rows),
        "summary": {str(c): s for c, s in summary.items()},
        "error_summary": error,
        "rows": rows,
    }
    if args.json:
        atomic_write_text(args.json, json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
