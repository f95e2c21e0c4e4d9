"""``dvao reproduce``: the paper's Tables 1–3 and Sect. 4.4, one resumable command each.

All studies of one ``--work`` folder share one dataset (built by the first command, in the paper's
way) and their trained cells; a rerun skips what is finished (``dvao.train.reproduce``).
"""

from __future__ import annotations

import argparse

STUDIES = ("dataset", "table1", "table2", "table3", "generalization", "all")


def register(subparsers) -> None:
    from dvao.nn.precision import DEFAULT_PRECISION, PRECISION_HELP, PRECISIONS

    p = subparsers.add_parser(
        "reproduce",
        help="rerun the paper's experiments (Tables 1-3, Sect. 4.4), resumable",
        description="One command per experiment of the paper, on one dataset built once in the "
        "paper's way (crop to the TF's box, resize to N³, 512-ray ground truth on that grid), "
        "tested on the pinned validation set (never trained or tuned on). Each writes "
        "WORK/STUDY.json and WORK/STUDY.md; a rerun skips finished cells.",
    )
    p.add_argument(
        "study",
        choices=STUDIES,
        help="which experiment ('all': the four in order; 'dataset': only build the dataset)",
    )
    p.add_argument(
        "--work", required=True, metavar="DIR", help="work folder (dataset, cells, tables)"
    )
    p.add_argument(
        "--data-root",
        default=None,
        metavar="DIR",
        help="folder of the volumes (default $DVAO_SHARED_DATA or ../shared/data)",
    )
    p.add_argument("--size", type=int, default=32, metavar="N", help="grid N³ (paper 128)")
    p.add_argument("--rays", type=int, default=512, help="ground-truth rays (paper 512)")
    p.add_argument("--tfs-per-volume", type=int, default=8, metavar="K")
    p.add_argument("--test-tfs", type=int, default=5, metavar="K", help="TFs per test volume")
    p.add_argument(
        "--steps",
        type=int,
        default=1000,
        help="optimiser steps of every model (with --early-stop: the most a model gets)",
    )
    p.add_argument(
        "--early-stop",
        type=int,
        default=None,
        metavar="K",
        help="train each model until K validations in a row bring no lower validation loss "
        "(the authors' early stopping); default off: exactly --steps each",
    )
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1], metavar="S")
    p.add_argument(
        "--filters", type=int, default=8, metavar="F", help="F of Tables 1, 3, Sect. 4.4"
    )
    p.add_argument(
        "--table2-filters",
        type=int,
        nargs="+",
        default=[8, 16, 24],
        metavar="F",
        help="Table 2's F",
    )
    p.add_argument("--max-filters", type=int, default=512, metavar="C")
    p.add_argument(
        "--strategies", nargs="+", default=None, metavar="S", help="Table 1's strategies (all six)"
    )
    p.add_argument(
        "--losses",
        nargs="+",
        default=["dssim2d+mse", "mse", "dssim2d"],
        metavar="L",
        help="Table 1's losses (all five: add dssim3d dssim3d+mse)",
    )
    p.add_argument(
        "--strategy", default=None, help="Tables 2, 3 and Sect. 4.4 (default: Table 1's best)"
    )
    p.add_argument("--lao-rays", type=int, nargs="+", default=[16, 32, 190], metavar="K")
    p.add_argument("--mc-rays", type=int, nargs="+", default=[16, 32, 190], metavar="K")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument(
        "--precision",
        choices=PRECISIONS,
        default=DEFAULT_PRECISION,
        help=PRECISION_HELP + "; cells record the concrete one",
    )
    p.add_argument("--device", choices=("cpu", "cuda"), default="cpu")
    p.add_argument("--threads", type=int, default=None, metavar="T", help="torch/numba threads")
    p.add_argument("--workers", type=int, default=1, metavar="W", help="dataset build processes")
    p.add_argument("--val-every", type=int, default=None, metavar="K", help="default steps/10")
    p.add_argument("--val-items", type=int, default=16, metavar="V")
    p.add_argument("--dataset-seed", type=int, default=0)
    p.add_argument(
        "--volumes",
        nargs="+",
        default=None,
        metavar="NAME",
        help="only these training volumes (names of dvao.train.reproduce.TRAIN_VOLUMES)",
    )
    p.add_argument(
        "--train-volume",
        nargs=2,
        action="append",
        default=None,
        metavar=("PATH", "MODALITY"),
        help="a training volume of your own (repeatable; replaces the default list; min-max "
        "normalised); MODALITY CT marks the volumes of Sect. 4.4's CT-only model",
    )
    p.add_argument("--validation-file", default=None, help="the pinned validation set (JSON)")
    p.add_argument("--progress", action="store_true", help="progress bars on stderr")
    p.set_defaults(func=run)


def study_from_args(args: argparse.Namespace):
    from pathlib import Path

    from dvao.data.pinned import DATA_ROOT, VALIDATION_FILE
    from dvao.errors import DvaoError
    from dvao.nn.config import INJECTIONS
    from dvao.train.reproduce import TRAIN_VOLUMES, Study, VolumeSpec

    root = args.data_root or str(DATA_ROOT)
    if not Path(root).is_dir():
        raise DvaoError(f"{root}: no such data folder (pass --data-root)")
    volumes = TRAIN_VOLUMES
    if args.volumes:
        known = {v.name: v for v in TRAIN_VOLUMES}
        unknown = [n for n in args.volumes if n not in known]
        if unknown:
            raise DvaoError(f"unknown volume(s) {unknown}; known: {', '.join(known)}")
        volumes = tuple(known[n] for n in args.volumes)
    if args.train_volume:
        if args.volumes:
            raise DvaoError("give --volumes or --train-volume, not both")
        volumes = tuple(
            VolumeSpec(path, modality, None, Path(path).name.split(".")[0])
            for path, modality in args.train_volume
        )
        from dvao.cli._common import check_output_folder
        from dvao.volume.io import SUPPORTED_READ, _ending

        for path, _ in args.train_volume:
            if not Path(path).is_dir() and _ending(Path(path), SUPPORTED_READ) is None:
                raise DvaoError(
                    f"--train-volume {path}: not a volume format dvao reads "
                    f"({', '.join(SUPPORTED_READ)})"
                )
        # the work folder never joins an input (a DICOM series folder, say)
        check_output_folder(args.work, [p for p, _ in args.train_volume])
    return Study(
        work=args.work,
        data_root=root,
        size=args.size,
        rays=args.rays,
        tfs_per_volume=args.tfs_per_volume,
        test_tfs=args.test_tfs,
        dataset_seed=args.dataset_seed,
        steps=args.steps,
        early_stop=args.early_stop,
        seeds=tuple(args.seeds),
        filters=args.filters,
        max_filters=args.max_filters,
        strategies=tuple(args.strategies or INJECTIONS),
        losses=tuple(args.losses),
        lr=args.lr,
        precision=args.precision,
        device=args.device,
        threads=args.threads,
        workers=args.workers,
        val_every=args.val_every,
        val_items=args.val_items,
        train_volumes=volumes,
        validation_file=args.validation_file or str(VALIDATION_FILE),
    )


def run(args: argparse.Namespace) -> int:
    from dvao.ao.devices import check_device
    from dvao.train import reproduce as r

    study = study_from_args(args)
    check_device(study.device)
    from dvao.ao.settings import MAX_RAYS
    from dvao.errors import DvaoError
    from dvao.nn.config import INJECTIONS

    for flag, rays in (("--lao-rays", args.lao_rays), ("--mc-rays", args.mc_rays)):
        bad = [k for k in rays if not 1 <= k <= MAX_RAYS]
        if bad:
            raise DvaoError(f"{flag} takes ray counts in 1…{MAX_RAYS}, got {bad[0]}")
    if args.strategy is not None and args.strategy not in INJECTIONS:
        raise DvaoError(
            f"unknown --strategy {args.strategy!r}; choose from {', '.join(INJECTIONS)}"
        )
    if args.study == "dataset":
        r.set_threads(study.threads)
        record = r.prepare_data(study, progress=args.progress)
        for key, b in record["builds"].items():
            print(f"{key}: {b['items']} items, {b['skipped']} skipped, {b['wall_seconds']:.1f} s")
        return 0
    names = (
        ("table1", "table2", "table3", "generalization") if args.study == "all" else (args.study,)
    )
    for name in names:
        if name == "table1":
            r.table1(study, progress=args.progress)
        elif name == "table2":
            r.table2(study, args.strategy, tuple(args.table2_filters), progress=args.progress)
        elif name == "table3":
            r.table3(
                study,
                args.strategy,
                tuple(args.lao_rays),
                tuple(args.mc_rays),
                progress=args.progress,
            )
        elif name == "generalization":
            r.generalization(study, args.strategy, progress=args.progress)
        print((study.work_dir / f"{name}.md").read_text(encoding="utf-8"))
    return 0
