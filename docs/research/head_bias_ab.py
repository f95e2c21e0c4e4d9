"""Does starting the head's bias at the data's mean AO let the paper's network learn the level
earlier? One arm of an A/B at the 1000-step Table 1 cell's settings.

Trains the Preclassified cell of ``dvao reproduce table1`` (32³, F = 8, cap 512, DSSIM-2D + MSE,
1000 steps, validation every 100 on 16 items, no early stopping, float32, one thread) with
``head_bias`` = ARM ("default": PyTorch's initialisation, the paper's; "mean": the logit of the
training split's mean AO, ``dvao train --head-bias mean``), then scores its best weights on the
work folder's test items (the pinned validation set's 20 items) and measures the level slope
(``scripts/reproduction_brightness.py``'s measure). Resumes a stopped run. The two arms ran in
parallel, one core each:

    for arm in default mean; do .venv/bin/python docs/research/head_bias_ab.py runs/reproduce-32 \\
        runs/head-bias/$arm $arm --json docs/benchmarks/head-bias-$arm.json & done; wait
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch


def level_slope(model_dir: Path, test_dir: Path) -> dict:
    from dvao.data.item import item_files, read_item
    from dvao.metrics import level_fit
    from dvao.models.folder import load_model

    model, _, _ = load_model(model_dir)
    truth, pred = [], []
    for f in item_files(test_dir):
        it = read_item(f)
        with torch.no_grad():
            p = model(opacity=torch.from_numpy(it.opacity)[None, None]).float()[0, 0]
        truth.append(float(it.ao.astype(np.float64).mean()))
        pred.append(float(p.double().mean()))
    return level_fit(truth, pred)


def main(argv: list[str] | None = None) -> int:
    from dvao.nn import ModelConfig
    from dvao.train.checkpoint import has_checkpoint
    from dvao.train.config import TrainConfig
    from dvao.train.paper import train
    from dvao.train.reproduce.cells import score_model

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("work", type=Path, help="a reproduction work folder with dataset/train, test")
    p.add_argument("out", type=Path, help="the run folder")
    p.add_argument("arm", choices=("default", "mean"))
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    data, test = args.work / "dataset" / "train", args.work / "dataset" / "test"
    model_config = ModelConfig(injection="preclassified", filters=8, max_filters=512, size=32)
    config = TrainConfig(
        data=str(data),
        loss="dssim2d+mse",
        steps=args.steps,
        epochs=10**6,
        val_every=100,
        val_items=16,
        early_stop_patience=10**9,
        precision="float32",
        seed=args.seed,
        checkpoint_every=100,
        threads=1,
        head_bias=args.arm,
    )
    summary = train(model_config, config, args.out, resume=has_checkpoint(args.out), progress=False)
    log = [json.loads(line) for line in (args.out / "log.jsonl").read_text().splitlines()]
    result = {
        "arm": args.arm,
        "seed": args.seed,
        "steps": summary["steps"],
        "seconds": summary["seconds"],
        "best_validation": summary["best"],
        "validation_curve": [
            {"step": e["step"], **{k: e["val"][k] for k in ("loss", "ssim2d", "mse")}}
            for e in log
            if "val" in e
        ],
        "test": score_model(args.out / "best", test, precision="float32")["mean"],
        "level": level_slope(args.out / "best", test),
    }
    print(json.dumps({k: result[k] for k in ("arm", "steps", "test", "level")}, indent=1))
    if args.json:
        from dvao.atomic import atomic_write_text

        atomic_write_text(args.json, json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
