"""Time AO-denoiser layouts: the network alone on a ``grid³`` input, in a precision and memory
format.

    python -m dvao.bench.denoiser [--grid 128] [--repeats 5] [--precision bf16|float32]
        [--memory-format channels-last|plain|both] [--only LAYOUT ...] [--json OUT]

Layouts of the shipped model's filters start from its weights (what they fit), the others from
a fresh initialisation. One warm-up call, then ``repeats`` timed calls of each layout and memory format
(:mod:`dvao.bench._method`), interleaved by round so that drift of the machine's speed hits
every row alike.
"""

from __future__ import annotations

import argparse
import copy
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
    "fast-8/16/32/64, light top": DenoiserConfig(light_top=True),
    "fast-unshuffle2-16/32/64": DenoiserConfig(unshuffle=2, filters=(16, 32, 64)),
    "fast-unshuffle2-16/32/64, light top": DenoiserConfig(
        unshuffle=2, filters=(16, 32, 64), light_top=True
    ),
    "fast-unshuffle2-8/16/32/64": DenoiserConfig(unshuffle=2),
    "fast-unshuffle4-32/64/64": DenoiserConfig(unshuffle=4, filters=(32, 64, 64)),
}
FORMATS = {"channels-last": torch.channels_last_3d, "plain": torch.contiguous_format}


def main(argv: list[str] | None = None) -> int:
    from dvao.bench._method import machine_info, write_json
    from dvao.nn.inference import keep_freed_memory

    p = argparse.ArgumentParser(prog="python -m dvao.bench.denoiser", description=__doc__)
    p.add_argument("--grid", type=int, default=128)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--precision", choices=("bf16", "float32"), default="bf16")
    p.add_argument("--memory-format", choices=(*FORMATS, "both"), default="channels-last")
    p.add_argument("--only", nargs="+", metavar="LAYOUT", choices=list(LAYOUTS), default=None)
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
    formats = list(FORMATS) if a.memory_format == "both" else [a.memory_format]
    layouts = {k: LAYOUTS[k] for k in (a.only or LAYOUTS)}
    from dvao.models import default_model_dir, load_denoiser

    shipped, _ = load_denoiser(default_model_dir())
    torch.manual_seed(0)
    models, inputs = {}, {}
    for name, config in layouts.items():
        net = AODenoiser(config).eval()
        same = (config.arch, config.filters, config.unshuffle)
        if same == (shipped.config.arch, shipped.config.filters, shipped.config.unshuffle):
            # the shipped weights where they fit (a network's speed depends on its weights'
            # values: GELU of the trained activations costs more than of a fresh network's)
            net.load_state_dict(shipped.state_dict(), strict=False)
        for fmt in formats:  # the same weights in each memory format
            models[f"{name}, {fmt}"] = copy.deepcopy(net).to(memory_format=FORMATS[fmt])
            inputs[f"{name}, {fmt}"] = torch.rand(1, 1, a.grid, a.grid, a.grid).to(
                memory_format=FORMATS[fmt]
            )
    times: dict[str, list[float]] = {k: [] for k in models}
    with torch.inference_mode(), autocast("cpu", a.precision):
        for k, m in models.items():
            m(inputs[k], inputs[k])
        for _ in range(a.repeats):
            for k, m in models.items():
                x = inputs[k]
                t0 = time.perf_counter()
                m(x, x)
                times[k].append(time.perf_counter() - t0)
    if a.profile:
        profile(AODenoiser(LAYOUTS[a.profile]).eval().to(memory_format=FORMATS[formats[0]]),
                torch.rand(1, 1, a.grid, a.grid, a.grid).to(memory_format=FORMATS[formats[0]]),
                a.precision)  # fmt: skip
    rows = {
        k: {
            "median": statistics.median(t),
            "min": min(t),
            "max": max(t),
            "parameters": sum(q.numel() for q in models[k].parameters()),
        }
        for k, t in times.items()
    }
    print(f"| layout, memory format ({a.grid}³, {a.precision}, {a.threads} threads) "
          "| median s | min | max | parameters |")  # fmt: skip
    print("|---|---|---|---|---|")
    for k, r in rows.items():
        print(
            f"| {k} | {r['median']:.3f} | {r['min']:.3f} | {r['max']:.3f} | {r['parameters']:,} |"
        )
    if a.json:
        write_json(a.json, {"benchmark": "denoiser", "grid": a.grid, "precision": a.precision,
                            "threads": a.threads, "repeats": a.repeats,
                            "machine": machine_info(), "layouts": rows})  # fmt: skip
    return 0


def profile(model: AODenoiser, x: torch.Tensor, precision: str = "bf16") -> None:
    """Print the self-CPU time per operator of one warm call and the convolutions' share."""
    with torch.inference_mode(), autocast("cpu", precision):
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
