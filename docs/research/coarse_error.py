"""Where the AO on a coarser grid (``--coarsen``) errs: an AO volume (a ``dvao ao`` output on the
same grid) against the cached 512-ray ground truth of its volume, in the TF's box, split into
opaque and empty voxels (opacity above or below 0.01) and into ranges of the true AO: the MSE and
the mean error (positive: too bright) of each part, and the share of voxels it holds.

    python docs/research/coarse_error.py data-build/scale/grid-512.npz docs/benchmarks/bonsai-tf.json \\
        data-build/scale/out.npy --cache data-build/gt-cache --json docs/benchmarks/coarse-error-512.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    import numpy as np

    from dvao.bench.quality import ground_truth
    from dvao.cli._tf_args import tf_for_volume
    from dvao.tf import lookup, opacity_bounding_box
    from dvao.volume import load_volume

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("volume")
    p.add_argument("tf")
    p.add_argument("ao", help="the AO volume to score (.npy of the volume's shape)")
    p.add_argument("--cache", type=Path, default=Path("data-build/gt-cache"))
    p.add_argument("--json", type=Path)
    a = p.parse_args(argv)
    volume = load_volume(a.volume)
    tf = tf_for_volume(a.tf, volume)
    gt, _ = ground_truth(volume, tf, a.cache)
    gt = np.asarray(gt, np.float64)
    ao = np.load(a.ao, mmap_mode="r")
    opacity = lookup(tf.lookup_table(), volume.data)
    box = tuple(slice(lo, hi) for lo, hi in opacity_bounding_box(opacity))
    d = np.asarray(ao[box], np.float64) - gt[box]
    o, g = opacity[box], gt[box]
    parts = {"all": np.ones(d.shape, bool), "opaque": o > 0.01, "empty": o <= 0.01}
    for lo, hi in ((0.0, 0.5), (0.5, 0.8), (0.8, 0.95), (0.95, 1.01)):
        parts[f"true AO {lo}–{min(hi, 1.0)}"] = (g >= lo) & (g < hi)
    rows = {
        k: {"share": float(m.mean()), "mse": float((d[m] ** 2).mean()), "bias": float(d[m].mean())}
        for k, m in parts.items()
        if m.any()
    }
    print("| voxels | share | MSE | mean error |\n|---|---|---|---|")
    for k, r in rows.items():
        print(f"| {k} | {r['share']:.3f} | {r['mse']:.2e} | {r['bias']:+.4f} |")
    if a.json:
        from dvao.atomic import atomic_write_text

        doc = {"command": " ".join(["python", *sys.argv]), "rows": rows}
        atomic_write_text(a.json, json.dumps(doc, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
