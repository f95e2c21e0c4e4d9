"""Precision per CPU class: bf16 against float32 for the shipped learned models and for training,
under each oneDNN ISA cap.

Method. For each ``ONEDNN_MAX_CPU_ISA`` value (unset, ``AVX2``, ``AVX512_CORE``,
``AVX512_CORE_BF16``; ``--isa`` picks others) a fresh worker process (oneDNN reads the cap once)
measures, with ``--threads`` torch threads (default 1):

* **Inference** on the demo volume (``src/dvao/samples``: cement micro-CT, 128³, with its TF, the
  validation-split volume that ``dvao demo`` shows), in float32 and in bf16, each in the layout
  :mod:`dvao.infer` uses for it (plain in float32, channels-last in bf16):

  - ``dvao:denoiser`` (the default model): its Monte Carlo hint is computed once (not timed, the
    same for both precisions); timed is the network alone on the 128³ grid;
  - ``dvao:paper``: :meth:`dvao.infer.Predictor.predict` on the 128³ volume (crop to the TF's box,
    resize to the network's 64³ grid, back); timed is the network alone (``Prediction.seconds``).

  Each: one warm-up call, then ``--repeats`` (default 5) timed calls; median, min, max. The
  difference is ``|AO_bf16 − AO_float32|`` over the 128³ output (max and mean) and whether any
  output voxel is non-finite.
* **One training step** of the TINY config of ``tests/train/test_train_loop.py`` (filters 4,
  cap 8, 16³; :func:`dvao.bench.train.time_steps`: forward, DSSIM-2D + MSE loss, backward,
  RAdam + Lookahead step) in each precision: 3 warm-up steps, then ``--train-repeats`` (default
  20) timed steps; median, min, max.
* **Determinism**: two identical 8-step :func:`dvao.train.train` runs of the TINY config on the
  test suite's synthetic dataset (``tests/train/conftest.py``) per precision: the largest
  ``|Δw|`` between the two runs' final weights, and whether any weight or logged loss is
  non-finite.

Recorded per worker: ``lscpu``'s model name, the CPU's AVX-512/AMX flags,
``torch.backends.cpu.get_cpu_capability()``, ``ONEDNN_MAX_CPU_ISA``, whether torch sends bf16
convolutions to oneDNN at all (``torch.ops.mkldnn._is_mkldnn_bf16_supported()``), what ``auto``
picks, the load averages before and after. Timings are wall clock: on a shared machine compare them
as ratios within one run.

    .venv/bin/python scripts/precision_check.py --json docs/benchmarks/precision.json
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CAPS = ("unset", "AVX2", "AVX512_CORE", "AVX512_CORE_BF16")
PRECISIONS = ("float32", "bf16")


def lscpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return ""
    for line in out.splitlines():
        if line.startswith("Model name:"):
            return line.split(":", 1)[1].strip()
    return ""


def machine() -> dict:
    import torch

    from dvao.nn.precision import cpu_facts

    return {
        "lscpu_model_name": lscpu_model(),
        **cpu_facts(),
        "torch_sends_bf16_to_onednn": bool(torch.ops.mkldnn._is_mkldnn_bf16_supported()),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "cores": os.cpu_count(),
    }


def timed(fn, repeats: int, warmup: int = 1) -> tuple[dict, object]:
    out = None
    for _ in range(warmup):
        out = fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return {
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
        "repeats": repeats,
        "warmup": warmup,
    }, out


def diff(a, b) -> dict:
    import numpy as np

    d = np.abs(a.astype(np.float64) - b.astype(np.float64))
    finite = bool(np.isfinite(a).all() and np.isfinite(b).all())
    return {
        "max_abs": float(np.nanmax(d)),
        "mean_abs": float(np.nanmean(d)),
        "finite": finite,
    }


def denoiser_rows(volume, tf, repeats: int) -> dict:
    import numpy as np
    import torch

    from dvao.ao import GROUND_TRUTH, monte_carlo_ao
    from dvao.infer import Denoiser
    from dvao.nn.inference import use_channels_last
    from dvao.nn.precision import autocast
    from dvao.tf import TEXELS, lookup

    lut = tf.lookup_table(TEXELS)
    first = Denoiser("denoiser", precision="float32")
    settings = GROUND_TRUTH.replace(rays=first.hint_rays, step=first.hint_step)
    hint = monte_carlo_ao(volume.data, lut, volume.spacing, settings)
    opacity = lookup(lut, volume.data)
    out, rows = {}, {}
    for precision in PRECISIONS:
        net = Denoiser("denoiser", precision=precision)
        fmt = torch.channels_last_3d if use_channels_last(precision) else torch.contiguous_format
        x = [torch.from_numpy(a)[None, None].to(memory_format=fmt) for a in (opacity, hint)]

        def forward(net=net, x=x, precision=precision):
            with torch.inference_mode(), autocast("cpu", precision):
                return net.model(*x)[0, 0].float().numpy()

        rows[precision], ao = timed(forward, repeats)
        out[precision] = np.ascontiguousarray(ao, dtype=np.float32)
    return {
        "model": str(first.path.name),
        "grid": list(volume.shape),
        "hint": f"mc-{first.hint_rays}@{first.hint_step:g}",
        "forward": rows,
        "bf16_vs_float32": diff(out["bf16"], out["float32"]),
    }


def paper_rows(volume, tf, repeats: int) -> dict:
    from dvao.infer import Predictor

    out, rows = {}, {}
    size = None
    for precision in PRECISIONS:
        p = Predictor("paper", precision=precision)
        size = p.size
        seconds = []

        def predict(p=p, seconds=seconds):
            r = p.predict(volume, tf)
            seconds.append(r.seconds)
            return r.ao

        _, out[precision] = timed(predict, repeats)
        net = seconds[1:]  # the warm-up call's network time is not a repeat
        rows[precision] = {
            "median_s": statistics.median(net),
            "min_s": min(net),
            "max_s": max(net),
            "repeats": repeats,
            "warmup": 1,
        }
    return {
        "model": "paper",
        "grid": list(volume.shape),
        "network_grid": [size] * 3,
        "forward": rows,
        "bf16_vs_float32": diff(out["bf16"], out["float32"]),
    }


def training_rows(repeats: int, threads: int) -> dict:
    from dvao.bench.train import time_steps

    return {p: time_steps(16, 4, 8, threads, p, repeats, loss="dssim2d+mse") for p in PRECISIONS}


def determinism_rows(threads: int) -> dict:
    import torch
    from safetensors.torch import load_file

    from dvao.nn import ModelConfig
    from dvao.train.config import TrainConfig
    from dvao.train.paper import train

    spec = importlib.util.spec_from_file_location(
        "train_conftest", REPO / "tests/train/conftest.py"
    )
    conftest = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(conftest)
    tiny = ModelConfig(filters=4, max_filters=8, size=16)
    out = {}
    with tempfile.TemporaryDirectory(prefix="dvao-precision-") as tmp:
        tmp = Path(tmp)
        conftest.make_synthetic_dataset(tmp / "data")
        for precision in PRECISIONS:
            weights, finite = [], True
            for k in range(2):
                run = tmp / f"{precision}-{k}"
                config = TrainConfig(
                    data=str(tmp / "data"),
                    steps=8,
                    val_every=4,
                    checkpoint_every=4,
                    threads=threads,
                    val_items=2,
                    precision=precision,
                )
                try:
                    train(tiny, config, run, progress=False)
                except Exception as exc:  # a non-finite loss stops the run: that is a result
                    out.setdefault(precision, {})["error"] = str(exc).splitlines()[0]
                    finite = False
                    break
                last = json.loads((run / "last.json").read_text())
                w = load_file(str(run / last["checkpoint"] / "model.safetensors"))
                finite &= all(bool(torch.isfinite(t).all()) for t in w.values())
                logs = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
                finite &= all(e["loss"] == e["loss"] for e in logs if "loss" in e)
                weights.append(w)
            row = out.setdefault(precision, {})
            row["runs"] = len(weights)
            row["finite"] = finite
            if len(weights) == 2:
                a, b = weights
                row["max_abs_weight_diff"] = max(float((a[k] - b[k]).abs().max()) for k in a)
                row["bit_identical"] = all(torch.equal(a[k], b[k]) for k in a)
    return out


def worker(args) -> int:
    import torch

    torch.set_num_threads(args.threads)
    from dvao.samples import DEMO_TF, DEMO_VOLUME
    from dvao.tf.formats import read_tf
    from dvao.volume.io import load_volume

    load_before = os.getloadavg()
    t0 = time.perf_counter()
    doc = {"machine": machine(), "load_before": load_before}
    volume, tf = load_volume(DEMO_VOLUME), read_tf(DEMO_TF)
    doc["item"] = {"volume": DEMO_VOLUME.name, "tf": DEMO_TF.name, "shape": list(volume.shape)}
    if not args.skip_inference:
        doc["denoiser"] = denoiser_rows(volume, tf, args.repeats)
        print(json.dumps({"denoiser": doc["denoiser"]}), file=sys.stderr, flush=True)
        doc["paper"] = paper_rows(volume, tf, args.repeats)
        print(json.dumps({"paper": doc["paper"]}), file=sys.stderr, flush=True)
    doc["train_step"] = training_rows(args.train_repeats, args.threads)
    doc["determinism"] = determinism_rows(args.threads)
    doc["load_after"] = os.getloadavg()
    doc["wall_s"] = time.perf_counter() - t0
    print(json.dumps(doc))
    return 0


def table(doc: dict) -> str:
    lines = [
        "| ONEDNN_MAX_CPU_ISA | model | float32 s | bf16 s | bf16/float32 | max abs Δ | mean abs Δ "
        "| finite |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for cap, r in doc["runs"].items():
        for name in ("denoiser", "paper"):
            if name not in r:
                continue
            m = r[name]
            f, b = m["forward"]["float32"]["median_s"], m["forward"]["bf16"]["median_s"]
            d = m["bf16_vs_float32"]
            lines.append(
                f"| {cap} | {name} | {f:.3f} | {b:.3f} | {b / f:.1f} | {d['max_abs']:.4f} | "
                f"{d['mean_abs']:.5f} | {d['finite']} |"
            )
    lines += [
        "",
        "| ONEDNN_MAX_CPU_ISA | train step float32 ms | bf16 ms | bf16/float32 | "
        "float32 reruns identical | bf16 reruns identical (max abs Δw) | finite |",
        "|---|---|---|---|---|---|---|",
    ]
    for cap, r in doc["runs"].items():
        t, d = r["train_step"], r["determinism"]
        f, b = t["float32"]["median_s"] * 1e3, t["bf16"]["median_s"] * 1e3
        lines.append(
            f"| {cap} | {f:.1f} | {b:.1f} | {b / f:.1f} | {d['float32'].get('bit_identical')} | "
            f"{d['bf16'].get('bit_identical')} ({d['bf16'].get('max_abs_weight_diff', 'n/a')}) | "
            f"{d['float32']['finite'] and d['bf16']['finite']} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--json", metavar="OUT", help="write the results here")
    p.add_argument("--isa", nargs="+", default=list(CAPS), help="ONEDNN_MAX_CPU_ISA values")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--repeats", type=int, default=5, help="timed inference calls (default 5)")
    p.add_argument("--train-repeats", type=int, default=20, help="timed training steps")
    p.add_argument("--skip-inference", action="store_true", help="training rows only")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.repeats < 5 or args.train_repeats < 5:
        raise SystemExit("--repeats and --train-repeats take at least 5 (the median of ≥ 5)")
    if args.worker:
        return worker(args)
    t0 = time.perf_counter()
    doc = {
        "benchmark": "precision per CPU class",
        "command": "python scripts/precision_check.py " + " ".join(sys.argv[1:]),
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "method": __doc__.split("\n\n", 1)[1].split("\n\n    ")[0],
        "threads": args.threads,
        "runs": {},
    }
    for cap in args.isa:
        env = dict(os.environ)
        env.pop("ONEDNN_MAX_CPU_ISA", None)
        if cap != "unset":
            env["ONEDNN_MAX_CPU_ISA"] = cap
        cmd = [sys.executable, __file__, "--worker", "--threads", str(args.threads)]
        cmd += ["--repeats", str(args.repeats), "--train-repeats", str(args.train_repeats)]
        cmd += ["--skip-inference"] if args.skip_inference else []
        print(f"ONEDNN_MAX_CPU_ISA={cap} ...", file=sys.stderr, flush=True)
        r = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, text=True)
        if r.returncode:
            raise SystemExit(f"the worker for {cap} failed (exit {r.returncode})")
        doc["runs"][cap] = json.loads(r.stdout.strip().splitlines()[-1])
        if args.json:  # what is measured so far survives a later failure
            Path(args.json).write_text(json.dumps(doc, indent=1) + "\n")
    doc["wall_s"] = time.perf_counter() - t0
    if args.json:
        Path(args.json).write_text(json.dumps(doc, indent=1) + "\n")
    print(table(doc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
