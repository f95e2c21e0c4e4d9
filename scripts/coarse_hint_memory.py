"""Time and peak memory of the coarse hint alone on a volume larger than memory (a ``.zarr``
store read slab by slab): the hint phase of ``dvao ao SCAN.zarr --method dvao:denoiser-c2``.

    /usr/bin/time -v python scripts/coarse_hint_memory.py data-build/scale/bonsai-1024.zarr \\
        docs/benchmarks/bonsai-tf.json

Reads the store's min and max (as ``dvao ao`` does), then marches the model's hint on the grid
twice as coarse (:func:`dvao.ao.coarse.march_coarse`, the function ``dvao.infer.Denoiser.run``
calls) and prints the seconds and the coarse grid's shape; ``Maximum resident set size`` of
``time -v`` is the phase's peak.
"""

from __future__ import annotations

import sys
import time

from dvao.ao import GROUND_TRUTH
from dvao.ao.coarse import march_coarse
from dvao.cli._tf_args import tf_for_volume
from dvao.models import load_denoiser, shipped_model_dir
from dvao.volume.zarr_store import open_chunked


def main() -> int:
    store, tf_path = sys.argv[1], sys.argv[2]
    source = open_chunked(store)
    low, high = source.value_range()
    source.meta["normalization"] = {"rule": "minmax", "low": low, "high": high}
    tf = tf_for_volume(tf_path, source)
    config = load_denoiser(shipped_model_dir("denoiser-c2"))[0].config
    settings = GROUND_TRUTH.replace(rays=config.hint_rays, step=config.hint_step)
    every = (slice(None), slice(None))
    t0 = time.perf_counter()
    coarse = march_coarse(
        lambda z0, z1: source.normalized((slice(z0, z1), *every), low, high),
        source.shape,
        tf.lookup_table(),
        source.spacing,
        settings,
        config.hint_coarsen,
    )
    print(f"{source.shape} → {coarse.shape}: {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
