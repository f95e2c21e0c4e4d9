"""``dvao model info [MODEL] [--json]``: what a trained model is (the shipped default if omitted).

Kept in its own module; :mod:`dvao.cli.model` lists :func:`register_info` among its actions.
"""

from __future__ import annotations

import argparse


def register_info(actions: argparse._SubParsersAction) -> None:
    p = actions.add_parser(
        "info",
        help="a trained model's config, size, training and validation scores",
        description="Describe a trained model: architecture, parameters, file size, how it was "
        "trained and its validation scores beside LAO (default: the shipped model).",
    )
    p.add_argument(
        "model",
        nargs="?",
        default=None,
        help="model folder, run folder or .safetensors file (default: the shipped model)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_info)


def run_info(args: argparse.Namespace) -> int:
    from dvao.cli._common import print_json
    from dvao.models import DENOISER, model_kind, resolve_model
    from dvao.models.folder import model_info
    from dvao.nn.config import ModelConfig

    args.model = resolve_model("default" if args.model is None else args.model)
    if model_kind(args.model) == DENOISER:
        return _denoiser_info(args)
    info = model_info(args.model)
    if args.json:
        print_json(info)
        return 0
    c = info["config"]
    print(f"{info['path']}")
    print(f"  {ModelConfig.from_dict(c).describe()}")
    print(
        f"  parameters : {info['parameters']:,} ({info['weights_dtype']}, {info['file_mb']:.1f} MB file)"
    )
    t = info.get("training") or {}
    if t:
        print(
            f"  trained    : {t.get('steps')} steps, {t.get('minutes', float('nan')):.0f} min, "
            f"loss {t.get('loss')}, {t.get('train_items')} train / {t.get('val_items')} val items"
        )
    for name, m in (info.get("validation") or {}).items():
        print(
            f"  {name:<10} : SSIM-2D {m['ssim2d']:.4f}  SSIM-3D {m['ssim3d']:.4f}  MSE {m['mse']:.2e}"
        )
    return 0


def _denoiser_info(args: argparse.Namespace) -> int:
    """``dvao model info`` for an AO-denoiser folder (:mod:`dvao.nn.denoiser`)."""
    from dvao.cli._common import print_json
    from dvao.models import WEIGHTS_FILE, load_denoiser
    from dvao.nn.denoiser import count_parameters

    model, doc = load_denoiser(args.model)
    info = {
        "path": str(args.model),
        "kind": "denoiser",
        "config": doc["model"],
        "parameters": count_parameters(model),
        "file_mb": (args.model / WEIGHTS_FILE).stat().st_size / 1e6,
        "training": doc.get("training"),
        "tune": doc.get("tune"),
    }
    if args.json:
        print_json(info)
        return 0
    c = info["config"]
    print(info["path"])
    hint = f"MC-{c['hint_rays']}@{c['hint_step']:g} hint"
    if c.get("hint_coarsen", 1) > 1:
        hint += f" on a {c['hint_coarsen']}× coarser grid"
    net = f"{c['arch']} network {c['filters']}"
    if c.get("unshuffle", 1) > 1:
        net += f" at 1/{c['unshuffle']} resolution"
    print(f"  AO denoiser: {hint} + {net}, any grid")
    print(f"  parameters : {info['parameters']:,} (float32, {info['file_mb']:.1f} MB file)")
    t = info["tune"] or {}
    if t:
        print(
            f"  tune split : SSIM-2D {t['ssim2d']:.4f} (its hint {t['hint_ssim2d']:.4f}), "
            f"MSE {t['mse']:.2e} at step {t['step']}"
        )
    return 0
