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


def _run(args: argparse.Namespace) -> int:
    from dvao.bench.quality import run

    return run(args)
