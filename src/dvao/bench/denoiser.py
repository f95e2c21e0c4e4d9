"""Time AO-denoiser layouts: the network alone on a ``grid³`` input, bf16, channels-last.

    python -m dvao.bench.denoiser [--grid 128] [--repeats 5] [--json OUT]

One warm-up call, then ``repeats`` timed calls of each layout (:mod:`dvao.bench._method`),
interleaved by round so that drift of the machine's speed hits every layout alike.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from dvao.nn.denoiser import AODenoiser, DenoiserConfig
from dvao.nn.precision import autocast

LAYOUTS = {
    "unet-unshuffle2-16/32/64": DenoiserConfig(arch="unet", unshuffle=2, filters=(16, 32, 64)),
    "unet-unshuffle2-32/48/64": DenoiserConfig(arch="unet", unshuffle=2, filters=(32, 48, 64)),
    "unet-fullres-8/16/32": DenoiserConfig(arch="unet", unshuffle=1, filters=(8, 16, 32)),
    "unet-fullres-8/16/32-groupnorm": DenoiserConfig(
        arch="unet", unshuffle=1, filters=(8, 16, 32), norm=True
    ),
    "fast-8/16/32": DenoiserConfig(filters=(8, 16, 32)),
    "fast-8/16/32/64 (shipped)": DenoiserConfig(),
}


def main(argv: list[str] | None = None) -> int:
    from dvao.bench._method import machine_info, write_json
    from dvao.nn.inference import keep_freed_memory

    p = argparse.ArgumentParser(prog="python -m dvao.bench.denoiser", description=__doc__)
    p.add_argument("--grid", type=int, default=128)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--json", default=None)
    p.add_argument(
        "--profile",
        metavar="LAYOUT",
        default=None,
        help="also profile one warm call of LAYOUT (torch.profiler): time per operator",
    )
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    keep_freed_memory()
    cl = torch.channels_last_3d
    x = torch.rand(1, 1, a.grid, a.grid, a.grid).to(memory_format=cl)
    models = {k: AODenoiser(c).eval().to(memory_format=cl) for k, c in LAYOUTS.items()}
    times: dict[str, list[float]] = {k: [] for k in models}
    with torch.inference_mode(), autocast("cpu", "bf16"):
        for m in models.values():
            m(x, x)
        for _ in range(a.repeats):
            for k, m in models.items():
                t0 = time.perf_counter()
                m(x, x)
                times[k].append(time.perf_counter() - t0)
    if a.profile:
        profile(models[a.profile], x)
    rows = {
        k: {
            "median": statistics.median(t),
            "min": min(t),
            "max": max(t),
            "parameters": sum(q.numel() for q in models[k].parameters()),
        }
        for k, t in times.items()
    }
    print(f"| layout ({a.grid}³, bf16, {a.threads} threads) | median s | min | max | parameters |")
    print("|---|---|---|---|---|")
    for k, r in rows.items():
        print(
            f"| {k} | {r['median']:.3f} | {r['min']:.3f} | {r['max']:.3f} | {r['parameters']:,} |"
        )
    if a.json:
        write_json(a.json, {"benchmark": "denoiser", "grid": a.grid, "machine": machine_info(),
                            "layouts": rows})  # fmt: skip
    return 0


def profile(model: AODenoiser, x: torch.Tensor) -> None:
    """Print the self-CPU time per operator of one warm call and the convolutions' share."""
    with torch.inference_mode(), autocast("cpu", "bf16"):
        model(x, x)
        with torch.profiler.profile() as prof:
            model(x, x)
    events = prof.key_averages()
    total = sum(e.self_cpu_time_total for e in events)
    conv = sum(e.self_cpu_time_total for e in events if "convolution" in e.key)
    print(events.table(sort_by="self_cpu_time_total", row_limit=8))
    print(f"convolutions: {100 * conv / total:.0f} % of the self CPU time ({total / 1e3:.0f} ms)")


if __name__ == "__main__":
    raise SystemExit(main())
