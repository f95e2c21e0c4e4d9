"""Prediction benchmark: ``dvao predict`` time for volumes of 64³ and 128³.

Method (``dvao.bench._method``): the built-in sample resized to n³ on its own box, the demo TF;
one untimed warm-up, then ``--repeats`` timed calls of :meth:`dvao.infer.Predictor.predict`.
Two figures per case: ``network`` (the network alone, the ``seconds`` that ``dvao predict
--json`` reports) and ``total`` (classify, crop, resize, network, resize back, place: everything
but reading and writing files). Models: the shipped default model (its own grid, 64³) and,
for the paper's 128³ grid, an untrained network of the same architecture at 128³ (the time does
not depend on the weights). Precisions float32 and bf16.

    python -m dvao.bench.predict --json bench-predict.json
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time

from dvao.bench._method import machine_info, measure, write_json


def _cases(model: str):
    import torch

    from dvao.infer import resolve_model
    from dvao.models.folder import load_model, save_model_dir
    from dvao.nn import ModelConfig, build_model

    path = resolve_model(model)
    yield "shipped", path
    _, config, _ = load_model(path)
    if config.size != 128:
        tmp = tempfile.mkdtemp(prefix="dvao-bench-predict-")
        big = ModelConfig(**{**config.to_dict(), "size": 128})
        torch.manual_seed(0)
        save_model_dir(tmp, build_model(big), big)
        yield "untrained-128", tmp


def run(model: str, repeats: int, threads: int | None) -> dict:
    import torch

    from dvao.infer import Predictor
    from dvao.samples import SAMPLE_TF, SAMPLE_VOLUME
    from dvao.tf.formats import read_tf
    from dvao.volume import Volume, normalize, resize_trilinear
    from dvao.volume.io import load_volume

    if threads:
        torch.set_num_threads(threads)
    sample = load_volume(SAMPLE_VOLUME)
    tf = read_tf(SAMPLE_TF)
    volumes = {
        n: sample
        if n == sample.shape[0]
        else normalize(Volume(resize_trilinear(sample.data, (n, n, n)), spacing=(128 / n,) * 3))
        for n in (64, 128)
    }
    results = []
    for label, path in _cases(model):
        for precision in ("float32", "bf16"):
            predictor = Predictor(path, precision=precision)
            for n, volume in volumes.items():
                network: list[float] = []

                def once(volume=volume, predictor=predictor, network=network):
                    network.append(predictor.predict(volume, tf).seconds)

                total = measure(once, repeats=repeats, warmup=1)
                net = sorted(network[1:])
                results.append(
                    {
                        "model": label,
                        "grid": predictor.size,
                        "volume": n,
                        "precision": precision,
                        "total": total.to_dict(),
                        "network": {"median": net[len(net) // 2], "min": net[0], "max": net[-1]},
                    }
                )
                print(
                    f"{label:>14} grid {predictor.size}³ volume {n}³ {precision:>7}: "
                    f"network {results[-1]['network']['median'] * 1000:7.0f} ms, "
                    f"total {total.median * 1000:7.0f} ms",
                    flush=True,
                )
    return {
        "benchmark": "predict",
        "machine": machine_info(),
        "threads": torch.get_num_threads(),
        "repeats": repeats,
        "results": results,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--model", default="default")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--json", default=None, help="write the results here")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    out = run(args.model, args.repeats, args.threads)
    out["seconds"] = time.perf_counter() - t0
    out["command"] = "python -m dvao.bench.predict " + " ".join(
        sys.argv[1:] if argv is None else argv
    )
    if args.json:
        write_json(args.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
