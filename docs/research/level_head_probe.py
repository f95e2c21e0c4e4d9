"""Would the paper's network follow the AO level if it were told the opacity's level, or the AO
reach? A probe on a trained model's own features.

The paper network's features are blind to the opacity's scale (``docs/research/level_invariance.py``),
and an item's AO reach spans a different number of its grid's voxels for every crop (the scale
ambiguity, ``docs/learned-ao.md`` §1). This keeps the whole trained network and refits only its
head, the 1×1×1 convolution before the sigmoid, on the training items of its own split: (a) the
head as trained, (b) the head refitted on the same features, (c) refitted with two more inputs
per volume, the mean opacity and its logarithm (the level the features lack), (d) refitted with
the reach instead: the logarithm of the reach in grid voxels (10 % of the original volume's
diagonal over the item's voxel size, geometric mean of the three axes) and of the crop's voxel
anisotropy (largest over smallest voxel size), (e) with both. On the held-out test items: the
slope and correlation of the predicted mean AO on the true one
(``scripts/reproduction_brightness.py``'s measure), the MSE, and the MSE of the items whose reach
is below and above the test items' median. (b) against (a) is what refitting alone gives; (c),
(d), (e) against (b) what the level, the reach, both give.

    python docs/research/level_head_probe.py runs/paper64 [--model paper] [--skip NAME] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

VOXELS = 4096  # sampled per training item for the fit
EXTRA_NAMES = ("mean opacity", "log mean opacity", "log reach voxels", "log anisotropy")
EXTRA = len(EXTRA_NAMES)
LEVEL, REACH = slice(0, 2), slice(2, 4)


def main(argv: list[str] | None = None) -> int:
    from dvao.data.item import item_files, read_item
    from dvao.metrics import level_fit
    from dvao.models import resolve_model
    from dvao.models.folder import load_model

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("work", type=Path, help="the work folder with dataset/train and dataset/test")
    p.add_argument("--model", default="paper")
    p.add_argument("--steps", type=int, default=400, help="optimiser steps of each fit")
    p.add_argument("--skip", action="append", default=[], help="leave out test items named so")
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    torch.manual_seed(0)
    model, config, meta = load_model(resolve_model(args.model))
    # an exported model records its split under "dataset", a run's best weights under "run"
    split = meta.get("dataset", {}).get("split") or meta.get("run", {}).get("split", {})

    train_names = set(split.get("train", []))
    if not train_names:
        raise SystemExit("the model records no training split")
    captured = {}
    model.head.register_forward_pre_hook(lambda _m, inp: captured.__setitem__("x", inp[0]))

    def reach(item) -> tuple[float, float]:
        """Reach in grid voxels (geometric mean over the axes) and voxel anisotropy."""
        spacing = np.asarray(item.meta["gt"]["spacing"], dtype=np.float64)
        voxels = 0.1 * item.meta["gt"]["diagonal_mm"] / spacing
        return float(np.exp(np.log(voxels).mean())), float(spacing.max() / spacing.min())

    def features(item) -> tuple[torch.Tensor, torch.Tensor]:
        """The head's input [voxels, F] and the volume's extra inputs: level (2), reach (2)."""
        with torch.inference_mode():
            model(opacity=torch.from_numpy(item.opacity)[None, None])
        x = captured["x"][0].reshape(captured["x"].shape[1], -1).T.float()  # [voxels, F]
        m = float(item.opacity.mean())
        r, aniso = reach(item)
        extra = torch.tensor([m, float(np.log(m + 1e-3)), float(np.log(r)), float(np.log(aniso))])
        return x, extra

    def load(folder: Path, keep) -> list:
        return [read_item(f) for f in item_files(folder) if keep(f.stem)]

    train = load(args.work / "dataset" / "train", lambda n: n in train_names)
    test = load(args.work / "dataset" / "test", lambda n: not any(k in n for k in args.skip))
    rng = np.random.default_rng(0)
    xs, ls, ys = [], [], []
    for it in train:
        x, level = features(it)
        pick = torch.from_numpy(rng.choice(x.shape[0], VOXELS, replace=False))
        xs.append(x[pick])
        ls.append(level.expand(VOXELS, EXTRA))
        ys.append(torch.from_numpy(it.ao.reshape(-1)[pick.numpy()]).float())
    X, L, Y = torch.cat(xs), torch.cat(ls), torch.cat(ys)
    w0 = model.head.weight.detach().reshape(-1).clone()
    b0 = model.head.bias.detach().clone()

    def fit(use: slice | None):
        """Refit the head, with the extra inputs ``use`` (a slice of level, reach) or none."""
        w = torch.nn.Parameter(w0.clone())
        b = torch.nn.Parameter(b0.clone())
        u = torch.nn.Parameter(torch.zeros(EXTRA))
        mask = torch.zeros(EXTRA)
        if use is not None:
            mask[use] = 1
        opt = torch.optim.Adam([w, b, u], lr=0.02)
        for _ in range(args.steps):
            opt.zero_grad()
            logit = X @ w + b + L @ (u * mask)
            loss = torch.mean((torch.sigmoid(logit) - Y) ** 2)
            loss.backward()
            opt.step()
        return w.detach(), b.detach(), (u * mask).detach()

    heads = {
        "as trained": (w0, b0, torch.zeros(EXTRA)),
        "refitted": fit(None),
        "refitted with the level": fit(LEVEL),
        "refitted with the reach": fit(REACH),
        "refitted with both": fit(slice(0, EXTRA)),
    }
    out = {"model": args.model, "train_items": len(train), "test_items": len(test), "heads": {}}
    test_features = [features(it) for it in test]
    reaches = np.array([reach(it)[0] for it in test])
    small = reaches < np.median(reaches)
    out["test_reach_voxels"] = [float(v) for v in np.percentile(reaches, [0, 50, 100])]
    for name, (w, b, u) in heads.items():
        truth, pred, mse = [], [], []
        for it, (x, level) in zip(test, test_features):
            ao = torch.sigmoid(x @ w + b + level @ u).numpy().astype(np.float64)
            t = it.ao.reshape(-1).astype(np.float64)
            truth.append(t.mean())
            pred.append(ao.mean())
            mse.append(np.mean((ao - t) ** 2))
        mse = np.array(mse)
        fit = level_fit(truth, pred)
        r = {
            "slope": fit["slope"],
            "correlation": fit["correlation"],
            "mse": float(np.mean(mse)),
            "mse_small_reach": float(np.mean(mse[small])),
            "mse_large_reach": float(np.mean(mse[~small])),
            "truth_levels": fit["truth_levels"],
            "predicted_levels": fit["predicted_levels"],
            "extra_weights": dict(zip(EXTRA_NAMES, (float(v) for v in u))),
        }
        out["heads"][name] = r
        print(
            f"{name:>24s}: slope {r['slope']:.2f}, correlation {r['correlation']:.2f}, MSE "
            f"{r['mse']:.3e} (reach below / above the median: {r['mse_small_reach']:.3e} / "
            f"{r['mse_large_reach']:.3e}); levels {r['predicted_levels'][0]:.2f}–{r['predicted_levels'][1]:.2f}"
            f" against {r['truth_levels'][0]:.2f}–{r['truth_levels'][1]:.2f}",
            flush=True,
        )
    if args.json:
        from dvao.atomic import atomic_write_text

        atomic_write_text(args.json, json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
