"""Benchmark: what the dataset's resolution shortcut costs, and seconds per ground-truth item.

The dataset computes ground truth on the crop box resampled to the item grid (N³), in the original
world units, with a step of half a grid voxel (opacity-corrected). The reference is the definition
itself: ground truth on the *native* grid (step 0.5), then cropped to the TF's box and resized to
N³, as the authors did. Both use the same reduced ray count (the native ground truth of a 128³
volume at 512 rays takes minutes here) and the same Fibonacci directions, so the comparison
isolates resolution and step. Two shortcuts are scored against the reference: ``grid`` (resampled
grid, step 0.5 original units) and ``grid+step`` (resampled grid, half-voxel step: what the default
dataset uses). Metrics: SSIM-2D and MSE (``dvao.metrics``). Seconds per item are wall-clock.

    python -m dvao.bench.dataset --json OUT.json [--rays 64] [--size 64] [--tfs 2] VOLUME[:LO,HI] ...
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def run(volumes: list[str], size: int, rays: int, tfs: int, seed: int) -> list[dict]:
    import numpy as np

    from dvao.ao import AOSettings, monte_carlo_ao
    from dvao.data.build_item import BuildConfig, VolumeSource, build_item, source_sha256
    from dvao.metrics import ao_metrics
    from dvao.volume import crop, resize_trilinear
    from dvao.volume.io import load_volume

    rows = []
    for spec in volumes:
        path, window = spec, None
        if ":" in spec:
            path, w = spec.rsplit(":", 1)
            window = tuple(float(v) for v in w.split(","))
        vol = load_volume(path, window=window)
        src = VolumeSource(path, source_sha256(path), window)
        for k in range(tfs):
            variants = {
                "grid": BuildConfig(size=size, rays=rays, seed=seed),
                "grid+step": BuildConfig(size=size, rays=rays, seed=seed, step_voxels=0.5),
            }
            results = {}
            for name, cfg in variants.items():
                t0 = time.perf_counter()
                results[name] = build_item(vol, src, k, cfg)
                results[name].seconds = time.perf_counter() - t0
            first = results["grid"]
            if first.item is None:
                rows.append({"volume": path, "tf": k, "skipped": first.skip_reason})
                continue
            meta = first.item.meta
            box = tuple(tuple(b) for b in meta["crop_box"])
            lut = first.item.tf_texture
            t0 = time.perf_counter()
            native = monte_carlo_ao(vol.data, lut, vol.spacing, AOSettings(rays=rays))
            native_s = time.perf_counter() - t0
            reference = np.clip(resize_trilinear(crop(native, box), (size,) * 3), 0, 1)
            row = {
                "volume": path,
                "shape": list(vol.shape),
                "spacing": list(vol.spacing),
                "tf": k,
                "crop_box": meta["crop_box"],
                "native_seconds": native_s,
                "reference_mean_ao": float(reference.mean()),
            }
            for name, res in results.items():
                m = ao_metrics(res.item.ao, reference)
                row[name] = {
                    "ssim2d": m["ssim2d"],
                    "mse": m["mse"],
                    "seconds": res.seconds,
                    "gt_seconds": res.item.meta["gt"]["seconds"],
                    "step": res.item.meta["gt"]["settings"]["step"],
                }
            print(json.dumps(row), file=sys.stderr, flush=True)
            rows.append(row)
    return rows


def main(argv=None) -> int:
    from dvao.bench._method import machine_info

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("volumes", nargs="+", help="volume paths; append :LO,HI for a window")
    p.add_argument("--json", required=True)
    p.add_argument("--size", type=int, default=64)
    p.add_argument("--rays", type=int, default=64)
    p.add_argument("--tfs", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    import numba

    rows = run(args.volumes, args.size, args.rays, args.tfs, args.seed)
    doc = {
        "benchmark": "dataset-resolution-shortcut",
        "machine": machine_info(),
        "numba_threads": numba.get_num_threads(),
        "command": "python -m dvao.bench.dataset "
        + " ".join(argv if argv is not None else sys.argv[1:]),
        "results": rows,
    }
    with open(args.json, "w", encoding="utf-8") as f:
        json.dump(doc, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
