"""``dvao ao VOLUME --tf TF -o OUT``: an ambient occlusion volume (ground truth or LAO).

The output lies on the input's grid (shape, spacing, origin, direction), float32 in [0, 1]
(1 = unoccluded), in the format of its extension. The settings, method, timing and input are
recorded in a sidecar ``OUT.json`` (for every format, so that ``.npy`` outputs have it too).

Refused, with the reason: zero or negative rays or steps, a working set larger than the
available memory (with the estimate), and a TF that makes every sample transparent (AO would be
1 everywhere: ``--allow-transparent`` writes that volume instead of failing).
"""

from __future__ import annotations

import argparse

from dvao.cli._volume_args import VOLUME_HELP, add_volume_arguments
from dvao.infer import AUTO_FALLBACK, DEFAULT_BRICK, MAX_WORK, METHOD_HELP
from dvao.nn.precision import PRECISION_HELP, PRECISIONS
from dvao.resources import available_memory


def register(subparsers: argparse._SubParsersAction) -> None:
    from dvao.ao.coarse import FACTORS

    p = subparsers.add_parser(
        "ao",
        help="compute an ambient occlusion volume (Monte Carlo ground truth, LAO or the learned AO)",
        description="Per-voxel ambient occlusion for a volume and a transfer function "
        "(docs/ao.md). Output on the input's grid, float32 in [0, 1], 1 = unoccluded; "
        "settings in OUT.json beside it.",
    )
    p.add_argument("volume", metavar="VOLUME", help=VOLUME_HELP)
    p.add_argument(
        "--tf", required=True, metavar="TF", help="transfer function file (or preset name)"
    )
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="OUT",
        help="AO volume to write (.nrrd, .nii.gz, .mha, .npy, ...)",
    )
    p.add_argument(
        "--method",
        default=None,
        metavar="NAME",
        help="AO method (default mc, the 512-ray ground truth): " + METHOD_HELP,
    )
    p.add_argument(
        "--preset",
        default=None,
        metavar="NAME",
        help="LAO preset: lao-16, lao-32 (default for LAO) or lao-190; implies --method lao",
    )
    p.add_argument(
        "--model",
        default=None,
        metavar="NAME|DIR",
        help="learned model for --method dvao (default, denoiser, paper, or a model folder)",
    )
    p.add_argument(
        "--precision",
        default=None,
        choices=PRECISIONS,
        help=PRECISION_HELP + " (learned methods only)",
    )
    p.add_argument("--rays", type=int, default=None, help="rays per voxel (default 512 for mc)")
    p.add_argument(
        "--step",
        type=float,
        default=None,
        help="sample distance in world units (smallest voxel spacing; default 0.5); "
        "opacity is corrected for other steps",
    )
    p.add_argument(
        "--device",
        default="cpu",
        help="cpu (numba kernel, default), cuda or cuda:N (Triton kernel; PyTorch without "
        "Triton), or torch-cpu (the PyTorch path on the CPU, a slow cross-check)",
    )
    p.add_argument(
        "--allow-transparent",
        action="store_true",
        help="if the TF makes everything transparent, write AO = 1 instead of failing",
    )
    p.add_argument(
        "--allow-slow",
        action="store_true",
        help=f"run even when the work exceeds {MAX_WORK:.0e} samples (200× the 128³ ground truth)",
    )
    p.add_argument(
        "--engine",
        choices=("local", "dask"),
        default="local",
        help="learned methods: run the network's bricks here (local) or on a Dask cluster",
    )
    p.add_argument(
        "--address",
        default=None,
        help="Dask scheduler address, e.g. tcp://127.0.0.1:8786 (with --engine dask; default: "
        "a local cluster of two workers)",
    )
    from dvao.nn.onnx import RUNTIME_HELP, RUNTIMES

    p.add_argument(
        "--runtime", choices=RUNTIMES, default="torch", help="learned methods: " + RUNTIME_HELP
    )
    p.add_argument(
        "--brick",
        type=int,
        default=None,
        metavar="N",
        help="learned methods: the network runs on bricks of at most N³ voxels, halo included "
        f"(default {DEFAULT_BRICK}; the result does not depend on it, memory does)",
    )
    p.add_argument(
        "--coarsen",
        type=int,
        choices=FACTORS,
        default=1,
        metavar="F",
        help="learned AO and mc-N: compute the AO on a grid F times coarser along each axis "
        "(blocks of voxels averaged, then classified; the rays keep the volume's units) and read "
        "it back on the volume's grid trilinearly: about F³ times less work (default 1)",
    )
    p.add_argument(
        "--confidence",
        action="store_true",
        help="learned AO: run the network again on an independent hint and record how far to "
        "trust its AO (the record's confidence); with --method auto an untrusted learned AO is "
        f"replaced by {AUTO_FALLBACK}'s (about twice the learned AO's time)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object with timings")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_volume_arguments(p)
    p.set_defaults(func=run)


def _method(args: argparse.Namespace):
    """The parsed method of ``--method``/``--preset``/``--rays``/``--model`` (refusals first)."""
    from dvao.ao import LAO_PRESETS
    from dvao.errors import DvaoError
    from dvao.infer import Method, parse_method

    name = args.method or ("lao" if args.preset else "mc")
    if name == "auto":
        for flag in ("preset", "rays", "model", "step"):
            if getattr(args, flag) is not None:
                raise DvaoError(f"--{flag} does not apply to --method auto (it picks the method)")
        return "auto"  # chosen from the volume's grid once it is read
    if args.preset is not None:
        if not name.startswith("lao"):
            raise DvaoError(
                "--preset chooses an LAO ray count; use it with --method lao or lao-boundary"
            )
        if args.preset not in LAO_PRESETS:
            raise DvaoError(
                f"unknown preset {args.preset!r}; choose one of {', '.join(LAO_PRESETS)}"
            )
        light = "lao-boundary" if name.startswith("lao-boundary") else "lao"
        name = f"{light}-{LAO_PRESETS[args.preset].rays}"
    method = parse_method(name, args.rays)
    if args.model is not None:
        if method.family != "dvao":
            raise DvaoError("--model applies to --method dvao only")
        method = Method("dvao", model=args.model)
    if args.precision is not None and method.family != "dvao":
        raise DvaoError("--precision applies to --method dvao only")
    if args.step is not None and not args.step > 0:
        raise DvaoError(f"--step must be a positive distance in world units, got {args.step}")
    return method


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    import numpy as np

    from dvao.ao import ray_geometry
    from dvao.ao.devices import backend_for, check_device
    from dvao.ao.monte_carlo import nominal_samples
    from dvao.ao.numba_backend import estimate_bytes, opaque_bits
    from dvao.cli._common import check_outputs, print_json, volume_output, write_ao_output
    from dvao.cli._tf_args import tf_for_volume
    from dvao.cli._volume_args import volume_from_args
    from dvao.errors import DvaoError
    from dvao.infer import (
        DEFAULT_BRICK,
        DEFAULT_PRECISION,
        ambient_occlusion,
        check_brick,
        resolve_model,
    )

    method = _method(args)
    brick = check_brick(args.brick) if args.brick is not None else DEFAULT_BRICK
    if args.engine == "dask" and (method == "auto" or method.family != "dvao"):
        raise DvaoError("--engine dask runs the learned AO's bricks: use it with --method dvao")
    backend = backend_for(check_device(args.device))  # refused before any work if not here
    inputs = [args.volume, args.tf]
    if method != "auto" and method.family == "dvao":
        inputs.append(str(resolve_model(method.model or "default")))
    from dvao.volume.zarr_store import is_zarr

    if is_zarr(args.output) and _in_bricks(method):
        from dvao.outofcore import resume_folder

        if args.confidence:
            raise DvaoError("--confidence runs in memory; write a .npy, .nii.gz… output instead")
        # the work folder of a killed run is there to be continued: its journal is the output
        check_outputs(
            [*volume_output(args.output), resume_folder(args.output) / "journal.json"], inputs
        )
        return _run_to_zarr(args, method, brick, backend)
    check_outputs(volume_output(args.output), inputs)
    volume = volume_from_args(args, args.volume)
    auto = None
    if method == "auto":
        from dvao.infer import choose_method, parse_method

        name, auto = choose_method(volume.shape)
        method = parse_method(name)
        if not args.json:
            print(auto)
    tf = tf_for_volume(args.tf, volume)
    lut = tf.lookup_table()
    settings = _checked_settings(args, method, volume.shape, volume.spacing)
    geo = ray_geometry(volume.shape, volume.spacing, settings)
    need = estimate_bytes(volume.shape, settings.rays, geo.samples)
    have = available_memory()
    if have is not None and need > have:
        raise DvaoError(
            f"AO of a {list(volume.shape)} volume needs about {need / 2**30:.2f} GiB, "
            f"but only {have / 2**30:.2f} GiB are available; crop or resample it"
        )
    padded = np.pad(volume.data, 1)
    transparent = not opaque_bits(padded, lut).any()
    del padded
    if transparent:
        if not args.allow_transparent:
            raise DvaoError(
                "the TF makes every sample of this volume transparent, so AO = 1 "
                "everywhere; pass --allow-transparent to write that volume"
            )
        ao = np.ones(volume.shape, np.float32)
        record = {"method": method.name, "rays": method.rays, "seconds": 0.0}
        record.update(device=args.device, shape=list(volume.shape), grid=max(volume.shape))
    else:
        result = ambient_occlusion(
            volume,
            tf,
            method,
            step=args.step,
            device=args.device,
            precision=args.precision or DEFAULT_PRECISION,
            progress=not args.no_progress and not args.json,
            allow_slow=True,  # checked above, before the memory checks
            brick=brick,
            engine=args.engine,
            address=args.address,
            runtime=args.runtime,
            confidence=args.confidence,
            fallback=AUTO_FALLBACK if auto is not None else None,
            coarsen=args.coarsen,
        )
        ao, record = result.ao, dict(result.record)
        if "fallback" in record and not args.json:
            print(record["fallback"])
    if auto is not None:
        record["auto"] = auto
    seconds = record["seconds"]
    if method.family != "dvao":
        samples = nominal_samples(volume.shape, settings.rays, geo.samples)
        record["samples_per_ray"] = geo.samples
        record["samples_per_second"] = samples / seconds if seconds > 0 else None
    out = Path(args.output)
    record.update(
        {
            "backend": backend,
            "spacing": list(volume.spacing),
            "transparent_tf": transparent,
            "input": str(args.volume),
            "tf": str(args.tf),
            "normalization": volume.meta.get("normalization"),
            "output": str(out),
        }
    )
    write_ao_output(volume, ao, out, record)
    if args.json:
        print_json(record)
    return 0


def _checked_settings(args: argparse.Namespace, method, shape, spacing):
    """The ray marcher's settings after the work check (its warning printed): a learned method's
    hint is costed as 16-ray Monte Carlo, above every shipped hint, on the grid ``--coarsen``
    times coarser."""
    import sys

    from dvao.infer import Method, check_work, settings_for

    marched = method if method.family != "dvao" else Method("mc", rays=16)
    settings = settings_for(marched, args.step)
    _, warning = check_work(
        shape,
        spacing,
        settings,
        coarsen=args.coarsen,
        allow_slow=args.allow_slow,
        explicit_step=method.family != "dvao"
        and (args.step is not None or method.step is not None),
    )
    if warning is not None:
        print(f"dvao: warning: {warning}", file=sys.stderr)
    return settings


def _in_bricks(method) -> bool:
    """Whether ``method`` writes a ``.zarr`` output slab by slab or brick by brick."""
    if method == "auto":
        return False
    if method.family == "mc":
        return not method.filter
    if method.family == "dvao":
        from dvao.models import DENOISER, model_kind, resolve_model

        return model_kind(resolve_model(method.model or "default")) == DENOISER
    return False


def _source(args: argparse.Namespace):
    """The input, normalised: read box by box when it is a ``.zarr`` store, else whole."""
    from dvao.cli._volume_args import volume_from_args
    from dvao.errors import DvaoError
    from dvao.volume.zarr_store import is_zarr, open_chunked

    if not is_zarr(args.volume):
        return volume_from_args(args, args.volume)
    if args.npz_key:
        raise DvaoError("--npz-key applies to .npz files only")
    source = open_chunked(args.volume)
    if args.window:
        low, high = (float(v) for v in args.window)
        if not high > low:
            raise DvaoError(f"--window must be LOW < HIGH, got {low:g} {high:g}")
        rule = "window"
    else:
        (low, high), rule = source.value_range(), "minmax"
    source.meta["normalization"] = {"rule": rule, "low": low, "high": high}
    return source


def _any_opaque(source, lut) -> bool:
    """Whether the TF makes any voxel of ``source`` opaque (read 32 slices at a time)."""
    from dvao.outofcore import _reader
    from dvao.tf import lookup

    read, every = _reader(source), (slice(None), slice(None))
    return any(
        lookup(lut, read((slice(z, z + 32), *every))).any() for z in range(0, source.shape[0], 32)
    )


def _run_to_zarr(args: argparse.Namespace, method, brick: int, backend: str) -> int:
    """``dvao ao … -o OUT.zarr`` with Monte Carlo or the denoiser: :mod:`dvao.outofcore`."""

    from dvao.ao.monte_carlo import SLAB_BYTES
    from dvao.cli._common import print_json
    from dvao.cli._tf_args import tf_for_volume
    from dvao.errors import DvaoError
    from dvao.outofcore import NETWORK_BYTES_PER_VOXEL, ambient_occlusion_to_zarr

    source = _source(args)
    tf = tf_for_volume(args.tf, source)
    _checked_settings(args, method, source.shape, source.spacing)
    need = SLAB_BYTES + (NETWORK_BYTES_PER_VOXEL * brick**3 if method.family == "dvao" else 0)
    have = available_memory()
    if have is not None and need > have:
        raise DvaoError(
            f"one slab and one brick need about {need / 2**30:.2f} GiB, but only "
            f"{have / 2**30:.2f} GiB are available; give a smaller --brick"
        )
    if not args.allow_transparent and not _any_opaque(source, tf.lookup_table()):
        raise DvaoError(
            "the TF makes every sample of this volume transparent, so AO = 1 everywhere; pass "
            "--allow-transparent to write that volume"
        )
    record = ambient_occlusion_to_zarr(
        source,
        tf,
        method,
        args.output,
        step=args.step,
        device=args.device,
        precision=args.precision,
        brick=brick,
        engine=args.engine,
        address=args.address,
        runtime=args.runtime,
        coarsen=args.coarsen,
        progress=not args.no_progress and not args.json,
        record={
            "backend": backend,
            "input": str(args.volume),
            "tf": str(args.tf),
            "normalization": source.meta.get("normalization"),
        },
    )
    if args.json:
        print_json(record)
    return 0
