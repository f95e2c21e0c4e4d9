"""``dvao bake VOLUME --tf TF [--ao AO | --method M] -o OUT``: AO baked into an RGBA volume.

For renderers without an AO input (VTK, PyVista, ParaView, 3D Slicer): RGB = TF colour × AO term,
A = TF opacity, on the volume's grid and geometry (:mod:`dvao.render.bake`,
:mod:`dvao.volume.components`; docs/integrations.md has the recipes). ``--components
intensity-ao`` writes the 2-component (intensity, AO) variant for renderers that mix themselves.
"""

from __future__ import annotations

import argparse

from dvao.cli._volume_args import VOLUME_HELP, add_volume_arguments


def register(subparsers: argparse._SubParsersAction) -> None:
    from dvao.volume.components import COMPONENT_WRITE

    p = subparsers.add_parser(
        "bake",
        help="bake AO into an RGBA volume for VTK, PyVista, ParaView and 3D Slicer",
        description="Writes RGB = TF colour x (1 - strength x (1 - AO)) and A = TF opacity per "
        "voxel, on the volume's grid with its spacing, origin and direction, so that renderers "
        "without an AO input show the AO (docs/integrations.md). Formats: "
        + ", ".join(f"{k} ({v})" for k, v in COMPONENT_WRITE.items())
        + ".",
    )
    p.add_argument("volume", metavar="VOLUME", help=VOLUME_HELP)
    p.add_argument("--tf", required=True, metavar="TF", help="transfer function file or preset")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="file to write")
    ao = p.add_mutually_exclusive_group()
    ao.add_argument(
        "--ao",
        metavar="FILE",
        default=None,
        help="AO volume in [0, 1] covering the volume's box (another grid is resampled onto it)",
    )
    ao.add_argument(
        "--method",
        default=None,
        metavar="NAME",
        help="compute the AO: auto, or a method of `dvao ao --method` (default: dvao)",
    )
    p.add_argument(
        "--strength",
        type=float,
        default=1.0,
        help="AO strength in [0, 1] (the renderer's AO term; default 1)",
    )
    p.add_argument(
        "--components",
        choices=("rgba", "intensity-ao"),
        default="rgba",
        help="rgba (default) or the 2-component (normalised intensity, AO) variant",
    )
    p.add_argument(
        "--dtype",
        choices=("uint8", "float32"),
        default=None,
        help="voxel type: uint8 (default for rgba) or float32 (default for intensity-ao)",
    )
    p.add_argument("--device", default="cpu", help="where a computed AO runs (cpu or cuda)")
    add_volume_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dvao.cli._common import check_outputs
    from dvao.cli._volume_args import volume_from_args
    from dvao.cli.render import check_same_box, compute_ao, load_tf
    from dvao.errors import DvaoError
    from dvao.infer import parse_method, resolve_model
    from dvao.render.bake import bake_rgba, intensity_and_ao, to_uint8
    from dvao.volume.components import component_ending, write_components
    from dvao.volume.io import read_volume
    from dvao.volume.resample import resize_trilinear

    component_ending(args.output)  # an unwritable format is refused before any work
    if not 0.0 <= args.strength <= 1.0:
        raise DvaoError(f"--strength must lie in [0, 1], got {args.strength}")
    dtype = args.dtype or ("uint8" if args.components == "rgba" else "float32")
    method = None
    models = []
    if args.ao is None:
        method = args.method or "dvao"
        if method != "auto":
            m = parse_method(method)  # an unknown name is refused before any work
            if m.family == "dvao":
                models.append(resolve_model(m.model or "default"))
    check_outputs([args.output], [args.volume, args.tf, args.ao], models=models)
    volume = volume_from_args(args, args.volume)
    tf = load_tf(args.tf, volume)
    if args.ao is not None:
        ao_volume = read_volume(args.ao)
        check_same_box(ao_volume, volume)
        ao = ao_volume.data
        if ao.shape != volume.shape:
            ao = resize_trilinear(ao, volume.shape)  # same box: sampled as the renderer does
        source = args.ao
    else:
        ao, record = compute_ao(volume, tf, method, args.device)
        if "auto" in record:
            print(record["auto"])
        source = record.get("method", method)
    if args.components == "rgba":
        data, name = bake_rgba(volume.data, tf, ao, args.strength), "rgba"
    else:
        data, name = intensity_and_ao(volume.data, ao), "intensity_ao"
    data = to_uint8(data) if dtype == "uint8" else data.astype("float32")
    write_components(data, volume, args.output, name)
    z, y, x = volume.shape
    print(
        f"wrote {args.output} ({args.components}, {dtype}, {x} x {y} x {z} voxels, AO from "
        f"{source})"
    )
    return 0
