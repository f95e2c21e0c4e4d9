"""``dvao denoiser phantoms|items|train``: build training items and train the AO denoiser on your
volumes.

``phantoms OUT`` writes synthetic volumes of known geometry (thin plates, rods, shells, a strut
lattice, dense foam: :mod:`dvao.volume.phantoms`) to build items from where scans are scarce.

``items OUT VOLUME...`` builds whole-volume items (opacity, few-ray hints, 512-ray ground truth)
on grids drawn from 48–144 voxels, and from 160–224 when a fourth ``--items`` count asks
(:mod:`dvao.data.denoise`); ``train TRAIN TUNE RUN`` trains (:mod:`dvao.train.denoiser`);
``RUN/best`` is then a model folder for ``--method dvao:RUN/best``.
Both resume: rerun the same command (``train`` with ``--resume``); ``train --init MODEL_DIR``
starts a new run from a model folder's weights (e.g. the shipped ``denoiser``).
"""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "denoiser",
        help="build items for and train the AO denoiser (the default learned AO)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)

    items = sub.add_parser("items", help="build training items from volumes")
    items.add_argument("out", help="folder of items (created; existing items are kept)")
    items.add_argument("volumes", nargs="+", help="volume files or DICOM/TIFF folders")
    items.add_argument("--shard", nargs=2, type=int, default=(0, 1), metavar=("I", "N"))
    items.add_argument(
        "--items",
        nargs="+",
        type=int,
        default=None,
        metavar="N",
        help="items per volume at 48–80, 80–112, 112–144 and 160–224 voxels: three or four counts"
        " (default 10 3 1 0)",
    )
    items.add_argument("--seed", type=int, default=0)
    items.set_defaults(func=run_items)

    from dvao.volume.phantoms import PHANTOMS

    ph = sub.add_parser("phantoms", help="write synthetic volumes of known geometry")
    ph.add_argument("out", help="folder of volumes (created; existing files are kept)")
    ph.add_argument(
        "--kinds", nargs="+", choices=PHANTOMS, default=list(PHANTOMS), help="phantom kinds (all)"
    )
    ph.add_argument("--count", type=int, default=2, help="volumes per kind, seeds 0, 1, … (2)")
    ph.add_argument("--size", type=int, default=128, help="edge of each cube, voxels (128)")
    ph.add_argument(
        "--thickness", type=float, default=2.0, help="plate, rod, wall, strut thickness (2)"
    )
    ph.add_argument("--porosity", type=float, default=0.6, help="foam: pore fraction (0.6)")
    ph.add_argument("--seed", type=int, default=0, help="first seed (0)")
    ph.set_defaults(func=run_phantoms)

    from dvao.nn.precision import PRECISION_HELP, PRECISIONS
    from dvao.train.denoiser import DenoiserTraining

    train = sub.add_parser("train", help="train the denoiser on items")
    train.add_argument("train", help="folder of training items")
    train.add_argument("tune", help="folder of tune items (best-step choice only)")
    train.add_argument("run", help="run folder (checkpoints, best/ model folder)")
    d = DenoiserTraining()
    helps = {
        "steps": "optimisation steps in all (the cosine decay ends there)",
        "batch": "patches per step",
        "patch": "edge of a training patch, voxels",
        "eval_every": "score the tune items and checkpoint every K steps",
        "seed": "seed of the weights and of the patch draws",
        "threads": "CPU threads",
        "warmup": "steps of linear learning-rate warm-up",
        "lr": "peak learning rate (Adam)",
        "lr_final": "learning rate at the last step",
        "mse_weight": "loss = DSSIM-2D + W · MSE",
    }
    for name, help_ in helps.items():
        kind = float if name in ("lr", "lr_final", "mse_weight") else int
        default = getattr(d, name)
        train.add_argument(
            "--" + name.replace("_", "-"), type=kind, default=default, help=f"{help_} ({default})"
        )
    train.add_argument("--hint-rays", type=int, default=8, help="rays of the Monte Carlo hint (8)")
    train.add_argument(
        "--hint-step", type=float, default=0.5, help="ray-marching step of the hint (default 0.5)"
    )
    train.add_argument(
        "--hint-coarsen",
        type=int,
        default=1,
        choices=(1, 2, 4),
        help="march the hint on a grid this many times coarser (default 1: the item's own)",
    )
    train.add_argument(
        "--filters",
        type=int,
        nargs="+",
        default=[8, 16, 32, 64],
        help="channels per level, finest first (8 16 32 64)",
    )
    train.add_argument(
        "--unshuffle",
        type=int,
        default=1,
        help="run every convolution on a grid this many times coarser, the voxels of each "
        "block as channels (1: the item's own)",
    )
    train.add_argument("--norm", action="store_true", help="GroupNorm after each convolution")
    train.add_argument("--light-top", action="store_true", help="one conv at level 0 (cheaper)")
    train.add_argument("--arch", default="fast", choices=("fast", "unet"))
    train.add_argument("--activation", default="gelu", choices=("gelu", "mish", "relu"))
    train.add_argument("--augment", action="store_true", help="random flips and axis permutations")
    train.add_argument(
        "--precision",
        choices=PRECISIONS,
        default=d.precision,
        help=PRECISION_HELP + " (training runs on the CPU: not fp16)",
    )
    train.add_argument(
        "--resume",
        action="store_true",
        help="continue the run's last checkpoint (only --steps, --threads, --eval-every may "
        "change)",
    )
    train.add_argument(
        "--init", metavar="MODEL_DIR", default=None, help="start from a model folder's weights"
    )
    train.add_argument(
        "--max-minutes",
        type=float,
        default=None,
        help="stop after this much training time over all sessions of the run (score and "
        "checkpoint first; --resume continues)",
    )
    train.set_defaults(func=run_train)

    export = sub.add_parser(
        "export",
        help="write a run's best weights as a model folder (with its training curves)",
        description="Write RUN/best as the model folder OUT: weights, config, curves.csv and "
        "curves.png from the run's history; an existing OUT's MODEL_CARD.md is kept. Atomic: "
        "OUT is replaced only once the new folder loads and holds the run's weights.",
    )
    export.add_argument("run", help="a `dvao denoiser train` run folder")
    export.add_argument("out", help="the model folder to write (e.g. src/dvao/models/NAME)")
    export.set_defaults(func=run_export)


def run_items(args: argparse.Namespace) -> int:
    import os
    from dataclasses import replace
    from pathlib import Path

    from dvao.cli._common import check_output_folder
    from dvao.data.denoise import DEFAULT_PLAN, build_items
    from dvao.data.item import item_files
    from dvao.errors import DvaoError

    missing = [v for v in args.volumes if not Path(v).exists()]
    if missing:
        raise DvaoError(f"{missing[0]}: no such file or folder")
    i, n = args.shard
    if not 0 <= i < n:
        raise DvaoError(f"--shard I N builds every N-th item from I: need 0 ≤ I < N, got {i} {n}")
    check_output_folder(args.out, args.volumes)  # never on or inside an input
    plan = DEFAULT_PLAN
    if args.items:
        if len(args.items) not in (3, 4) or min(args.items) < 0:
            raise DvaoError(f"--items takes three or four counts ≥ 0, got {args.items}")
        plan = tuple(replace(g, items=n) for g, n in zip(DEFAULT_PLAN, args.items))
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    n = build_items(args.volumes, args.out, plan, args.seed, tuple(args.shard))
    print(f"{n} items written to {args.out}")
    if n == 0 and not item_files(args.out):
        raise DvaoError("no item could be built from these volumes")
    return 0


def run_phantoms(args: argparse.Namespace) -> int:
    from pathlib import Path

    from dvao.errors import DvaoError
    from dvao.volume import write_volume
    from dvao.volume.phantoms import phantom

    if args.count < 1:
        raise DvaoError(f"--count must be at least 1, got {args.count}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    written = 0
    for kind in args.kinds:
        for seed in range(args.seed, args.seed + args.count):
            shape = f"p{args.porosity:g}" if kind == "foam" else f"t{args.thickness:g}"
            path = out / f"{kind}-{args.size}-{shape}-s{seed}.npz"
            if path.exists():
                continue
            v = phantom(
                kind, args.size, thickness=args.thickness, porosity=args.porosity, seed=seed
            )
            write_volume(v, path)
            written += 1
    print(f"{written} phantoms written to {out}")
    return 0


def run_train(args: argparse.Namespace) -> int:
    import json

    from dvao.cli._common import check_output_folder
    from dvao.nn.denoiser import DenoiserConfig
    from dvao.train.denoiser import DenoiserTraining, train_denoiser

    check_output_folder(args.run, [args.train, args.tune])
    model = DenoiserConfig(
        hint_rays=args.hint_rays,
        hint_step=args.hint_step,
        hint_coarsen=args.hint_coarsen,
        filters=tuple(args.filters),
        unshuffle=args.unshuffle,
        norm=args.norm,
        light_top=args.light_top,
        arch=args.arch,
        activation=args.activation,
    )
    ints = ("steps", "batch", "patch", "eval_every", "seed", "threads", "warmup")
    settings = DenoiserTraining(
        **{
            k: getattr(args, k)
            for k in (*ints, "lr", "lr_final", "mse_weight", "augment", "precision")
        },
        model=model.to_dict(),
    )
    out = train_denoiser(
        args.train, args.tune, args.run, settings, args.resume, args.max_minutes, init=args.init
    )
    print(json.dumps(out["best"]))
    return 0


def run_export(args: argparse.Namespace) -> int:
    from dvao.cli._common import check_output_folder
    from dvao.train.export import export_denoiser_run

    check_output_folder(args.out, [args.run])  # never on or inside the run it reads
    out = export_denoiser_run(args.run, args.out)
    print(f"exported {args.run}/best to {out}")
    return 0
