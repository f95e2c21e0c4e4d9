"""Benchmark: the AO denoiser's network under PyTorch and under onnxruntime (its exported
``model.onnx``), on the CPU, float32.

Method (:mod:`dvao.bench._method`): one process; per grid (default 128³ and 256³) the same
random inputs (fixed seed; a forward pass's time does not depend on the values) for both
runtimes; the network alone (``Denoiser.network`` on one box, PyTorch in ``inference_mode``,
onnxruntime's CPU provider with as many intra-op threads as PyTorch has), one warm-up then
``repeats`` timed runs, median, min and max; the two runtimes alternate per grid so that a
change of machine load hits both. The results' largest difference is recorded too. The
machine (CPU, cores, versions) and the 1-minute load average go into the JSON.

    dvao bench runtime [--grids 128 256] [--repeats 5] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import os
from typing import Any

import numpy as np


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--grids", type=int, nargs="+", default=[128, 256], metavar="N")
    p.add_argument("--repeats", type=int, default=5, help="timed runs per case (default 5)")
    p.add_argument("--model", default="default", help="denoiser model (default: the shipped one)")
    p.add_argument("--json", default=None, metavar="OUT", help="write the results as JSON")


def run(args: argparse.Namespace) -> int:
    import torch

    from dvao.bench._method import machine_info, measure, write_json
    from dvao.errors import DvaoError
    from dvao.infer import Denoiser

    if args.repeats < 1 or any(n < 8 for n in args.grids):
        raise DvaoError("--repeats must be ≥ 1 and every grid ≥ 8")
    nets = {name: Denoiser(args.model, runtime=name) for name in ("torch", "onnxruntime")}
    rows: list[dict[str, Any]] = []
    rng = np.random.default_rng(0)
    for n in args.grids:
        opacity = rng.random((n, n, n), np.float32) ** 3
        hint = rng.random((n, n, n), np.float32)
        outputs = {}
        for name, net in nets.items():
            outputs[name] = net.network(opacity, hint)
            t = measure(lambda net=net, o=opacity, h=hint: net.network(o, h), repeats=args.repeats)
            row = {"grid": n, "runtime": name, **t.to_dict(), "load_1min": os.getloadavg()[0]}
            rows.append(row)
            print(
                f"{n}³ {name:12s} median {t.median:.3f} s (min {t.min:.3f}, max {t.max:.3f})",
                flush=True,
            )
        diff = float(np.abs(outputs["torch"] - outputs["onnxruntime"]).max())
        torch_row, ort_row = rows[-2], rows[-1]
        ratio = torch_row["median"] / ort_row["median"]
        ort_row.update(max_abs_diff=diff, speedup_over_torch=ratio)
        print(
            f"{n}³ onnxruntime takes {1 / ratio:.2f}× PyTorch's time, max |diff| {diff:.1e}",
            flush=True,
        )
    if args.json:
        write_json(
            args.json,
            {
                "machine": machine_info(),
                "threads": torch.get_num_threads(),
                "model": str(nets["torch"].path),
                "repeats": args.repeats,
                "rows": rows,
            },
        )
    return 0
