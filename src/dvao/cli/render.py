"""``dvao render VOLUME --tf TF -o PNG``: a direct volume rendering with ambient occlusion.

The AO comes from a file (``--ao FILE``: any resolution covering the volume's box) or is computed
(``--ao-method NAME``: any method of ``dvao ao --method``, or ``auto``: the fastest method the
committed quality benchmark puts at mean SSIM-2D ≥ 0.95 at the nearest grid). An AO file covers the box when it has the volume's shape (its
geometry is then not consulted: ``.npy`` files carry none) or when its physical extent
(shape × spacing, per axis) matches the volume's within 1 %; anything else is refused.
"""

from __future__ import annotations

import argparse
import time

from dvao.cli._volume_args import VOLUME_HELP, add_volume_arguments


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "render",
        help="render a volume with its TF and ambient occlusion to a PNG",
        description="Emission-absorption ray casting with gradient shading; AO multiplies the "
        "ambient term (docs/rendering.md). Linear RGB, 8 bits per channel.",
    )
    p.add_argument("volume", metavar="VOLUME", help=VOLUME_HELP)
    p.add_argument(
        "--tf", required=True, metavar="TF", help="transfer function file (or the name of a preset)"
    )
    p.add_argument("-o", "--output", required=True, metavar="PNG", help="image to write")
    ao = p.add_mutually_exclusive_group()
    ao.add_argument(
        "--ao",
        metavar="FILE",
        default=None,
        help="AO volume in [0, 1] (1 = unoccluded) covering the volume's box",
    )
    ao.add_argument(
        "--ao-method",
        default="none",
        metavar="NAME",
        help="compute the AO: none (default), auto, or a method of `dvao ao --method` "
        "(mc, mc-N, mc-N+filter, lao, lao-N, dvao, dvao:MODEL)",
    )
    p.add_argument(
        "--model",
        default=None,
        help="learned model for --ao-method dvao (default, denoiser, paper, or a model folder)",
    )
    p.add_argument("--azimuth", type=float, default=30.0, help="degrees around +z (default 30)")
    p.add_argument("--elevation", type=float, default=20.0, help="degrees above xy (default 20)")
    p.add_argument(
        "--zoom",
        type=float,
        default=1.0,
        help="distance factor: 1 frames the box's bounding sphere, 2 is twice as far",
    )
    p.add_argument("--fov", type=float, default=30.0, help="vertical field of view, degrees")
    p.add_argument("--orthographic", action="store_true", help="orthographic projection")
    p.add_argument(
        "--size",
        nargs=2,
        type=int,
        default=(512, 512),
        metavar=("W", "H"),
        help="image size in pixels (default 512 512)",
    )
    p.add_argument("--no-shading", action="store_true", help="no gradient (Blinn-Phong) shading")
    p.add_argument(
        "--ao-strength",
        type=float,
        default=1.0,
        help="AO strength in [0, 1]: AO_s = 1 - s * (1 - AO) (default 1)",
    )
    p.add_argument(
        "--background",
        nargs=3,
        type=float,
        default=(0.0, 0.0, 0.0),
        metavar=("R", "G", "B"),
        help="background colour in [0, 1] (default black)",
    )
    p.add_argument(
        "--step",
        type=float,
        default=0.5,
        help="sampling distance in world units (smallest voxel spacing; default 0.5)",
    )
    p.add_argument("--device", default="cpu", choices=("cpu", "cuda"), help="where to render")
    add_volume_arguments(p)
    p.set_defaults(func=run)


def load_tf(name: str, volume):
    """A TF file (or preset name) expressed on the volume's normalised intensities."""
    from dvao.cli._tf_args import tf_for_volume

    return tf_for_volume(name, volume)


def check_same_box(ao, volume, what: str = "AO volume") -> None:
    """Refuse an AO volume that does not cover the volume's world box (see module docstring)."""
    from dvao.errors import DvaoError

    if tuple(ao.shape) == tuple(volume.shape):
        return
    for axis, (a, v) in enumerate(zip(ao.extent_mm, volume.extent_mm)):
        if abs(a - v) > 0.01 * v:
            raise DvaoError(
                f"{what} covers {[round(e, 3) for e in ao.extent_mm]} mm [z, y, x] but the volume "
                f"covers {[round(e, 3) for e in volume.extent_mm]} mm (axis {'zyx'[axis]}); "
                "resample it onto the volume's box"
            )


def compute_ao(volume, tf, method: str, device: str, model: str | None = None):
    """``(ao, record)`` for ``method`` through the one front door (:mod:`dvao.infer`)."""
    from dvao.infer import Method, ambient_occlusion, parse_method

    if method == "auto":
        result = ambient_occlusion(volume, tf, "auto", device=device)
    else:
        m = parse_method(method)
        if model is not None:
            m = Method("dvao", model=model)
        result = ambient_occlusion(volume, tf, m, device=device)
    return result.ao, result.record


def run(args: argparse.Namespace) -> int:
    import torch

    from dvao.cli._common import check_outputs, png_output
    from dvao.cli._volume_args import volume_from_args
    from dvao.errors import DvaoError
    from dvao.infer import parse_method, resolve_device
    from dvao.render import Camera, RenderSettings, render, save_png
    from dvao.volume.io import read_volume

    resolve_device(args.device)

    model = None
    if args.ao_method not in ("none", "auto"):
        m = parse_method(args.ao_method)  # unknown names refused before any work
        if args.model is not None and m.family != "dvao":
            raise DvaoError("--model applies to --ao-method dvao only")
        model = args.model or (m.model if m.family == "dvao" else None)
    check_outputs([png_output(args.output)], [args.volume, args.tf, args.ao], models=[model])
    settings = RenderSettings(
        width=args.size[0],
        height=args.size[1],
        step=args.step,
        shading=not args.no_shading,
        ao_strength=args.ao_strength,
        background=tuple(args.background),
    )
    camera = Camera(
        azimuth=args.azimuth,
        elevation=args.elevation,
        zoom=args.zoom,
        fov=args.fov,
        projection="orthographic" if args.orthographic else "perspective",
    )
    volume = volume_from_args(args, args.volume)
    tf = load_tf(args.tf, volume)
    start = time.perf_counter()
    ao = None
    if args.ao is not None:
        ao_volume = read_volume(args.ao)
        check_same_box(ao_volume, volume)
        ao = ao_volume.data
    elif args.ao_method != "none":
        ao, record = compute_ao(volume, tf, args.ao_method, args.device, args.model)
        if "auto" in record:
            print(record["auto"])
    ao_seconds = time.perf_counter() - start
    intensity = torch.from_numpy(volume.data).to(args.device)
    start = time.perf_counter()
    image = render(intensity, volume.spacing, tf, ao=ao, camera=camera, settings=settings)
    seconds = time.perf_counter() - start
    save_png(
        image,
        args.output,
        metadata={
            "camera": camera.to_dict(),
            "settings": settings.to_dict(),
            "volume": args.volume,
            "tf": args.tf,
            "ao": args.ao or args.ao_method,
        },
    )
    ao_note = f", AO {ao_seconds:.1f} s" if args.ao_method not in ("none",) else ""
    print(
        f"wrote {args.output} ({settings.width} x {settings.height}, render {seconds:.1f} s"
        f"{ao_note})"
    )
    return 0
