"""Is the paper's network blind to the opacity's level? Scale every opacity of a TF by k and
compare the network's mean AO with the ground truth's.

Instance normalisation follows the first convolution of the paper's network: a convolution is
linear in its input and the normalisation divides out each channel's scale per volume, so the
network's output hardly changes when every opacity is multiplied by k (only the normalisation's
epsilon and the clipping at 1 break the invariance), while the true AO darkens with k. For the
built-in sample at the model's grid and a few TFs, per k: the network's mean AO, the ground
truth's (Monte Carlo, ``--rays``) and the AO denoiser's (which is told a Monte Carlo hint and so
sees the level).

    python docs/research/level_invariance.py [--model paper] [--rays 64] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

SCALES = (0.25, 0.5, 1.0, 2.0, 4.0)


def scaled(tf, k: float):
    from dvao.tf import TransferFunction

    op = tf.opacity_points.copy()
    op[:, 1] = np.clip(op[:, 1] * k, 0.0, 1.0)
    return TransferFunction(op, tf.color_points, name=f"{tf.name}x{k:g}")


def main(argv: list[str] | None = None) -> int:
    import dvao
    from dvao.infer import ambient_occlusion, resolve_model
    from dvao.models.folder import load_model
    from dvao.tf import classify, preset
    from dvao.tf.random import random_transfer_function
    from dvao.volume import Volume
    from dvao.volume.resample import resize_trilinear
    from dvao.volume.volume import normalize

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", default="paper")
    p.add_argument("--rays", type=int, default=64, help="ground-truth rays (default 64)")
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    net, config, _ = load_model(resolve_model(args.model))
    n = config.size
    sample = dvao.load_volume(dvao.samples.SAMPLE_VOLUME)
    volume = normalize(Volume(resize_trilinear(sample.data, (n, n, n))))
    # ct-bone leaves this min-max-normalised sample transparent (its HU range is not there): the
    # case of a TF whose true AO is 1 everywhere
    tfs = [dvao.read_tf("ct-bone", volume), preset("ramp")]
    tfs += [random_transfer_function(volume.data, seed) for seed in (0, 1, 2)]
    rows = []
    for tf in tfs:
        for k in SCALES:
            t = scaled(tf, k)
            opacity = classify(volume.data, t).astype(np.float32)
            with torch.inference_mode():
                pred = net(opacity=torch.from_numpy(opacity)[None, None]).numpy()[0, 0]
            truth = ambient_occlusion(volume, t, f"mc-{args.rays}").ao
            denoised = ambient_occlusion(volume, t, "dvao").ao
            row = {
                "tf": tf.name or "random",
                "k": k,
                "mean_opacity": float(opacity.mean()),
                "truth": float(truth.mean()),
                "network": float(pred.mean()),
                "denoiser": float(denoised.mean()),
            }
            rows.append(row)
            print(
                f"{row['tf']:>12s} ×{k:<4g} opacity {row['mean_opacity']:.4f}  truth "
                f"{row['truth']:.3f}  paper network {row['network']:.3f}  denoiser "
                f"{row['denoiser']:.3f}",
                flush=True,
            )
    for name in ("truth", "network", "denoiser"):
        spans = []
        for tf in {r["tf"] for r in rows}:
            levels = [r[name] for r in rows if r["tf"] == tf]
            spans.append(max(levels) - min(levels))
        print(f"{name}: mean AO moves by {np.mean(spans):.3f} on average over k = {SCALES}")
    if args.json:
        args.json.write_text(
            json.dumps({"model": args.model, "grid": n, "rays": args.rays, "rows": rows}, indent=2)
            + "\n"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
