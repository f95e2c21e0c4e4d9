"""``dvao bench quality ...``: the quality-against-time benchmark of every AO method."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bench",
        help="benchmarks (quality: every AO method's SSIM and MSE against its time)",
        description="Benchmarks that rank the AO methods (BENCHMARKS.md).",
    )
    sub = p.add_subparsers(dest="bench", metavar="BENCHMARK", required=True)
    q = sub.add_parser(
        "quality",
        help="score AO methods against 512-ray ground truth, with warm timings",
        description="For each volume, grid and TF: 512-ray ground truth, then every method's "
        "SSIM-2D, SSIM-3D and MSE (TF box) and SSIM-2D (whole grid), and its warm median "
        "seconds. Without VOLUME, the pinned validation set (docs/benchmarks/validation.json).",
    )
    from dvao.bench.quality import add_arguments

    add_arguments(q)
    q.set_defaults(func=_run)
    s = sub.add_parser(
        "scale",
        help="seconds and peak memory of AO methods on a scan resampled to growing grids",
        description="Each grid and method runs as its own `dvao ao` process (its peak "
        "resident memory is that run's); seconds are the AO computation's. Optional SSIM-2D "
        "and MSE against a cached 512-ray ground truth.",
    )
    from dvao.bench.scale import add_arguments as scale_arguments

    scale_arguments(s)
    s.set_defaults(func=_run_scale)
    r = sub.add_parser(
        "runtime",
        help="the denoiser's network under PyTorch and under onnxruntime, warm medians",
        description="The same inputs through PyTorch and through the exported model.onnx "
        "under onnxruntime (CPU, float32), per grid; medians, spread, speed-up and the largest "
        "difference (dvao.bench.runtime).",
    )
    from dvao.bench.runtime import add_arguments as runtime_arguments

    runtime_arguments(r)
    r.set_defaults(func=_run_runtime)


def _run_runtime(args: argparse.Namespace) -> int:
    from dvao.bench.runtime import run

    return run(args)


def _run_scale(args: argparse.Namespace) -> int:
    from dvao.bench.scale import run

    return run(args)


def _run(args: argparse.Namespace) -> int:
    from dvao.bench.quality import run

    return run(args)
