"""What reading an AO back from a coarser grid costs by itself: the cached 512-ray ground truth of
a volume, averaged in 2³ blocks (:func:`dvao.ao.coarse.block_mean`) and read back trilinearly
(:func:`dvao.ao.coarse.upsample`), scored against itself as ``dvao bench scale`` scores a method.
A method on the coarser grid (``--coarsen 2``) cannot do better than this.

    python docs/research/coarse_readback.py data-build/scale/grid-512.npz docs/benchmarks/bonsai-tf.json \\
        --cache data-build/gt-cache --json docs/benchmarks/coarse-readback-512.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    from dvao.ao.coarse import block_mean, upsample
    from dvao.bench.quality import ground_truth, score
    from dvao.cli._tf_args import tf_for_volume
    from dvao.tf import lookup
    from dvao.volume import load_volume

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("volume")
    p.add_argument("tf")
    p.add_argument("--factor", type=int, default=2)
    p.add_argument("--cache", type=Path, default=Path("data-build/gt-cache"))
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    v = load_volume(args.volume)
    tf = tf_for_volume(args.tf, v)
    gt, _ = ground_truth(v, tf, args.cache)
    opacity = lookup(tf.lookup_table(), v.data)
    back = upsample(block_mean(gt, args.factor), args.factor, v.shape)
    row = {"factor": args.factor, "shape": list(v.shape), **score(back, gt, opacity)}
    doc = {"command": " ".join(["python", *sys.argv]), "row": row}
    print(json.dumps(row))
    if args.json:
        from dvao.atomic import atomic_write_text

        atomic_write_text(args.json, json.dumps(doc, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
