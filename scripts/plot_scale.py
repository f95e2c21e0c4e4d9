"""Seconds and peak memory of the learned AO and Monte Carlo against the voxel count, from the
JSON files of ``dvao bench scale`` (``BENCHMARKS.md``, "Learned AO at scale"):

    .venv/bin/python scripts/plot_scale.py docs/benchmarks/scale-*.json -o docs/benchmarks/scale.png

One line per method and way of running (in memory, in one piece, ``.zarr`` to ``.zarr``, brick
size); both axes logarithmic; the 3 GB memory target of issue 20 as a dashed line.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dvao.atomic import atomic_path  # noqa: E402


def series(paths: list[str]) -> dict[str, list[tuple[int, float, float]]]:
    """``label → [(voxels, seconds, peak GiB), …]`` over the rows of every file."""
    out: dict[str, list[tuple[int, float, float]]] = defaultdict(list)
    for path in paths:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
        one_piece = "one-piece" in path
        for r in doc["rows"]:
            how = ".zarr → .zarr" if r.get("zarr") else ("one piece" if one_piece else "in memory")
            brick = f", bricks ≤ {r['brick']}³" if r.get("brick") and not one_piece else ""
            label = f"{r['method']} ({how}{brick})"
            out[label].append((r["voxels"], r["seconds_median"], r["peak_gib"]))
    return {k: sorted(v) for k, v in out.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("json", nargs="+")
    p.add_argument("-o", "--output", required=True, help="PNG to write")
    args = p.parse_args()
    data = series(args.json)
    fig, (ax_t, ax_m) = plt.subplots(1, 2, figsize=(11, 4.2))
    for label, rows in data.items():
        v = [r[0] for r in rows]
        ax_t.plot(v, [r[1] for r in rows], "o-", label=label)
        ax_m.plot(v, [r[2] for r in rows], "o-", label=label)
    for ax, what in ((ax_t, "seconds (median)"), (ax_m, "peak resident memory (GiB)")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("voxels")
        ax.set_ylabel(what)
        ax.grid(True, which="both", alpha=0.3)
    ax_m.axhline(3.0, color="grey", linestyle="--", linewidth=1)
    ax_m.text(2.2e6, 3.15, "3 GB target", color="grey", fontsize=8)
    ax_t.legend(fontsize=7, loc="upper left")
    fig.suptitle("dvao bench scale: bonsai CT resampled to 128³ … 512³ (two AVX2 cores, float32)")
    fig.tight_layout()
    with atomic_path(args.output) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
