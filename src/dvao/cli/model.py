"""``dvao model ACTION``: inspect DVAO network architectures and trained models.

Actions, each a ``_register_<action>(actions)`` function that adds its parser and sets ``func``:

* ``summary``: parameters, memory and measured forward time of an architecture.

A new action is one more ``_register_...`` function and one more entry in :data:`ACTIONS`.
"""

from __future__ import annotations

import argparse
from typing import Any

from dvao.errors import DvaoError
from dvao.nn.precision import DEFAULT_PRECISION


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "model",
        help="inspect DVAO network architectures and models (summary, info), export to ONNX",
        description="Inspect DVAO network architectures and models.",
    )
    actions = parser.add_subparsers(dest="model_action", metavar="ACTION")
    for add in ACTIONS:
        add(actions)
    parser.set_defaults(func=lambda args: parser.print_help() or 2)


# -- summary ---------------------------------------------------------------------------------------


def _register_summary(actions: argparse._SubParsersAction) -> None:
    from dvao.nn.config import INJECTIONS
    from dvao.nn.precision import PRECISION_HELP, PRECISIONS

    p = actions.add_parser(
        "summary",
        help="parameters, memory and forward time of a network architecture",
        description="Build a DVAO network with random weights and report its parameter count, "
        "parameter bytes (float32 and float16), per-level filters, the extra memory one forward "
        "pass needs (growth of the process's peak resident set on CPU; peak allocated tensor "
        "memory on CUDA), and the forward time measured here (warm-up, then the median of "
        "--repeats runs).",
    )
    p.add_argument(
        "--injection",
        choices=INJECTIONS,
        default="preclassified",
        help="injection strategy (default preclassified)",
    )
    p.add_argument(
        "--filters",
        type=int,
        default=16,
        metavar="F",
        help="filters of the first ConvBlock (default 16)",
    )
    p.add_argument(
        "--size",
        type=int,
        default=128,
        metavar="N",
        help="input grid N³, a power of two (default 128)",
    )
    p.add_argument(
        "--max-filters",
        type=int,
        default=512,
        metavar="C",
        help="cap on filters per ConvBlock (default 512)",
    )
    p.add_argument("--downsample", choices=("trilinear", "nearest"), default="trilinear")
    p.add_argument("--block-order", choices=("paper", "authors"), default="paper")
    p.add_argument(
        "--precision", choices=PRECISIONS, default=DEFAULT_PRECISION, help=PRECISION_HELP
    )
    p.add_argument("--device", default="cpu", help="cpu (default) or cuda")
    p.add_argument("--batch", type=int, default=1, help="batch size for the timing (default 1)")
    p.add_argument("--repeats", type=int, default=3, help="timed forward passes (default 3)")
    p.add_argument("--no-time", action="store_true", help="skip the forward pass (no timing)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_summary)


def model_summary(
    config,
    precision: str = DEFAULT_PRECISION,
    device: str = "cpu",
    batch: int = 1,
    repeats: int = 3,
    measure: bool = True,
) -> dict[str, Any]:
    """The facts ``dvao model summary`` reports, as a JSON-ready dict (``precision``: the
    concrete one, ``auto`` resolved for ``device``)."""
    import torch

    from dvao.nn import build_model, count_parameters
    from dvao.nn.inference import prepare_inputs, prepare_model
    from dvao.nn.measure import parameter_bytes, peak_memory_mib, synthetic_inputs, time_call
    from dvao.nn.precision import autocast, resolve_precision

    precision = resolve_precision(precision, device)

    torch.manual_seed(0)
    model = build_model(config)
    out: dict[str, Any] = {
        "config": config.to_dict(),
        "parameters": count_parameters(model),
        "parameter_mib_float32": parameter_bytes(model, 4) / 2**20,
        "parameter_mib_float16": parameter_bytes(model, 2) / 2**20,
        "level_filters": config.level_filters(),
        "inputs": list(model.inputs),
        "decode_inputs": list(model.decode_inputs),
        "precision": precision,
        "device": device,
        "batch": batch,
        "forward_ms": None,
        "activation_peak_mib": None,
    }
    if not measure:
        return out
    model = prepare_model(model, device, precision)
    inputs = prepare_inputs(synthetic_inputs(model, batch, device=device), device, precision)

    def forward():
        with torch.inference_mode(), autocast(device, precision):
            return model(**inputs)

    timing = time_call(forward, device, warmup=1, repeats=repeats)
    out["forward_ms"] = timing["median_ms"]
    out["forward_min_ms"], out["forward_max_ms"] = timing["min_ms"], timing["max_ms"]
    out["repeats"] = repeats
    out["activation_peak_mib"] = peak_memory_mib(forward, device)
    out["activation_peak_method"] = (
        "peak tensor allocation growth (torch.cuda)"
        if device.startswith("cuda")
        else "growth of the process's peak resident set during one forward pass (VmHWM)"
    )
    out["threads"] = torch.get_num_threads()
    return out


def run_summary(args: argparse.Namespace) -> int:
    from dvao.cli._common import print_json
    from dvao.infer import resolve_device
    from dvao.nn import ModelConfig
    from dvao.nn.precision import resolve_precision

    resolve_device(args.device)
    resolve_precision(args.precision, args.device)  # refuses fp16 on the CPU before any work
    if args.batch < 1 or args.batch > 64:
        raise DvaoError(f"--batch must be between 1 and 64, got {args.batch}")
    if args.repeats < 1 or args.repeats > 1000:
        raise DvaoError(f"--repeats must be between 1 and 1000, got {args.repeats}")
    config = ModelConfig(
        injection=args.injection,
        filters=args.filters,
        size=args.size,
        max_filters=args.max_filters,
        downsample=args.downsample,
        block_order=args.block_order,
    )
    if args.size > 256 and not args.no_time:
        raise DvaoError(
            f"a forward pass at {args.size}³ is too large to time here; "
            "add --no-time for the counts only"
        )
    info = model_summary(
        config, args.precision, args.device, args.batch, args.repeats, measure=not args.no_time
    )
    if args.json:
        print_json(info)
        return 0
    print(f"{config.describe()} ({config.downsample}, {config.block_order} block order)")
    print(f"  filters per level : {' '.join(map(str, info['level_filters']))}")
    rerun = "the whole network" if config.injection == "preclassified" else "injection + decoder"
    print(f"  inputs            : {', '.join(info['inputs'])} (a TF change re-runs {rerun})")
    print(f"  parameters        : {info['parameters']:,}")
    print(
        f"  parameter memory  : {info['parameter_mib_float32']:.1f} MiB float32, "
        f"{info['parameter_mib_float16']:.1f} MiB float16"
    )
    if info["forward_ms"] is not None:
        peak = info["activation_peak_mib"]
        print(
            f"  forward ({info['precision']}, batch {args.batch}, {args.device}, "
            f"{info['threads']} threads): median {info['forward_ms']:.0f} ms "
            f"(min {info['forward_min_ms']:.0f}, max {info['forward_max_ms']:.0f}, "
            f"{args.repeats} runs after 1 warm-up)"
        )
        print(
            "  forward extra memory: "
            + ("n/a" if peak is None else f"{peak:.0f} MiB")
            + f" ({info['activation_peak_method']})"
        )
    return 0


from dvao.cli.model_export import register_export  # noqa: E402  (``model export``, ONNX)
from dvao.cli.model_info import register_info  # noqa: E402  (``model info``, dataset/training side)

ACTIONS = (_register_summary, register_info, register_export)
