"""``dvao predict``: AO for any volume and TF with a trained DVAO model."""

from __future__ import annotations

import argparse
import time

from dvao.cli._tf_args import tf_for_volume
from dvao.cli._volume_args import VOLUME_HELP, add_volume_arguments, volume_from_args


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "predict",
        help="predict an AO volume with a trained DVAO model",
        description="Classify the volume with the TF, crop to the TF's non-transparent box, resize to "
        "the model's grid, predict, resize back and place the result on the input's grid (AO = 1 "
        "outside the box). The output is written like `dvao ao` output.",
    )
    p.add_argument("volume", metavar="VOLUME", help=VOLUME_HELP)
    p.add_argument(
        "--tf",
        required=True,
        help="transfer function file (.json, .itf, .vp, .vp.json) or preset name",
    )
    p.add_argument(
        "--model",
        default="default",
        help="'default' (the shipped model), a model folder, a training run or a .safetensors file",
    )
    p.add_argument(
        "-o", "--output", required=True, help="AO volume to write (.nrrd, .nii.gz, .mha, .npy, ...)"
    )
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.add_argument(
        "--precision",
        default="bf16",
        choices=("float32", "bf16", "fp16"),
        help="network arithmetic, as in training (normalisation layers stay float32); default bf16",
    )
    p.add_argument(
        "--json", action="store_true", help="print one JSON object with timings and settings"
    )
    add_volume_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dvao.cli._common import check_outputs, volume_output, write_ao_output
    from dvao.infer import Predictor

    t0 = time.perf_counter()
    check_outputs(volume_output(args.output), [args.volume, args.tf], models=[args.model])
    volume = volume_from_args(args, args.volume)
    tf = tf_for_volume(args.tf, volume)
    predictor = Predictor(args.model, device=args.device, precision=args.precision)
    pred = predictor.predict(volume, tf)
    settings = {
        "method": "dvao",
        "model": str(predictor.path),
        "model_config": predictor.config.to_dict(),
        "device": args.device,
        "precision": args.precision,
        "crop_box": [list(b) for b in pred.box] if pred.box else None,
        "normalization": volume.meta.get("normalization"),
    }
    report = {
        "seconds": pred.seconds,
        "total_seconds": time.perf_counter() - t0,
        "device": args.device,
        "method": "dvao",
        "output": str(args.output),
        "shape": list(volume.shape),
        **{k: v for k, v in settings.items() if k not in ("method", "device")},
    }
    if pred.box is None:
        report["note"] = "the TF makes every voxel transparent: AO is 1 everywhere"
    write_ao_output(
        volume, pred.ao, args.output, {**report, "input": str(args.volume), "tf": str(args.tf)}
    )
    if args.json:
        from dvao.cli._common import print_json

        print_json(report)
    else:
        print(
            f"wrote {args.output}: DVAO prediction in {pred.seconds * 1000:.0f} ms "
            f"({predictor.config.injection}, {predictor.size}³, {args.device})"
        )
        if pred.box is None:
            print(report["note"])
    return 0
