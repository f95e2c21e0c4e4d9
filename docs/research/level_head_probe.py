"""Would the paper's network follow the AO level if it were told the opacity's level? A probe on
the shipped model's own features.

The paper network's features are blind to the opacity's scale (``docs/research/level_invariance.py``).
This keeps the whole trained network and refits only its head, the 1×1×1 convolution before the
sigmoid, on the training items of its own split: (a) the head as trained, (b) the head refitted
on the same features, (c) the head refitted with two more inputs per volume, the mean opacity and
its logarithm (the level the features lack). On the held-out test items: the slope and
correlation of the predicted mean AO on the true one (``scripts/reproduction_brightness.py``'s
measure) and the MSE. (b) against (a) is what refitting alone gives; (c) against (b) is what the
level gives.

    python docs/research/level_head_probe.py runs/paper64 [--model paper] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

VOXELS = 4096  # sampled per training item for the fit


def main(argv: list[str] | None = None) -> int:
    from dvao.data.item import item_files, read_item
    from dvao.models import resolve_model
    from dvao.models.folder import load_model

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("work", type=Path, help="the work folder with dataset/train and dataset/test")
    p.add_argument("--model", default="paper")
    p.add_argument("--steps", type=int, default=400, help="optimiser steps of each fit")
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    torch.manual_seed(0)
    model, config, meta = load_model(resolve_model(args.model))
    split = meta.get("dataset", {}).get("split", {})
    train_names = set(split.get("train", []))
    if not train_names:
        raise SystemExit("the model records no training split")
    captured = {}
    model.head.register_forward_pre_hook(lambda _m, inp: captured.__setitem__("x", inp[0]))

    def features(item) -> tuple[torch.Tensor, torch.Tensor]:
        with torch.inference_mode():
            model(opacity=torch.from_numpy(item.opacity)[None, None])
        x = captured["x"][0].reshape(captured["x"].shape[1], -1).T.float()  # [voxels, F]
        m = float(item.opacity.mean())
        level = torch.tensor([m, float(np.log(m + 1e-3))])
        return x, level

    def load(folder: Path, keep) -> list:
        return [read_item(f) for f in item_files(folder) if keep(f.stem)]

    train = load(args.work / "dataset" / "train", lambda n: n in train_names)
    test = load(args.work / "dataset" / "test", lambda n: "example_ct" not in n)
    rng = np.random.default_rng(0)
    xs, ls, ys = [], [], []
    for it in train:
        x, level = features(it)
        pick = torch.from_numpy(rng.choice(x.shape[0], VOXELS, replace=False))
        xs.append(x[pick])
        ls.append(level.expand(VOXELS, 2))
        ys.append(torch.from_numpy(it.ao.reshape(-1)[pick.numpy()]).float())
    X, L, Y = torch.cat(xs), torch.cat(ls), torch.cat(ys)
    w0 = model.head.weight.detach().reshape(-1).clone()
    b0 = model.head.bias.detach().clone()

    def fit(with_level: bool):
        w = torch.nn.Parameter(w0.clone())
        b = torch.nn.Parameter(b0.clone())
        u = torch.nn.Parameter(torch.zeros(2))
        params = [w, b] + ([u] if with_level else [])
        opt = torch.optim.Adam(params, lr=0.02)
        for _ in range(args.steps):
            opt.zero_grad()
            logit = X @ w + b + (L @ u if with_level else 0.0)
            loss = torch.mean((torch.sigmoid(logit) - Y) ** 2)
            loss.backward()
            opt.step()
        return w.detach(), b.detach(), u.detach() if with_level else torch.zeros(2)

    heads = {
        "as trained": (w0, b0, torch.zeros(2)),
        "refitted": fit(False),
        "refitted with the level": fit(True),
    }
    out = {"model": args.model, "train_items": len(train), "test_items": len(test), "heads": {}}
    test_features = [features(it) for it in test]
    for name, (w, b, u) in heads.items():
        truth, pred, mse = [], [], []
        for it, (x, level) in zip(test, test_features):
            ao = torch.sigmoid(x @ w + b + level @ u).numpy().astype(np.float64)
            t = it.ao.reshape(-1).astype(np.float64)
            truth.append(t.mean())
            pred.append(ao.mean())
            mse.append(np.mean((ao - t) ** 2))
        truth, pred = np.array(truth), np.array(pred)
        r = {
            "slope": float(np.polyfit(truth, pred, 1)[0]),
            "correlation": float(np.corrcoef(truth, pred)[0, 1]),
            "mse": float(np.mean(mse)),
            "truth_levels": [float(truth.min()), float(truth.max())],
            "predicted_levels": [float(pred.min()), float(pred.max())],
            "level_weights": [float(v) for v in u],
        }
        out["heads"][name] = r
        print(
            f"{name:>24s}: slope {r['slope']:.2f}, correlation {r['correlation']:.2f}, MSE "
            f"{r['mse']:.3e}; levels {r['predicted_levels'][0]:.2f}–{r['predicted_levels'][1]:.2f}"
            f" against {r['truth_levels'][0]:.2f}–{r['truth_levels'][1]:.2f}",
            flush=True,
        )
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
