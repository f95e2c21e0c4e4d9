"""How good and how cheap is a few-ray hint at a coarser ray-marching step?

For each item of a denoiser item folder (tune split: never the validation set), recompute Monte
Carlo AO with ``rays`` Fibonacci rays at step ``step`` (voxels; the ground truth uses 0.5, with the
opacity corrected for the step) and score it against the item's 512-ray ground truth. Prints one
line per setting: mean SSIM-2D, mean MSE, median seconds (one warm call per item).

    python docs/research/hint_step_study.py data-build/denoise/tune --settings 8:0.5 16:1 32:2
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def main() -> None:
    from dvao.ao import GROUND_TRUTH, monte_carlo_ao
    from dvao.data.denoise import read_item
    from dvao.data.item import item_files
    from dvao.metrics.evaluate import ao_metrics
    from dvao.tf.formats import tf_from_document
    from dvao.volume import load_volume
    from dvao.volume.grid import resample_to_grid

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("items")
    ap.add_argument("--settings", nargs="+", default=["8:0.5", "16:1", "32:2"])
    args = ap.parse_args()
    settings = [(int(r), float(s)) for r, s in (x.split(":") for x in args.settings)]
    scores = {k: [] for k in settings}
    volumes = {}
    for f in item_files(args.items):
        it = read_item(f)
        meta, gt = it["meta"], it["arrays"]["ao"].astype(np.float32)
        if meta["source"] not in volumes:
            volumes[meta["source"]] = load_volume(meta["source"])
        v = resample_to_grid(volumes[meta["source"]], meta["grid"])
        lut = tf_from_document(meta["tf"]).lookup_table()
        for rays, step in settings:
            s = GROUND_TRUTH.replace(rays=rays, step=step)
            monte_carlo_ao(v.data, lut, v.spacing, s)  # warm
            t0 = time.perf_counter()
            ao = monte_carlo_ao(v.data, lut, v.spacing, s)
            dt = time.perf_counter() - t0
            scores[(rays, step)].append((ao_metrics(ao, gt), dt, meta["grid"]))
    for (rays, step), rows in scores.items():
        ssim = statistics.mean(m["ssim2d"] for m, _, _ in rows)
        err = statistics.mean(m["mse"] for m, _, _ in rows)
        sec = statistics.median(t for _, t, _ in rows)
        print(
            f"MC-{rays:<3d} step {step:<4g} SSIM-2D {ssim:.4f}  MSE {err:.2e}  median {sec:.3f} s"
        )


if __name__ == "__main__":
    main()
