"""``dvao denoiser items|train``: build training items and train the AO denoiser on your volumes.

``items OUT VOLUME...`` builds whole-volume items (opacity, MC-4/8/16 hints, 512-ray ground truth)
on grids drawn from 48–144 voxels (:mod:`dvao.data.denoise`); ``train TRAIN TUNE RUN`` trains
(:mod:`dvao.train.denoiser`); ``RUN/best`` is then a model folder for ``--method dvao:RUN/best``.
Both resume: rerun the same command (``train`` with ``--resume``).
"""

from __future__ import annotations

import argparse
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "denoiser",
        help="build items for and train the AO denoiser (the default learned AO)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("action", choices=("items", "train"))
    p.add_argument("rest", nargs=argparse.REMAINDER, help="arguments of the action (see --help)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.action == "items":
        from dvao.data.denoise import main

        prog = "dvao denoiser items"
    else:
        from dvao.train.denoiser import main

        prog = "dvao denoiser train"
    sys.argv[0] = prog
    return main(args.rest)
