"""``dvao dataset build``: (volume, random TF, ground-truth AO) training items; ``dvao dataset info``."""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "dataset",
        help="build and inspect training datasets",
        description="Build and inspect training datasets.",
    )
    sub = p.add_subparsers(dest="dataset_command", metavar="SUBCOMMAND")
    b = sub.add_parser(
        "build",
        help="build (or resume) a dataset folder",
        description="Per volume, K random TFs (paper generator); per (volume, TF) the crop to the TF's "
        "box resized to N³, its opacity and its ground-truth AO. Resumable: re-running skips "
        "finished items; a killed run loses only the items in flight.",
    )
    b.add_argument("volumes", nargs="+", metavar="VOLUME", help="volume files or DICOM folders")
    b.add_argument("--out", required=True, help="dataset folder (created; shared by several calls)")
    b.add_argument(
        "--tfs-per-volume", type=int, default=8, metavar="K", help="random TFs per volume"
    )
    b.add_argument("--size", type=int, default=64, metavar="N", help="item grid N³ (default 64)")
    b.add_argument(
        "--gt-resolution",
        type=int,
        default=None,
        metavar="M",
        help="ground truth on an M³ resampling of the crop box, then resized (default N)",
    )
    b.add_argument("--workers", type=int, default=1, metavar="W", help="worker processes")
    b.add_argument("--seed", type=int, default=0, metavar="S", help="dataset seed")
    b.add_argument(
        "--window",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        default=None,
        help="intensity window for normalisation (e.g. -1024 3071 for HU); default min-max",
    )
    b.add_argument(
        "--engine",
        choices=("local", "dask"),
        default="local",
        help="local process pool, or a Dask distributed cluster",
    )
    b.add_argument(
        "--address",
        default=None,
        help="Dask scheduler address (with --engine dask; default: a local cluster)",
    )
    b.add_argument("--rays", type=int, default=512, metavar="R", help="ground-truth rays per voxel")
    b.add_argument(
        "--step",
        type=float,
        default=0.5,
        help="ray step in original world units (0.5 = definition; longer gets opacity correction)",
    )
    b.add_argument(
        "--step-voxels",
        type=float,
        default=None,
        metavar="F",
        help="step = F × the ground-truth grid's voxel (never below --step), e.g. 0.5",
    )
    b.add_argument("--tf-variant", choices=("paper", "authors-code"), default="paper")
    b.add_argument("--json", action="store_true", help="print a JSON summary")
    b.add_argument("--no-progress", action="store_true", help="no progress bar")
    b.set_defaults(func=run_build)
    i = sub.add_parser("info", help="summary of a dataset folder (rebuilds its manifest)")
    i.add_argument("data", metavar="DIR")
    i.add_argument("--json", action="store_true")
    i.set_defaults(func=run_info)
    p.set_defaults(func=lambda args: p.print_help() or 2)


def check_dataset_files(folder, names=("build.json", "manifest.json")) -> None:
    """Refuse a dataset folder whose ``build.json`` or ``manifest.json`` is not a JSON object
    with the parts dvao reads (one line, instead of a crash deep in the build or training)."""
    import json
    from pathlib import Path

    from dvao.errors import DvaoError

    for name in names:
        path = Path(folder) / name
        if not path.is_file():
            continue
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise DvaoError(f"{path}: corrupt ({exc}); remove it or use another folder") from None
        problem = None
        if not isinstance(doc, dict):
            problem = f"holds a {type(doc).__name__}, not a JSON object"
        elif name == "build.json" and not isinstance(doc.get("config"), dict | None):
            problem = "its 'config' is not an object"
        elif name == "manifest.json" and not (
            isinstance(doc.get("items"), list)
            and all(isinstance(it, dict) for it in doc["items"])
            and isinstance(doc.get("hash"), str)
        ):
            problem = "no list of items and hash"
        if problem:
            fix = "delete it to rebuild it" if name == "manifest.json" else "remove it"
            raise DvaoError(f"{path}: corrupt ({problem}); {fix} or use another folder")


def run_build(args: argparse.Namespace) -> int:
    from pathlib import Path

    from dvao.cli._common import check_output_folder, print_json
    from dvao.data.build import build_dataset
    from dvao.data.build_item import BuildConfig
    from dvao.data.manifest import BUILD_FILE, MANIFEST
    from dvao.errors import DvaoError
    from dvao.volume.io import split_npz_key

    missing = [v for v in args.volumes if not split_npz_key(v)[0].exists()]
    if missing:
        more = f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""
        raise DvaoError(f"no such volume file or folder: {missing[0]}{more}; nothing was built")
    check_output_folder(args.out, args.volumes, files=[BUILD_FILE, MANIFEST])
    if Path(args.out).is_dir():
        check_dataset_files(args.out, names=(BUILD_FILE,))
    config = BuildConfig(
        size=args.size,
        gt_resolution=args.gt_resolution,
        seed=args.seed,
        rays=args.rays,
        step=args.step,
        step_voxels=args.step_voxels,
        tf_variant=args.tf_variant,
    )
    summary = build_dataset(
        args.volumes,
        args.out,
        config,
        args.tfs_per_volume,
        window=args.window,
        workers=args.workers,
        engine=args.engine,
        address=args.address,
        progress=not args.no_progress,
    )
    if args.json:
        print_json(summary)
    else:
        print(
            f"{summary['items']} items in {summary['out']} ({summary['built']} built, "
            f"{summary['skipped']} skipped now, {summary['seconds']:.1f} s); manifest "
            f"{summary['manifest_hash'][:12]}"
        )
    return 0


def run_info(args: argparse.Namespace) -> int:
    import pathlib

    from dvao.cli._common import print_json
    from dvao.data.dataset import split_by_volume
    from dvao.data.manifest import rebuild_manifest
    from dvao.errors import DvaoError

    if not pathlib.Path(args.data).is_dir():
        raise DvaoError(f"{args.data}: no such dataset folder")
    check_dataset_files(args.data, names=("build.json",))
    m = rebuild_manifest(args.data)
    info = {
        "items": len(m["items"]),
        "skipped": len(m["skipped"]),
        "volumes": len(m["volumes"]),
        "hash": m["hash"],
        "build": m["build"],
    }
    if m["items"]:
        s = split_by_volume(m)
        info.update(train_items=len(s.train), val_items=len(s.val), val_volumes=list(s.val_volumes))
    if args.json:
        print_json(info)
    else:
        for k, v in info.items():
            print(f"{k}: {v}")
    return 0
