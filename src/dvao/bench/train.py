"""Benchmark: seconds per training step (forward + loss + backward + RAdam/Lookahead step).

Method: a synthetic 64³ item (fixed seed; the time of a step does not depend on the values), the
model built with a fixed seed; 3 warm-up steps, then ``repeats`` timed steps; median, min and max.
Each configuration (threads × precision × model size) in the same process, one after another, so ratios
within one run are comparable. Machine facts recorded in the JSON.

    python -m dvao.bench.train --json OUT.json [--size 64] [--filters 16] [--max-filters 64 128 ...]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from dvao.bench._method import machine_info
from dvao.nn.precision import PRECISIONS


def time_steps(
    size: int,
    filters: int,
    max_filters: int,
    threads: int,
    precision: str,
    repeats: int,
    loss: str = "dssim2d+mse",
) -> dict:
    import torch

    from dvao.metrics import loss_by_name
    from dvao.nn import ModelConfig, build_model, count_parameters
    from dvao.nn.precision import autocast, resolve_precision
    from dvao.train.optim import ranger

    precision = resolve_precision(precision, "cpu")

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = build_model(ModelConfig(filters=filters, max_filters=max_filters, size=size))
    opt = ranger(model.parameters())
    loss_fn = loss_by_name(loss)
    g = torch.Generator().manual_seed(0)
    opacity = torch.rand(1, 1, size, size, size, generator=g)
    target = torch.rand(1, 1, size, size, size, generator=g)
    times = []
    for i in range(3 + repeats):
        t0 = time.perf_counter()
        opt.zero_grad(set_to_none=True)
        with autocast("cpu", precision):
            pred = model(opacity=opacity)
        loss_fn(pred.float(), target).backward()
        opt.step()
        if i >= 3:
            times.append(time.perf_counter() - t0)
    return {
        "size": size,
        "filters": filters,
        "max_filters": max_filters,
        "threads": threads,
        "precision": precision,
        "parameters": count_parameters(model),
        "fp16_mb": count_parameters(model) * 2 / 1e6,
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
        "repeats": repeats,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", required=True)
    p.add_argument("--size", type=int, default=64)
    p.add_argument("--filters", type=int, default=16)
    p.add_argument("--max-filters", type=int, nargs="+", default=[128])
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    p.add_argument("--precision", nargs="+", choices=PRECISIONS, default=["bf16", "float32"])
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)
    results = []
    for mf in args.max_filters:
        for threads in args.threads:
            for precision in args.precision:
                r = time_steps(args.size, args.filters, mf, threads, precision, args.repeats)
                print(json.dumps(r), flush=True)
                results.append(r)
    doc = {
        "benchmark": "train-step",
        "machine": machine_info(),
        "command": "python -m dvao.bench.train "
        + " ".join(argv if argv is not None else __import__("sys").argv[1:]),
        "results": results,
    }
    with open(args.json, "w", encoding="utf-8") as f:
        json.dump(doc, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
