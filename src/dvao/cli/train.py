"""``dvao train``: train a DVAO model on a dataset folder (paper Sect. 3.5).

Data-parallel: ``torchrun --nproc-per-node P -m dvao.cli train ...``.
"""

from __future__ import annotations

import argparse

# The network's options default to None here and take dvao.nn.ModelConfig's defaults in run()
# (importing dvao.nn loads torch, which the CLI's start does not); the training options read theirs
# from dvao.train.TrainConfig (light).
_MODEL_OPTIONS = (
    "injection",
    "filters",
    "max_filters",
    "downsample",
    "block_order",
    "first_norm",
    "level",
)


def register(subparsers) -> None:
    from dvao.nn.precision import PRECISION_HELP, PRECISIONS
    from dvao.train.config import HEAD_BIASES, TrainConfig

    d = TrainConfig()
    p = subparsers.add_parser(
        "train",
        help="train a model on a dataset folder",
        description="RAdam + Lookahead (lr 1e-3), batch 1, ReduceLROnPlateau and early stopping on "
        "the validation loss; bf16 autocast on a CPU with AMX or a GPU with bf16, float32 "
        "elsewhere (--precision auto). Writes a run folder (checkpoints, log, best model).",
    )
    p.add_argument(
        "--data", required=True, metavar="DIR", help="dataset folder (dvao dataset build)"
    )
    p.add_argument("--out", required=True, metavar="RUN", help="run folder")
    p.add_argument("--injection", default=None, help="injection strategy (default preclassified)")
    p.add_argument("--loss", default=d.loss, help="mse, dssim2d, dssim3d, dssim2d+mse, dssim3d+mse")
    p.add_argument(
        "--filters", type=int, default=None, metavar="F", help="filters of the first block"
    )
    p.add_argument(
        "--max-filters", type=int, default=None, metavar="C", help="cap on filters per block"
    )
    p.add_argument("--downsample", choices=("trilinear", "nearest"), default=None)
    p.add_argument("--block-order", choices=("paper", "authors"), default=None)
    p.add_argument(
        "--first-norm",
        choices=("instance", "mean"),
        default=None,
        help="the first block's first normalisation: instance (paper) or mean (a variant that "
        "keeps the opacity's scale; docs/reproduction.md)",
    )
    p.add_argument(
        "--level",
        choices=("none", "adain"),
        default=None,
        help="tell the decoder the input's overall level: none (paper) or adain (a variant: the "
        "input's mean and its log condition every decoder block; docs/reproduction.md)",
    )
    p.add_argument("--steps", type=int, default=d.steps, metavar="N", help="stop after N steps")
    p.add_argument("--epochs", type=int, default=d.epochs, metavar="E", help="stop after E epochs")
    p.add_argument(
        "--val-every",
        type=int,
        default=d.val_every,
        metavar="K",
        help="validate every K steps (default: every epoch)",
    )
    p.add_argument(
        "--val-items",
        type=int,
        default=d.val_items,
        metavar="V",
        help="validate on the first V validation items only",
    )
    p.add_argument("--lr", type=float, default=d.lr)
    p.add_argument(
        "--precision",
        choices=PRECISIONS,
        default=d.precision,
        help=PRECISION_HELP + "; auto keeps runs and resumes bit-identical (docs/precision.md)",
    )
    p.add_argument("--threads", type=int, default=d.threads, metavar="T", help="torch threads")
    p.add_argument("--seed", type=int, default=d.seed, metavar="S")
    p.add_argument("--split-seed", type=int, default=d.split_seed)
    p.add_argument("--no-augment", action="store_true", help="no random permutations/flips")
    p.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every, metavar="K")
    p.add_argument(
        "--max-minutes",
        type=float,
        default=d.max_minutes,
        help="stop cleanly after this much training time (validates and checkpoints)",
    )
    p.add_argument(
        "--resume", action="store_true", help="continue the run in --out from its last checkpoint"
    )
    p.add_argument(
        "--init",
        metavar="MODEL",
        default=d.init,
        help="start from the weights of an exported model (shipped name such as 'paper', model "
        "folder or run); the architecture must match",
    )
    p.add_argument(
        "--head-bias",
        choices=HEAD_BIASES,
        default=d.head_bias,
        help="the head's bias at the start: default (PyTorch's, the paper's) or mean (the logit "
        "of the training split's mean AO; docs/reproduction.md)",
    )
    p.add_argument("--device", choices=("cpu", "cuda"), default=d.device)
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def check_model_fits(model_config) -> None:
    """Refuse a network whose weights and optimiser state would not fit in memory (counted on a
    network built on the meta device: nothing is allocated)."""
    import torch

    from dvao.errors import DvaoError
    from dvao.nn import build_model, count_parameters
    from dvao.resources import available_memory

    with torch.device("meta"):
        params = count_parameters(build_model(model_config))
    need = params * 4 * 5  # weights, gradients, two RAdam moments, Lookahead's slow weights
    have = available_memory()
    if have is not None and need > have:
        raise DvaoError(
            f"a network with --filters {model_config.filters} and --max-filters "
            f"{model_config.max_filters} has {params:,} parameters and needs about "
            f"{need / 2**30:.1f} GiB to train, but {have / 2**30:.1f} GiB are available"
        )


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from dvao.atomic import remove_stale_temporaries
    from dvao.cli._common import check_output_folder, print_json
    from dvao.cli.dataset import check_dataset_files
    from dvao.data.manifest import read_manifest
    from dvao.errors import DvaoError
    from dvao.nn import ModelConfig
    from dvao.train.config import TrainConfig
    from dvao.train.paper import train

    if not Path(args.data).is_dir():
        raise DvaoError(f"{args.data}: no such dataset folder")
    check_output_folder(args.out, [args.data], files=["config.json", "log.jsonl", "last.json"])
    check_dataset_files(args.data)
    sizes = {it.get("size") for it in read_manifest(args.data)["items"]}
    size = sizes.pop() if len(sizes) == 1 else 64
    if not isinstance(size, int) or isinstance(size, bool):
        raise DvaoError(f"{args.data}: corrupt manifest (item size {size!r}); delete it to rebuild")
    given = {k: getattr(args, k) for k in _MODEL_OPTIONS if getattr(args, k) is not None}
    model_config = ModelConfig(size=size, **given)
    check_model_fits(model_config)
    for folder in (Path(args.out), Path(args.out) / "best"):
        remove_stale_temporaries(folder)  # of writes a killed run left (their PID is gone)
    config = TrainConfig(
        data=str(args.data),
        loss=args.loss,
        lr=args.lr,
        steps=args.steps,
        epochs=args.epochs,
        val_every=args.val_every,
        val_items=args.val_items,
        precision=args.precision,
        seed=args.seed,
        split_seed=args.split_seed,
        augment=not args.no_augment,
        checkpoint_every=args.checkpoint_every,
        threads=args.threads,
        device=args.device,
        max_minutes=args.max_minutes,
        init=args.init,
        head_bias=args.head_bias,
    )
    summary = train(
        model_config, config, args.out, resume=args.resume, progress=not args.no_progress
    )
    if summary.get("world_size", 1) > 1:
        import torch.distributed as td

        rank = td.get_rank()
        td.destroy_process_group()
        if rank:
            return 0
    if args.json:
        print_json(summary)
    else:
        best = summary.get("best") or {}
        print(
            f"{summary['steps']} steps ({summary['stopped']}); best validation loss "
            f"{best.get('loss', float('nan')):.4f}, SSIM-2D {best.get('ssim2d', float('nan')):.4f} "
            f"at step {best.get('step')}; run in {summary['out']}"
        )
    return 0
