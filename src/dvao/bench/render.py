"""Benchmark: seconds per 512 × 512 rendering of a 128³ volume, with and without AO, shading on/off.

Method: the built-in 128³ micro-CT sample (``dvao/samples/bone_128x128x128.tif``, min–max
normalised), two fixed TFs: ``translucent`` (low opacity: rays cross the whole box, up to 444
samples at Δ = 0.5 along the diagonal) and ``surface`` (opaque bone, early termination). AO: none,
a 128³ AO on the volume's grid, and a 64³ AO on the same box (the AO values are a fixed-seed smooth
field; they do not change the work). One warm-up round, then ``repeats`` rounds; each round renders
every configuration once (interleaved, so load from other processes spreads over all of them). Per
configuration: median, min and max wall clock (``time.perf_counter``, synchronised on CUDA). All in
one process, so the ratios of medians (AO / no AO, shading on / off) compare like with like; ratios
of minima are given too (the least disturbed run), and ratios of median CPU seconds
(``time.process_time``: with one thread, the time the process computed, without the time other jobs
held the core). One torch thread by default: with two threads on two shared cores, one busy core
stalls both. The machine (CPU model, cores, torch threads, torch and numba versions) is recorded in
the JSON.

    python -m dvao.bench.render --json OUT.json [--size 512 512] [--repeats 5] [--threads 1] [--device cpu]
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import time

from dvao.bench._method import machine_info
from dvao.samples import SAMPLE_VOLUME

SAMPLE = SAMPLE_VOLUME


def transfer_functions() -> dict:
    from dvao.tf import TransferFunction

    color = [[0.0, 0.9, 0.6, 0.4], [0.5, 0.95, 0.85, 0.7], [1.0, 1.0, 1.0, 0.95]]
    return {
        "translucent": TransferFunction([[0, 0], [0.3, 0], [0.6, 0.02], [1, 0.05]], color),
        "surface": TransferFunction([[0, 0], [0.45, 0], [0.55, 0.8], [1, 1]], color),
    }


def ao_fields(seed: int = 0) -> dict:
    import numpy as np
    from scipy import ndimage

    rng = np.random.default_rng(seed)
    out = {"none": None}
    for n in (128, 64):
        field = ndimage.gaussian_filter(rng.random((n, n, n)), n / 16)
        field = (field - field.min()) / (field.max() - field.min())
        out[f"ao{n}"] = field.astype(np.float32)
    return out


def render_once(intensity, tf, ao, camera, settings) -> tuple[float, float, float]:
    """``(wall s, CPU s, mean alpha)`` of one rendering, synchronised on CUDA."""
    import torch

    from dvao.render import render_tensors

    t0, c0 = time.perf_counter(), time.process_time()
    rgb, alpha = render_tensors(
        intensity, (1.0, 1.0, 1.0), tf, ao=ao, camera=camera, settings=settings
    )
    if rgb.is_cuda:
        torch.cuda.synchronize()
    return time.perf_counter() - t0, time.process_time() - c0, float(alpha.mean())


def summarise(runs: list[tuple[float, float, float]]) -> dict:
    times = [r[0] for r in runs]
    return {
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
        "cpu_median_s": statistics.median(r[1] for r in runs),
        "cpu_min_s": min(r[1] for r in runs),
        "repeats": len(runs),
        "mean_alpha": runs[0][2],
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", required=True, help="output file")
    p.add_argument("--size", nargs=2, type=int, default=(512, 512), metavar=("W", "H"))
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--device", default="cpu")
    p.add_argument("--step", type=float, default=0.5)
    p.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch CPU threads (default 1: steadier on a shared machine)",
    )
    p.add_argument("--chunk-rays", type=int, default=None, help="RenderSettings.chunk_rays")
    p.add_argument("--block-steps", type=int, default=None, help="RenderSettings.block_steps")
    args = p.parse_args(argv)

    import torch

    from dvao.atomic import atomic_write_text
    from dvao.render import Camera, RenderSettings
    from dvao.volume.io import load_volume

    torch.set_num_threads(args.threads)
    volume = load_volume(SAMPLE)
    intensity = torch.from_numpy(volume.data).to(args.device)
    camera = Camera(azimuth=30.0, elevation=20.0)
    configs = []
    tuning = {
        k: v
        for k, v in (("chunk_rays", args.chunk_rays), ("block_steps", args.block_steps))
        if v is not None
    }
    for tf_name, tf in transfer_functions().items():
        for shading in (True, False):
            settings = RenderSettings(
                width=args.size[0], height=args.size[1], step=args.step, shading=shading, **tuning
            )
            for ao_name, ao in ao_fields().items():
                configs.append(
                    (
                        {"tf": tf_name, "shading": shading, "ao": ao_name},
                        (intensity, tf, ao, camera, settings),
                    )
                )
    # Rounds: every configuration once per round (the first round is the warm-up), so that load
    # from other processes spreads over all configurations instead of biasing one.
    runs = [[] for _ in configs]
    for round_ in range(1 + args.repeats):
        for i, (_, call) in enumerate(configs):
            run = render_once(*call)
            if round_:
                runs[i].append(run)
    results = []
    for (row, _), timed in zip(configs, runs):
        row = {**row, **summarise(timed)}
        results.append(row)
        print(
            f"{row['tf']:12s} shading={'on ' if row['shading'] else 'off'} ao={row['ao']:5s} "
            f"median {row['median_s']:.3f} s (min {row['min_s']:.3f}, max {row['max_s']:.3f}; "
            f"CPU {row['cpu_median_s']:.3f} s)",
            flush=True,
        )
    ratios = []
    for r in results:
        if r["ao"] == "none":
            continue
        base = next(
            b
            for b in results
            if b["tf"] == r["tf"] and b["shading"] == r["shading"] and b["ao"] == "none"
        )
        ratios.append(
            {
                "tf": r["tf"],
                "shading": r["shading"],
                "ao": r["ao"],
                "ao_over_none": r["median_s"] / base["median_s"],
                "ao_over_none_min": r["min_s"] / base["min_s"],
                "ao_over_none_cpu": r["cpu_median_s"] / base["cpu_median_s"],
            }
        )
    for r in results:
        if r["shading"]:
            off = next(
                b for b in results if b["tf"] == r["tf"] and not b["shading"] and b["ao"] == r["ao"]
            )
            ratios.append(
                {
                    "tf": r["tf"],
                    "ao": r["ao"],
                    "shading_on_over_off": r["median_s"] / off["median_s"],
                    "shading_on_over_off_min": r["min_s"] / off["min_s"],
                    "shading_on_over_off_cpu": r["cpu_median_s"] / off["cpu_median_s"],
                }
            )
    report = {
        "benchmark": "render",
        "volume": {"source": SAMPLE.name, "shape": list(volume.shape)},
        "image": list(args.size),
        "step": args.step,
        "device": args.device,
        "camera": camera.to_dict(),
        "settings": configs[0][1][4].to_dict(),
        "machine": machine_info(),
        "results": results,
        "ratios": ratios,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    atomic_write_text(args.json, json.dumps(report, indent=2) + "\n")
    for r in ratios:
        print(json.dumps(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
