"""``dvao compare``: ground truth, DVAO and LAO side by side (the paper's Fig. 4 and 8, Table 3)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from dvao.cli._tf_args import tf_for_volume
from dvao.cli._volume_args import VOLUME_HELP, add_volume_arguments, volume_from_args


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "compare",
        help="render without AO, with ground-truth AO, with DVAO and with LAO; table of SSIM/MSE/time",
        description="One figure in the manner of the paper's Fig. 4 and 8: renders without AO, with "
        "ground-truth AO (Monte Carlo, 512 rays), with DVAO and with LAO; AO-only views; differences "
        "against the ground truth scaled by 3; and a table of SSIM-2D, SSIM-3D, MSE and time per method.",
    )
    p.add_argument("volume", metavar="VOLUME", help=VOLUME_HELP)
    p.add_argument("--tf", required=True, help="transfer function file or preset name")
    p.add_argument("-o", "--output", required=True, help="figure to write (.png)")
    p.add_argument(
        "--model",
        default=None,
        help="learned model for dvao (default, denoiser, paper, or a model folder)",
    )
    p.add_argument(
        "--methods",
        nargs="+",
        metavar="M",
        default=None,
        help="methods beside the ground truth (default: auto dvao lao-32; names as dvao ao "
        "--method)",
    )
    p.add_argument("--lao", default="lao-32", help="LAO preset: lao-16, lao-32 or lao-190")
    p.add_argument(
        "--resize",
        type=int,
        metavar="N",
        default=None,
        help="resample the volume so that its longest axis has N voxels first (faster)",
    )
    p.add_argument(
        "--size",
        type=int,
        nargs=2,
        metavar=("W", "H"),
        default=(384, 384),
        help="size of each rendered panel",
    )
    p.add_argument("--azimuth", type=float, default=30.0)
    p.add_argument("--elevation", type=float, default=20.0)
    p.add_argument(
        "--zoom",
        type=float,
        default=0.8,
        help="camera distance factor (1 frames the bounding sphere)",
    )
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.add_argument("--json", action="store_true", help="print the table as one JSON object")
    p.add_argument(
        "--table", metavar="FILE", default=None, help="also write the table as JSON to FILE"
    )
    add_volume_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dvao.atomic import atomic_write_text
    from dvao.cli._common import check_outputs, json_default, png_output, print_json
    from dvao.compare import compare, save_figure
    from dvao.infer import resolve_device
    from dvao.render import Camera, RenderSettings

    check_outputs(
        [png_output(args.output, "the figure"), args.table],
        [args.volume, args.tf],
        models=[args.model],
    )
    resolve_device(args.device)
    volume = volume_from_args(args, args.volume)
    if args.resize:
        from dvao.errors import DvaoError
        from dvao.volume.grid import resample_to_grid

        if args.resize < 2:
            raise DvaoError(f"--resize must be at least 2, got {args.resize}")
        volume = resample_to_grid(volume, args.resize)
    tf = tf_for_volume(args.tf, volume)
    camera = Camera(azimuth=args.azimuth, elevation=args.elevation, zoom=args.zoom)
    settings = RenderSettings(width=args.size[0], height=args.size[1])
    result = compare(
        volume,
        tf,
        methods=args.methods,
        model=args.model,
        lao=args.lao,
        device=args.device,
        camera=camera,
        settings=settings,
        progress=not args.json,
    )
    save_figure(
        result,
        args.output,
        title=f"{Path(args.volume).name}, {volume.shape[2]}×"
        f"{volume.shape[1]}×{volume.shape[0]} voxels",
    )
    report = {
        "volume": str(args.volume),
        "shape": list(volume.shape),
        "tf": str(args.tf),
        "figure": str(args.output),
        "device": args.device,
        "methods": result.table(),
        "notes": result.notes,
    }
    if args.table:
        atomic_write_text(args.table, json.dumps(report, indent=2, default=json_default) + "\n")
    if args.json:
        print_json(report)
    else:
        print(format_table(result.table()))
        for note in result.notes:
            print(f"note: {note}")
        print(f"wrote {args.output}")
    return 0


def format_table(rows) -> str:
    lines = [f"{'method':<14} {'SSIM-2D':>8} {'SSIM-3D':>8} {'MSE':>10} {'time':>10}"]
    for r in rows:
        lines.append(
            f"{r['method']:<14} {r['ssim2d']:>8.4f} {r['ssim3d']:>8.4f} {r['mse']:>10.2e} "
            f"{r['seconds'] * 1000:>8.0f} ms"
        )
    return "\n".join(lines)
