"""A picture of a transfer function: opacity curve and colour bar over the volume histogram."""

from __future__ import annotations

import os

import numpy as np

from dvao.atomic import atomic_path
from dvao.errors import DvaoError
from dvao.tf.transfer_function import TransferFunction


def plot_tf(
    tf: TransferFunction,
    intensity: np.ndarray | None = None,
    path: str | os.PathLike | None = None,
    *,
    bins: int = 256,
    title: str | None = None,
) -> None:
    """Write a PNG of ``tf``: the log-scaled histogram of ``intensity`` (normalised, optional)
    in grey, the opacity curve on top, and a colour bar of the TF's colours (each shown at its
    opacity over white) below. Written atomically; matplotlib's Agg backend, no display needed.
    """
    if path is None:
        raise DvaoError("plot_tf needs an output path")
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    x = np.linspace(0.0, 1.0, 1024)
    fig, (ax, bar) = plt.subplots(
        2, 1, figsize=(7, 3.6), sharex=True, gridspec_kw={"height_ratios": [5, 1], "hspace": 0.05}
    )
    try:
        if intensity is not None:
            v = np.asarray(intensity).ravel()
            v = v[np.isfinite(v)]
            if v.size == 0:
                raise DvaoError("the volume has no finite intensities to plot")
            counts, edges = np.histogram(np.clip(v, 0, 1), bins=bins, range=(0.0, 1.0))
            hist = np.log1p(counts.astype(np.float64))
            hist = hist / hist.max() if hist.max() > 0 else hist
            ax.fill_between(edges[:-1], hist, step="post", color="0.8", label="log histogram")
        ax.plot(x, tf.opacity(x), color="black", lw=1.5, label="opacity")
        pts = tf.opacity_points
        ax.plot(pts[:, 0], pts[:, 1], "o", ms=3, color="tab:red")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("opacity")
        ax.legend(loc="upper right", fontsize=8, frameon=False)
        ax.set_title(title or tf.name or "transfer function", fontsize=10)
        rgb = tf.color(x) * tf.opacity(x)[:, None] + (1.0 - tf.opacity(x)[:, None])
        bar.imshow(rgb[None], aspect="auto", extent=(0, 1, 0, 1))
        bar.set_yticks([])
        label = "normalised intensity"
        if tf.data_range is not None:
            label += f"  (0 = {tf.data_range[0]:g}, 1 = {tf.data_range[1]:g} data units)"
        bar.set_xlabel(label)
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=100, bbox_inches="tight")
    finally:
        plt.close(fig)
