"""The items the research studies score: volumes given on the command line with random TFs, or
the pinned validation set with its own TFs (``dvao bench quality``'s item lists)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_item_arguments(p: argparse.ArgumentParser) -> None:
    """``volumes``, ``--tfs``, ``--data``, ``--set``, ``--grid``, ``--cache``."""
    p.add_argument("volumes", nargs="*", help="volumes with --tfs random TFs (default: the set)")
    p.add_argument("--tfs", type=int, default=3, help="random TFs per given volume")
    p.add_argument("--data", type=Path, default=Path("../shared/data"))
    p.add_argument("--set", type=Path, default=Path("docs/benchmarks/validation.json"))
    p.add_argument("--grid", default="128")
    p.add_argument("--cache", type=Path, default=None, help="ground-truth cache folder")


def chosen_items(args: argparse.Namespace) -> list:
    """``[(name, path, [(tf_name, tf), ...]), ...]`` of the given volumes, else of the set."""
    from dvao.bench.quality import items_from_args, items_from_set

    if args.volumes:
        return items_from_args(args.volumes, [], args.tfs)
    items, _ = items_from_set(args.set, args.data, None)
    return items
