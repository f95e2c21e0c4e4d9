"""``dvao evaluate``: a model's SSIM-2D, SSIM-3D, MSE and time on dataset items, beside LAO-16/32."""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    from dvao.nn.precision import DEFAULT_PRECISION, PRECISION_HELP, PRECISIONS

    p = subparsers.add_parser(
        "evaluate",
        help="score a model on dataset items, beside LAO-16 and LAO-32",
        description="SSIM-2D, SSIM-3D, MSE and inference time of a model over the validation items of "
        "a dataset (or all), and the same for LAO-16 and LAO-32 on the same items (Hernell's "
        "spread light and the light at the ray's end, 'boundary').",
    )
    p.add_argument("--data", required=True, metavar="DIR", help="dataset folder")
    p.add_argument(
        "--model",
        required=True,
        metavar="RUN",
        help="run folder, model folder or .safetensors file of the paper's network ('default' "
        "or 'paper' = the shipped one; the denoiser is scored by `dvao bench quality`)",
    )
    p.add_argument("--split", choices=("val", "all"), default="val")
    p.add_argument("--limit", type=int, default=None, metavar="N", help="first N items only")
    p.add_argument("--threads", type=int, default=None, metavar="T", help="torch threads")
    p.add_argument("--no-lao", action="store_true", help="score the model only")
    p.add_argument(
        "--precision", choices=PRECISIONS, default=DEFAULT_PRECISION, help=PRECISION_HELP
    )
    p.add_argument("--json", action="store_true", help="print the full result as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    import torch

    from dvao.cli._common import print_json
    from dvao.cli.dataset import check_dataset_files
    from dvao.errors import DvaoError
    from dvao.train.evaluate import LAO_METHODS, evaluate, format_table

    if not Path(args.data).is_dir():
        raise DvaoError(f"{args.data}: no such dataset folder")
    check_dataset_files(args.data)
    if args.threads:
        torch.set_num_threads(args.threads)
    from dvao.models import PAPER, require_kind

    model = require_kind(
        "paper" if args.model == "default" else args.model,
        PAPER,
        "`dvao evaluate` (it scores the paper's networks on `dvao dataset build` items; score a "
        "denoiser with `dvao bench quality`)",
    )
    result = evaluate(
        model,
        args.data,
        split=args.split,
        lao=() if args.no_lao else LAO_METHODS,
        precision=args.precision,
        limit=args.limit,
        progress=not args.json,
    )
    if args.json:
        print_json(result)
    else:
        print(format_table(result))
    return 0
