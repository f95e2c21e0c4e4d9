"""Side-by-side comparison of AO methods (the paper's Fig. 4, Fig. 8 and Table 3 in one run).

For one volume and TF: the ground truth (Monte Carlo, 512 rays) and other methods through the one
front door (by default the quality benchmark's pick, the learned default and LAO-32), each timed; SSIM-2D, SSIM-3D and MSE of each against the ground truth; and renders without AO, with
each AO, AO-only views and render differences against the ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from dvao.errors import DvaoError
from dvao.tf import TransferFunction
from dvao.volume import Volume


@dataclass
class MethodResult:
    """One AO method's volume, time and agreement with the ground truth."""

    name: str
    ao: np.ndarray
    seconds: float
    metrics: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)


@dataclass
class Comparison:
    """AO volumes and renders of several methods for one volume and TF."""

    methods: dict[str, MethodResult]
    images: dict[str, np.ndarray]
    notes: list[str] = field(default_factory=list)

    def table(self) -> list[dict[str, Any]]:
        """One row per method: name, seconds, ssim2d, ssim3d, mse (ground truth: itself)."""
        return [
            {"method": m.name, "seconds": m.seconds, **m.metrics, **m.info}
            for m in self.methods.values()
        ]


def ao_only_tf(tf: TransferFunction) -> TransferFunction:
    """The same opacities, coloured white: rendered without shading, it shows the AO alone."""
    return replace(tf, color_points=np.array([[0.0, 1, 1, 1], [1.0, 1, 1, 1]]))


def label(method: str) -> str:
    """The name a method has in figures and tables (``DVAO``, ``LAO-32``, ``mc-16``, ...)."""
    if method == "dvao":
        return "DVAO"
    if method.startswith("dvao:"):
        return "DVAO " + method[5:]
    if method.startswith("lao-") and method[4:].isdigit():
        return method.upper()
    return method


DEFAULT_METHODS = ("auto", "dvao", "lao-32")
"""What ``dvao compare`` sets beside the ground truth: the benchmark's pick, the learned default
and the paper's classical baseline."""


def compute_methods(
    volume: Volume,
    tf: TransferFunction,
    *,
    methods: tuple[str, ...] | list[str] | None = None,
    model: str | None = None,
    lao: str = "lao-32",
    device: str = "cpu",
    progress: bool = False,
    notes: list[str] | None = None,
) -> dict[str, MethodResult]:
    """Ground truth and ``methods`` (names of :func:`dvao.infer.parse_method`, or ``auto``), each
    through the front door and timed on a second (warm) run; a learned method without a usable
    model is skipped with a note. ``model`` replaces the default of ``dvao``; ``lao`` names the
    LAO preset of the default set. A denoiser that can report its confidence does
    (:meth:`dvao.infer.denoiser.Denoiser.confidence`; not in its seconds), with a note where it
    is not trusted."""
    from dvao.ao import LAO_PRESETS
    from dvao.infer import AUTO_FALLBACK, Method, ambient_occlusion, has_confidence, parse_method
    from dvao.metrics.evaluate import ao_metrics

    notes = notes if notes is not None else []
    if lao not in LAO_PRESETS:
        raise DvaoError(f"unknown LAO preset {lao!r}; choose one of {', '.join(LAO_PRESETS)}")
    if methods is None:
        methods = [lao if m == "lao-32" else m for m in DEFAULT_METHODS]
    for m in methods:
        if m != "auto":
            parse_method(m)  # unknown names refused before any work
    results: dict[str, MethodResult] = {}
    gt = ambient_occlusion(volume, tf, "mc", device=device, progress=progress)
    results["ground truth"] = MethodResult(
        "ground truth", gt.ao, gt.record["seconds"], info={"rays": 512}
    )
    for name in methods:
        if name == "auto":
            from dvao.infer import choose_method

            try:
                name, why = choose_method(volume.shape)
            except DvaoError as exc:
                notes.append(f"auto skipped: {exc}")
                continue
            notes.append(why)
        m = parse_method(name)
        key = label(m.name)
        if m.family == "dvao" and model is not None and m.model in (None, "default"):
            m = Method("dvao", model=model)  # the user's model takes the default's place
        if key in results:
            continue
        try:
            ambient_occlusion(volume, tf, m, device=device)  # warm-up: allocations, model load
        except DvaoError as exc:
            if m.family != "dvao":
                raise
            notes.append(f"{key} skipped: {exc}")
            continue
        r = ambient_occlusion(volume, tf, m, device=device, confidence=has_confidence(m))
        info = {k: r.record[k] for k in ("rays", "model", "grid") if r.record.get(k) is not None}
        c = r.record.get("confidence")
        if c is not None:
            info["disagreement"] = c["disagreement"]
            if not c["trusted"]:
                notes.append(
                    f"{key} not trusted here: disagreement {c['disagreement']:.3f} > "
                    f"{c['threshold']} (`dvao ao --method auto --confidence` takes "
                    f"{AUTO_FALLBACK} for such a volume)"
                )
        results[key] = MethodResult(key, r.ao, r.record["seconds"], info=info)
    for r in results.values():
        r.metrics = ao_metrics(r.ao, gt.ao)
    return results


def compare(
    volume: Volume,
    tf: TransferFunction,
    *,
    methods: tuple[str, ...] | list[str] | None = None,
    model: str | None = None,
    lao: str = "lao-32",
    device: str = "cpu",
    camera=None,
    settings=None,
    progress: bool = False,
) -> Comparison:
    """Compute every method and render: no AO, each AO, AO-only views, differences × 3."""
    from dvao.render import Camera, RenderSettings, render

    camera = camera or Camera(azimuth=30.0, elevation=20.0, zoom=0.8)
    settings = settings or RenderSettings(width=384, height=384)
    notes: list[str] = []
    methods = compute_methods(
        volume,
        tf,
        methods=methods,
        model=model,
        lao=lao,
        device=device,
        progress=progress,
        notes=notes,
    )

    def draw(ao, tf_used, s):
        return render(volume.data, volume.spacing, tf_used, ao=ao, camera=camera, settings=s)

    images = {"no AO": draw(None, tf, settings)}
    ao_view = replace(settings, shading=False, ao_strength=1.0)
    white = ao_only_tf(tf)
    for name, m in methods.items():
        images[name] = draw(m.ao, tf, settings)
        images[f"{name} AO only"] = draw(m.ao, white, ao_view)
    gt_image = images["ground truth"]
    for name in methods:
        if name != "ground truth":
            images[f"{name} difference ×3"] = np.clip(3 * np.abs(images[name] - gt_image), 0, 1)
    return Comparison(methods, images, notes)


def save_figure(comparison: Comparison, path, title: str = "") -> None:
    """One PNG: renders (row 1), AO-only views (row 2), differences × 3 (row 3), a metrics table."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dvao.atomic import atomic_path

    names = list(comparison.methods)
    cols = len(names) + 1
    fig, axes = plt.subplots(3, cols, figsize=(3.2 * cols, 10.8), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    axes[0, 0].imshow(comparison.images["no AO"])
    axes[0, 0].set_title("without AO")
    for c, name in enumerate(names, start=1):
        axes[0, c].imshow(comparison.images[name])
        axes[0, c].set_title(f"with {name} AO")
        axes[1, c].imshow(comparison.images[f"{name} AO only"])
        axes[1, c].set_title(f"{name}: AO only")
        diff = comparison.images.get(f"{name} difference ×3")
        if diff is not None:
            axes[2, c].imshow(diff)
            axes[2, c].set_title(f"{name} − ground truth, ×3")
    rows = [
        [
            m.name,
            f"{m.metrics['ssim2d']:.3f}",
            f"{m.metrics['ssim3d']:.3f}",
            f"{m.metrics['mse']:.2e}",
            f"{m.seconds * 1000:.0f}",
        ]
        for m in comparison.methods.values()
    ]
    table = axes[1, 0].table(
        cellText=rows,
        colLabels=["method", "SSIM-2D", "SSIM-3D", "MSE", "ms"],
        cellLoc="center",
        bbox=[0.0, 0.3, 1.0, 0.12 * (len(rows) + 1)],
        colWidths=[0.32, 0.17, 0.17, 0.19, 0.15],
    )
    table.auto_set_font_size(False)
    table.set_fontsize(7)
    if comparison.notes:
        import textwrap

        text = "\n".join(textwrap.fill(n, 40) for n in comparison.notes)
        axes[2, 0].text(0, 0.5, text, fontsize=7, va="center")
    if title:
        fig.suptitle(title)
    fig.subplots_adjust(left=0.02, right=0.98, top=0.93, bottom=0.02, wspace=0.05, hspace=0.12)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
