"""``dvao predict``: AO for any volume and TF with a trained DVAO model."""

from __future__ import annotations

import argparse
import time

from dvao.cli._tf_args import tf_for_volume
from dvao.cli._volume_args import VOLUME_HELP, add_volume_arguments, volume_from_args


def register(subparsers) -> None:
    from dvao.nn.precision import DEFAULT_PRECISION, PRECISION_HELP, PRECISIONS

    p = subparsers.add_parser(
        "predict",
        help="predict an AO volume with a trained DVAO model",
        description="Learned AO on the input's grid: exactly `dvao ao --method dvao --model MODEL`. "
        "The default model (the AO denoiser) corrects 16-ray Monte Carlo (mc-16@1) on the volume's own grid; "
        "the paper's network (--model paper) crops to the TF's non-transparent box, resizes to its "
        "grid, predicts and resizes back (AO = 1 outside the box). The output is written like "
        "`dvao ao` output. In bf16 (what --precision auto picks on a CPU with AMX or a GPU with "
        "bf16; float32 elsewhere) the result depends on the number of CPU threads in the last "
        "bits (oneDNN's reduction order; measured up to 0.047 for the paper's "
        "network); at equal thread counts `ao --method dvao` and `predict` give bit-identical "
        "volumes.",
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
        default=DEFAULT_PRECISION,
        choices=PRECISIONS,
        help=PRECISION_HELP + "; normalisation layers stay float32",
    )
    p.add_argument(
        "--json", action="store_true", help="print one JSON object with timings and settings"
    )
    add_volume_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """The same computation as ``dvao ao --method dvao --model MODEL`` (one front door)."""
    from dvao.cli._common import check_outputs, volume_output, write_ao_output
    from dvao.infer import Method, ambient_occlusion, resolve_model
    from dvao.models import PAPER

    t0 = time.perf_counter()
    check_outputs(volume_output(args.output), [args.volume, args.tf], models=[args.model])
    resolve_model(args.model)  # refuses a missing model before the volume is read
    volume = volume_from_args(args, args.volume)
    tf = tf_for_volume(args.tf, volume)
    result = ambient_occlusion(
        volume, tf, Method("dvao", model=args.model), device=args.device, precision=args.precision
    )
    rec = result.record
    box = rec.get("box")
    report = {
        **rec,
        "method": "dvao",
        "total_seconds": time.perf_counter() - t0,
        "output": str(args.output),
        "normalization": volume.meta.get("normalization"),
    }
    if "box" in report:
        report["crop_box"] = [list(b) for b in box] if box else None
        del report["box"]
    if rec.get("kind") == PAPER and box is None:
        report["note"] = "the TF makes every voxel transparent: AO is 1 everywhere"
    write_ao_output(
        volume, result.ao, args.output, {**report, "input": str(args.volume), "tf": str(args.tf)}
    )
    if args.json:
        from dvao.cli._common import print_json

        print_json(report)
    else:
        print(
            f"wrote {args.output}: learned AO ({rec['kind']}, {rec['model']}) in "
            f"{rec['seconds'] * 1000:.0f} ms on {args.device}"
        )
        if "note" in report:
            print(report["note"])
    return 0
