"""Does a reproduction cell's network follow each item's overall AO level (its brightness)?

For every item of a folder (default: the work folder's test items), the mean of the ground-truth
AO against the mean of the cell's prediction, their correlation across items and the slope of
prediction on truth (1 = the level is followed, 0 = one level for every item), and the MSE that
the level alone explains (a prediction shifted so that its mean equals the truth's loses that
part). Used in ``docs/reproduction.md`` ("Why the scores are low").

    python scripts/reproduction_brightness.py runs/reproduce-32 \\
        cells/all/preclassified/dssim2d+mse/F8/seed0 [--items DIR] [--json OUT]
    python scripts/reproduction_brightness.py runs/paper64 --model paper --skip example_ct
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch


def main(argv: list[str] | None = None) -> int:
    from dvao.data.item import item_files, read_item
    from dvao.metrics import level_fit
    from dvao.models import resolve_model
    from dvao.models.folder import load_model

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("work", type=Path)
    p.add_argument("cells", nargs="*", help="cell folders relative to WORK")
    p.add_argument("--model", action="append", default=[], help="a model (name or folder)")
    p.add_argument("--items", type=Path, help="item folder (default WORK/dataset/test)")
    p.add_argument("--skip", action="append", default=[], help="leave out items named so")
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    folder = args.items or args.work / "dataset" / "test"
    files = [f for f in item_files(folder) if not any(k in f.name for k in args.skip)]
    items = [read_item(f) for f in files]
    out = {}
    models = {c: args.work / c / "run" / "best" for c in args.cells}
    models |= {m: resolve_model(m) for m in args.model}
    for cell, path in models.items():
        model, config, _ = load_model(path)
        if config.injection != "preclassified":
            raise SystemExit(f"{cell}: only preclassified cells (their input is the opacity alone)")
        truth, pred, mse, mse_shifted = [], [], [], []
        for it in items:
            with torch.no_grad():
                p_ = model(opacity=torch.from_numpy(it.opacity)[None, None]).float()[0, 0]
            p_ = p_.numpy().astype(np.float64)
            t = it.ao.astype(np.float64)
            truth.append(t.mean())
            pred.append(p_.mean())
            mse.append(np.mean((p_ - t) ** 2))
            mse_shifted.append(np.mean((p_ - p_.mean() + t.mean() - t) ** 2))
        fit = level_fit(truth, pred)
        slope = fit["slope"]
        out[cell] = {
            "items": len(items),
            "truth_mean_range": fit["truth_levels"],
            "prediction_mean_range": fit["predicted_levels"],
            "correlation": fit["correlation"],
            "slope": slope,
            "mse": float(np.mean(mse)),
            "mse_with_the_true_level": float(np.mean(mse_shifted)),
        }
        r = out[cell]
        print(
            f"{cell}: truth level {r['truth_mean_range'][0]:.2f}–{r['truth_mean_range'][1]:.2f}, "
            f"predicted {r['prediction_mean_range'][0]:.2f}–{r['prediction_mean_range'][1]:.2f}; "
            f"correlation {r['correlation']:.2f}, slope {slope:.2f}; MSE {r['mse']:.3e}, "
            f"with the true level {r['mse_with_the_true_level']:.3e}"
        )
    if args.json:
        from dvao.atomic import atomic_write_text

        atomic_write_text(args.json, json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
