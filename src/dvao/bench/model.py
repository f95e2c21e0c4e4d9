"""Benchmark: DVAO network inference time and memory on this machine, beside the paper's figures.

Method (the shared one of :mod:`dvao.bench._method`: warm-up, median/min/max, machine record,
JSON; the timing loop is written out here because its first timed pass also measures memory,
with the helpers of :mod:`dvao.nn.measure`):

* Networks built with ``torch.manual_seed(0)``, inputs random with a fixed seed (the time of a
  forward pass does not depend on the values), batch 1, ``torch.inference_mode``.
* float32: plain ``NCDHW`` layout; bf16: ``torch.autocast`` with the channels-last 3D layout
  (:mod:`dvao.nn.inference`, the faster layout for each precision, as the ``layout`` study shows).
* Per configuration: one warm-up forward pass, then ``repeats`` timed passes (64³) or
  ``repeats_large`` passes (128³, fewer to keep the run short); median, min and max wall clock
  (``time.perf_counter``). The first timed pass also measures the extra resident memory of a
  forward pass (:func:`dvao.nn.measure.peak_memory_mib`); the malloc-trim and counter reset it
  does happen before its clock starts.
* Sections: ``inference`` (every strategy × 64³/128³ × F = 8/16/24 × float32/bf16, cap 512 as in
  the paper), ``layout`` (the target configuration, Preclassified F = 16 at 128³, in each
  precision × layout, and bf16 under ``torch.compile`` when ``--compile`` is given),
  ``encoder_cache`` (full forward vs decode of a cached encoding for every strategy that allows
  it), ``size`` (parameters and float16 file size per ``max_filters`` cap).
* Everything in one process, one configuration after another; compare within a run as ratios.
  The machine (CPU model, cores, threads, torch and numba versions, oneDNN, AMX) is recorded,
  and the 1-minute load average beside every row: on a shared machine other processes slow
  multi-threaded passes a lot, so read medians with the min and the load next to them.

    python -m dvao.bench.model --json OUT.json [--quick] [--compile]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any

from dvao.paper import PAPER_GPU, PAPER_INFERENCE_MIB, PAPER_TABLE1_MS, PAPER_TABLE2

PAPER = {
    "gpu": PAPER_GPU,
    "inference_ms_by_filters": {str(f): ms for f, (_, _, ms) in PAPER_TABLE2.items()},
    "inference_ms_by_injection_f16": dict(PAPER_TABLE1_MS),
    "inference_mib": PAPER_INFERENCE_MIB,
}
"""The paper's timings and memory (Tables 1 and 2, :mod:`dvao.paper`) for comparison."""


def machine() -> dict[str, Any]:
    """The shared machine record (:func:`dvao.bench._method.machine_info`) plus whether torch
    has oneDNN."""
    import torch

    from dvao.bench._method import machine_info

    return {**machine_info(), "onednn": torch.backends.mkldnn.is_available()}


def _measure(fn, device: str, warmup: int, repeats: int) -> dict[str, Any]:
    from dvao.nn.measure import time_call

    return {**time_call(fn, device, warmup, repeats, peak=True), "load_average": os.getloadavg()[0]}


def _model(injection: str, size: int, filters: int, max_filters: int = 512):
    import torch

    from dvao.nn import ModelConfig, build_model

    torch.manual_seed(0)
    return build_model(
        ModelConfig(injection=injection, filters=filters, size=size, max_filters=max_filters)
    )


def bench_inference(
    injection: str,
    size: int,
    filters: int,
    dtype: str,
    repeats: int,
    device: str = "cpu",
    channels_last: bool | None = None,
    compiled: bool = False,
    model=None,
) -> dict[str, Any]:
    """Time one configuration (see the module's method)."""
    import torch

    from dvao.nn import count_parameters
    from dvao.nn.inference import prepare_inputs, prepare_model, use_channels_last
    from dvao.nn.measure import synthetic_inputs
    from dvao.nn.precision import autocast

    model = model if model is not None else _model(injection, size, filters)
    model = prepare_model(model, device, dtype)
    inputs = prepare_inputs(synthetic_inputs(model, device=device), device, dtype)
    if channels_last is None:
        channels_last = use_channels_last(dtype)
    fmt = torch.channels_last_3d if channels_last else torch.contiguous_format
    model = model.to(memory_format=fmt)
    inputs = {k: (v.contiguous(memory_format=fmt) if v.ndim == 5 else v) for k, v in inputs.items()}
    run = torch.compile(model) if compiled else model

    def forward():
        with torch.inference_mode(), autocast(device, dtype):
            return run(**inputs)

    t0 = time.perf_counter()
    first = forward()  # warm-up (and compilation)
    warm_s = time.perf_counter() - t0
    result = _measure(forward, device, warmup=0, repeats=repeats)
    result.update(
        injection=injection,
        size=size,
        filters=filters,
        dtype=dtype,
        parameters=count_parameters(model),
        first_call_s=warm_s,
        threads=__import__("torch").get_num_threads(),
        layout="channels_last_3d" if channels_last else "ncdhw",
        compiled=compiled,
        device=device,
    )
    del first
    return result


def bench_encoder_cache(
    injection: str, size: int, filters: int, dtype: str, repeats: int, device: str = "cpu"
) -> dict[str, Any]:
    """Full forward vs decode of a cached encoding (what a TF change costs)."""
    import torch

    from dvao.nn.inference import prepare_inputs, prepare_model
    from dvao.nn.measure import synthetic_inputs
    from dvao.nn.precision import autocast

    model = prepare_model(_model(injection, size, filters), device, dtype)
    inputs = prepare_inputs(synthetic_inputs(model, device=device), device, dtype)
    source = model.injection.encoder_input
    tf = {k: inputs[k] for k in model.decode_inputs}
    with torch.inference_mode(), autocast(device, dtype):
        encoding = model.encode(**{source: inputs[source]})

    def full():
        with torch.inference_mode(), autocast(device, dtype):
            return model(**inputs)

    def decode():
        with torch.inference_mode(), autocast(device, dtype):
            return model.decode(encoding, **tf)

    a = _measure(full, device, warmup=1, repeats=repeats)
    b = _measure(decode, device, warmup=1, repeats=repeats)
    return {
        "injection": injection,
        "size": size,
        "filters": filters,
        "dtype": dtype,
        "full_ms": a["median_ms"],
        "full_min_ms": a["min_ms"],
        "full_max_ms": a["max_ms"],
        "decode_ms": b["median_ms"],
        "decode_min_ms": b["min_ms"],
        "decode_max_ms": b["max_ms"],
        "decode_over_full": b["median_ms"] / a["median_ms"],
        "repeats": repeats,
        "load_average": b["load_average"],
    }


def model_sizes(size: int = 64, filters: int = 16, caps=(64, 128, 256, 512)) -> list[dict]:
    from dvao.nn import count_parameters
    from dvao.nn.measure import parameter_bytes

    rows = []
    for cap in caps:
        model = _model("preclassified", size, filters, cap)
        rows.append(
            {
                "size": size,
                "filters": filters,
                "max_filters": cap,
                "parameters": count_parameters(model),
                "fp16_mib": parameter_bytes(model, 2) / 2**20,
                "fp16_mb": parameter_bytes(model, 2) / 1e6,
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    from dvao.nn import INJECTIONS
    from dvao.nn.precision import PRECISIONS, resolve_precision

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", required=True, help="output JSON file")
    ap.add_argument("--sizes", type=int, nargs="+", default=[64, 128])
    ap.add_argument("--filters", type=int, nargs="+", default=[8, 16, 24])
    ap.add_argument("--dtypes", nargs="+", choices=PRECISIONS, default=["float32", "bf16"])
    ap.add_argument("--injections", nargs="+", default=list(INJECTIONS))
    ap.add_argument("--repeats", type=int, default=5, help="timed passes at sizes below 128")
    ap.add_argument("--repeats-large", type=int, default=2, help="timed passes at 128³ and above")
    ap.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch threads for every row (default: torch's, the core count)",
    )
    ap.add_argument("--compile", action="store_true", help="also time bf16 under torch.compile")
    ap.add_argument(
        "--skip", nargs="*", default=[], choices=["inference", "layout", "cache", "size"]
    )
    ap.add_argument("--quick", action="store_true", help="tiny run to check the script (16³, F=8)")
    ap.add_argument("--device", default="cpu", help="cpu (default) or cuda")
    args = ap.parse_args(argv)
    args.dtypes = list(dict.fromkeys(resolve_precision(d, args.device) for d in args.dtypes))
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    if args.quick:
        args.sizes, args.filters, args.repeats, args.repeats_large = [16], [8], 2, 1

    from dvao.bench._method import write_json

    t_start = time.perf_counter()
    out: dict[str, Any] = {
        "benchmark": "dvao.bench.model",
        "machine": machine(),
        "paper": PAPER,
        "command": "python -m dvao.bench.model " + " ".join(sys.argv[1:] if argv is None else argv),
        "inference": [],
        "layout": [],
        "encoder_cache": [],
        "size": [],
    }

    def save():
        out["total_s"] = time.perf_counter() - t_start
        write_json(args.json, out)

    def reps(size):
        return args.repeats_large if size >= 128 else args.repeats

    if "size" not in args.skip:
        out["size"] = model_sizes(min(64, max(args.sizes)))
        save()
    big, mid = max(args.sizes), 16 if 16 in args.filters else args.filters[0]
    if "layout" not in args.skip:
        for dtype in args.dtypes:
            for cl in (False, True):
                row = bench_inference(
                    "preclassified",
                    big,
                    mid,
                    dtype,
                    reps(big),
                    channels_last=cl,
                    device=args.device,
                )
                print("layout", row["dtype"], row["layout"], round(row["median_ms"]), flush=True)
                out["layout"].append(row)
                save()
        if "bf16" in args.dtypes:  # one thread: immune to a busy second core, half the peak
            import torch

            threads = torch.get_num_threads()
            torch.set_num_threads(1)
            row = bench_inference("preclassified", big, mid, "bf16", reps(big), device=args.device)
            row["threads"] = 1
            torch.set_num_threads(threads)
            print("layout bf16 1 thread", round(row["median_ms"]), flush=True)
            out["layout"].append(row)
            save()
        if args.compile:
            row = bench_inference(
                "preclassified", big, mid, "bf16", reps(big), compiled=True, device=args.device
            )
            print("layout compiled", round(row["median_ms"]), flush=True)
            out["layout"].append(row)
            save()
    if "inference" not in args.skip:
        for size in args.sizes:
            for injection in args.injections:
                for filters in args.filters:
                    model = _model(injection, size, filters)
                    for dtype in args.dtypes:
                        row = bench_inference(
                            injection,
                            size,
                            filters,
                            dtype,
                            reps(size),
                            model=model,
                            device=args.device,
                        )
                        print(
                            "inference",
                            injection,
                            size,
                            filters,
                            dtype,
                            round(row["median_ms"]),
                            row["peak_mib"],
                            flush=True,
                        )
                        out["inference"].append(row)
                        save()
                    del model
    if "cache" not in args.skip:
        for injection in args.injections:
            if injection == "preclassified":
                continue
            row = bench_encoder_cache(
                injection,
                big,
                mid,
                "bf16" if "bf16" in args.dtypes else args.dtypes[0],
                reps(big) + 1,
                device=args.device,
            )
            print("cache", injection, round(row["full_ms"]), round(row["decode_ms"]), flush=True)
            out["encoder_cache"].append(row)
            save()
    save()
    print(f"wrote {args.json} in {out['total_s']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
