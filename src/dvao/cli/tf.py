"""``dvao tf``: random TFs (the paper's generator), format conversion, pictures, presets.

::

    dvao tf random VOLUME --seed N -o TF.json [--variant paper|authors-code] [--window LO HI]
    dvao tf convert IN OUT [--format dvao|paraview|itf] [--colors FILE[:NAME]]
    dvao tf show TF [--volume VOLUME] [--window LO HI] -o PNG
    dvao tf presets [--json]

``TF`` and ``IN`` may be a file (.json, .itf, .vp, .vp.json, Slicer presets .xml), ``FILE:NAME``
(the preset ``NAME`` of a preset list) or a preset name.
"""

from __future__ import annotations

import argparse

from dvao.cli._volume_args import VOLUME_HELP, add_volume_arguments


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "tf",
        help="transfer functions: random (paper's generator), convert, show, presets",
        description="Transfer-function tools. Files: .json (dvao native, ParaView presets, Slicer "
        ".vp.json), .itf (Inviwo), .vp (3D Slicer, import only).",
    )
    sub = p.add_subparsers(dest="tf_command", metavar="ACTION")

    r = sub.add_parser(
        "random",
        help="a random trapezoid TF centred on histogram peaks",
        description="The paper's random opacity TF (Sect. 3.1): 1-5 trapezoids on "
        "the volume's persistent histogram peaks. The seed, variant, "
        "peaks and trapezoids are recorded in the file.",
    )
    r.add_argument("volume", metavar="VOLUME", help=VOLUME_HELP)
    r.add_argument("--seed", type=int, required=True, help="random seed (non-negative integer)")
    r.add_argument(
        "-o", "--output", required=True, metavar="TF", help="output file (.json or .itf)"
    )
    r.add_argument(
        "--variant",
        choices=("paper", "authors-code"),
        default="paper",
        help="the paper's distributions (default) or those of the authors' code",
    )
    r.add_argument(
        "--format",
        choices=("dvao", "paraview", "itf"),
        default=None,
        help="output format (default: by extension)",
    )
    add_volume_arguments(r)
    r.set_defaults(func=run_random)

    c = sub.add_parser(
        "convert",
        help="convert between TF file formats",
        description="Read IN (file or preset name) and write OUT; the format follows "
        "the extension (.json: dvao native, .itf: Inviwo) or --format.",
    )
    c.add_argument("input", metavar="IN", help="TF file or preset name")
    c.add_argument("output", metavar="OUT", help="output file (.json or .itf)")
    c.add_argument(
        "--format",
        choices=("dvao", "paraview", "itf"),
        default=None,
        help="output format; 'paraview' writes a plain ParaView preset",
    )
    c.add_argument(
        "--colors",
        metavar="FILE[:NAME]",
        default=None,
        help="replace the colours by those of a TF file or colour-only preset, e.g. "
        "ColorMaps.json:Viridis (ParaView colour maps, IndexedColors included)",
    )
    c.set_defaults(func=run_convert)

    s = sub.add_parser("show", help="plot a TF over a volume's histogram (PNG)")
    s.add_argument("tf", metavar="TF", help="TF file or preset name")
    s.add_argument(
        "--volume", metavar="VOLUME", default=None, help="volume whose histogram to show"
    )
    s.add_argument("-o", "--output", required=True, metavar="PNG", help="output image")
    add_volume_arguments(s)
    s.set_defaults(func=run_show)

    ps = sub.add_parser("presets", help="list the named presets")
    ps.add_argument("--json", action="store_true", help="print JSON")
    ps.set_defaults(func=run_presets)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def load_tf(name: str):
    """A TF from a file, or a preset when no such file exists and the name is a preset."""
    from dvao.tf.formats import read_tf_or_preset

    return read_tf_or_preset(name)


def run_random(args: argparse.Namespace) -> int:
    from dvao.cli._common import check_outputs, tf_output
    from dvao.cli._volume_args import volume_from_args
    from dvao.tf.formats import format_for_path, write_tf
    from dvao.tf.random import random_transfer_function

    check_outputs([tf_output(args.output, args.format)], [args.volume])
    fmt = args.format or format_for_path(args.output, writing=True)
    volume = volume_from_args(args, args.volume)
    norm = volume.meta["normalization"]
    data_range = (norm["low"], norm["high"]) if norm["high"] > norm["low"] else None
    tf = random_transfer_function(volume.data, args.seed, args.variant, data_range=data_range)
    tf.meta["volume"] = str(args.volume)
    tf.meta["normalization"] = dict(norm)
    write_tf(tf, args.output, fmt)
    centres = ", ".join(f"{t['center']:.3f}" for t in tf.meta["trapezoids"])
    print(
        f"wrote {args.output}: {len(tf.meta['trapezoids'])} trapezoid(s) at {centres} "
        f"(seed {args.seed}, {args.variant})"
    )
    return 0


def run_convert(args: argparse.Namespace) -> int:
    from dvao.cli._common import check_outputs, tf_output
    from dvao.errors import DvaoError
    from dvao.tf.formats import (
        apply_colors,
        format_for_path,
        read_colors,
        split_tf_spec,
        tf_spec_exists,
        write_tf,
    )

    inputs = [split_tf_spec(args.input)[0]]
    if args.colors is not None:
        inputs.append(split_tf_spec(args.colors)[0])
    check_outputs([tf_output(args.output, args.format)], inputs)
    fmt = args.format or format_for_path(args.output, writing=True)
    colors = None
    if args.colors is not None:
        if not tf_spec_exists(args.colors):
            raise DvaoError(f"--colors: no such file: {args.colors}")
        colors = read_colors(args.colors)
    tf = load_tf(args.input)
    if colors is not None:
        tf = apply_colors(tf, colors)
    write_tf(tf, args.output, fmt)
    return 0


def run_show(args: argparse.Namespace) -> int:
    from dvao.cli._common import check_outputs, png_output
    from dvao.tf.formats import split_tf_spec
    from dvao.tf.plot import plot_tf

    check_outputs(
        [png_output(args.output, "the picture")], [split_tf_spec(args.tf)[0], args.volume]
    )
    tf = load_tf(args.tf)
    intensity = None
    if args.volume is not None:
        from dvao.cli._volume_args import volume_from_args

        volume = volume_from_args(args, args.volume)
        intensity = volume.data
        norm = volume.meta["normalization"]
        if norm["high"] > norm["low"]:  # a constant volume: the TF is plotted as it is
            from dvao.tf.space import tf_on_volume

            tf = tf_on_volume(tf, volume)
    plot_tf(tf, intensity, path=args.output)
    return 0


def run_presets(args: argparse.Namespace) -> int:
    from dvao.cli._common import print_json
    from dvao.tf.presets import PRESETS

    rows = []
    for name, make in PRESETS.items():
        tf = make()
        rows.append(
            {
                "name": name,
                "space": tf.meta.get("space"),
                "data_range": list(tf.data_range) if tf.data_range else None,
                "points": len(tf.opacity_points),
            }
        )
    if args.json:
        print_json(rows)
    else:
        for r in rows:
            rng = (
                f"data range {r['data_range'][0]:g} .. {r['data_range'][1]:g}"
                if r["data_range"]
                else "normalised"
            )
            print(f"{r['name']:<16} {r['space']:<11} {rng}")
    return 0
