"""Benchmarks of the AO engine: ground-truth speed, plain-vs-fast ratio, LAO quality, convergence.

Run (heavy: several minutes)::

    flock /tmp/dvao-heavy.lock python -m dvao.bench.ao --json bench-ao.json --plot docs/convergence.png

Method (:mod:`dvao.bench._method`): one untimed warm-up (numba compilation), then repeats; the
median with min and max. The CPU ground truth at 128³ has no warm-up (compiled at 64³) and one
repeat fewer; LAO runs without warm-up (same kernel), boundary light once (for its scores). Inputs are fixed: the bundled micro-CT sample (``bone``), real volumes
from ``shared/data`` when present, random TFs from :func:`dvao.tf.random.random_transfer_function`
with fixed seeds. ``samples_per_second`` is *nominal*: voxels × rays × samples per ray / seconds
(the work a plain marcher without skipping would do). The plain implementation is measured on
the same input, cropped to 32³ with 128 rays, and compared by nominal per-sample rate.
Quality: SSIM-2D (per z-slice Gaussian SSIM, σ = 1.5, data range 1, averaged) and MSE of each
method against the 512-ray ground truth on the same 128³ grid (the paper's Table 3 layout).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from dvao.bench._method import machine_info, measure, write_json
from dvao.data.pinned import DATA_ROOT
from dvao.samples import SAMPLE_VOLUME

SHARED = DATA_ROOT
SAMPLE = SAMPLE_VOLUME
REAL = {  # name: (path under shared/data, window or None)
    "lidc2-chest-ct": ("lidc2-chest-ct/LIDC2.mha", None),
    "imageio-stent-ct": ("imageio-stent-ct/stent.npz", None),
}


def _grid(volume, n: int) -> tuple[np.ndarray, tuple[float, float, float]]:
    """The volume resized to ``n³`` on its own box, and the new spacing (mm)."""
    from dvao.volume.resample import resize_trilinear

    data = resize_trilinear(volume.data, (n, n, n))
    spacing = tuple(e / n for e in volume.extent_mm)
    return np.clip(data, 0.0, 1.0).astype(np.float32), spacing


def _inputs(n: int, seed: int, name: str = "bone"):
    from dvao.tf.random import random_transfer_function
    from dvao.volume.io import load_volume

    if name == "bone":
        vol = load_volume(SAMPLE)
    else:
        rel, window = REAL[name]
        vol = load_volume(SHARED / rel, window=window)
    data, spacing = _grid(vol, n)
    tf = random_transfer_function(data, seed=seed)
    return (
        data,
        spacing,
        tf.lookup_table(),
        {"volume": name, "tf_seed": seed, "tf_points": tf.opacity_points.tolist()},
    )


def _ssim2d(a: np.ndarray, b: np.ndarray) -> tuple[float, str]:
    try:
        import torch

        from dvao.metrics.ssim import ssim2d

        t = lambda x: torch.from_numpy(np.ascontiguousarray(x, np.float32))[None, None]  # noqa: E731
        return float(ssim2d(t(a), t(b))), "dvao.metrics.ssim2d"
    except ImportError:
        from skimage.metrics import structural_similarity

        vals = [
            structural_similarity(
                a[k],
                b[k],
                gaussian_weights=True,
                sigma=1.5,
                use_sample_covariance=False,
                data_range=1.0,
            )
            for k in range(a.shape[0])
        ]
        return float(np.mean(vals)), "skimage per z-slice"


def _quality(ao: np.ndarray, gt: np.ndarray) -> dict[str, Any]:
    ssim, how = _ssim2d(ao, gt)
    return {
        "ssim2d": ssim,
        "mse": float(np.mean((ao.astype(np.float64) - gt) ** 2)),
        "max_abs": float(np.abs(ao - gt).max()),
        "ssim_by": how,
    }


def bench_ground_truth(sizes, repeats: int, seed: int, device: str = "cpu") -> tuple[dict, dict]:
    from dvao.ao import AOSettings, monte_carlo_ao, plain_monte_carlo_ao, ray_geometry
    from dvao.ao.devices import backend_for

    st = AOSettings()
    results, gts = {"device": device, "backend": backend_for(device)}, {}
    for n in sizes:
        data, spacing, lut, src = _inputs(n, seed)
        samples = ray_geometry(data.shape, spacing, st).samples
        holder = {}

        def run(data=data, spacing=spacing, lut=lut, holder=holder):
            holder["ao"] = monte_carlo_ao(data, lut, spacing, st, device=device)

        # On the CPU the 128³ case is too slow for a warm-up (numba compiled at 64³); a GPU
        # backend compiles per shape, so it warms up at every size.
        warm = 1 if (n <= 64 or device != "cpu") else 0
        timing = measure(
            run,
            repeats=repeats if (n <= 64 or device != "cpu") else max(1, repeats - 1),
            warmup=warm,
        )
        nominal = data.size * st.rays * samples
        gts[n] = (data, spacing, lut, holder["ao"], src)
        results[f"{n}^3"] = {
            "timing": timing.to_dict(),
            "rays": st.rays,
            "samples_per_ray": samples,
            "nominal_samples": nominal,
            "samples_per_second": nominal / timing.median,
            **src,
        }
        if device != "cpu":  # the device result against the CPU kernel on the same input
            cpu = monte_carlo_ao(data, lut, spacing, st)
            results[f"{n}^3"]["max_abs_vs_cpu_kernel"] = float(np.abs(holder["ao"] - cpu).max())
            gts[n] = (data, spacing, lut, cpu, src)
    # Plain vs fast on one input: the 64³ (or first) volume cropped to 32³, 128 rays.
    data, spacing, lut, _, _ = gts[min(sizes)]
    small = np.ascontiguousarray(data[:32, :32, :32])
    st_small = AOSettings(rays=128)
    nominal = small.size * st_small.rays * ray_geometry(small.shape, spacing, st_small).samples
    t_plain = measure(lambda: plain_monte_carlo_ao(small, lut, spacing, st_small), repeats=repeats)
    t_fast = measure(lambda: monte_carlo_ao(small, lut, spacing, st_small), repeats=repeats)
    diff = float(
        np.abs(
            plain_monte_carlo_ao(small, lut, spacing, st_small)
            - monte_carlo_ao(small, lut, spacing, st_small)
        ).max()
    )
    results["plain_vs_fast_32^3_128rays"] = {
        "plain": t_plain.to_dict(),
        "fast": t_fast.to_dict(),
        "plain_samples_per_second": nominal / t_plain.median,
        "fast_samples_per_second": nominal / t_fast.median,
        "speedup_same_input": t_plain.median / t_fast.median,
        "max_abs_difference": diff,
    }
    if (
        device == "cpu"
    ):  # the fast CPU kernel's per-sample rate at the largest size over the oracle's
        big = results[f"{max(sizes)}^3"]
        results["rate_ratio_largest_vs_plain"] = big["samples_per_second"] / (
            nominal / t_plain.median
        )
    return results, gts


def bench_lao(gt_bone, repeats: int, seed: int, n: int, real: bool) -> dict:
    from dvao.ao import LAO_PRESETS, AOSettings, local_ambient_occlusion, monte_carlo_ao

    cases = [gt_bone]
    if real and SHARED.is_dir():
        for name in REAL:
            data, spacing, lut, src = _inputs(n, seed, name)
            t0 = time.perf_counter()
            gt = monte_carlo_ao(data, lut, spacing, AOSettings())
            src["gt_seconds"] = time.perf_counter() - t0
            cases.append((data, spacing, lut, gt, src))
    out = {}
    for data, spacing, lut, gt, src in cases:
        rows = {}
        for preset, st in LAO_PRESETS.items():
            for light in ("spread", "boundary"):
                holder = {}

                def run(st=st, light=light, holder=holder, data=data, spacing=spacing, lut=lut):
                    holder["ao"] = local_ambient_occlusion(data, lut, spacing, st, light=light)

                # LAO proper (spread) is timed with repeats; boundary light once, for quality.
                timing = measure(run, repeats=repeats if light == "spread" else 1, warmup=0)
                name = preset if light == "spread" else f"lao-boundary-{st.rays}"
                rows[name] = {  # the method names of dvao.infer.parse_method
                    "timing": timing.to_dict(),
                    **_quality(holder["ao"], gt),
                }
        out[src["volume"]] = {"source": src, "methods": rows}
    return out


def bench_convergence(n: int, seed: int, reference_rays: int, counts) -> dict:
    from dvao.ao import AOSettings, monte_carlo_ao

    data, spacing, lut, src = _inputs(n, seed)
    t0 = time.perf_counter()
    ref = monte_carlo_ao(data, lut, spacing, AOSettings(rays=reference_rays))
    rows = {
        "reference_rays": reference_rays,
        "reference_seconds": time.perf_counter() - t0,
        "source": src,
        "rays": {},
    }
    for k in counts:
        t0 = time.perf_counter()
        ao = monte_carlo_ao(data, lut, spacing, AOSettings(rays=k))
        q = _quality(ao, ref)
        q["rmse"] = q["mse"] ** 0.5
        q["seconds"] = time.perf_counter() - t0
        rows["rays"][k] = q
    return rows


def bench_resolution(
    seed: int, rays: int = 64, n: int = 64, name: str = "imageio-stent-ct"
) -> dict:
    """Ground truth on a resampled grid (spec "Other resolutions") vs native ground truth, resized.

    Both use the same ``rays`` Fibonacci directions; the shortcut keeps the original world frame
    (``unit`` and ``diagonal`` of the native volume) with step 0.5 original units, or one grid
    voxel with opacity correction.
    """
    from dvao.ao import AOSettings, monte_carlo_ao
    from dvao.tf.random import random_transfer_function
    from dvao.volume.io import load_volume
    from dvao.volume.resample import resize_trilinear

    rel, window = REAL[name]
    vol = load_volume(SHARED / rel, window=window)
    small, spacing = _grid(vol, n)
    lut = random_transfer_function(
        small, seed=seed
    ).lookup_table()  # native histogram: no usable peak
    st = AOSettings(rays=rays)
    t0 = time.perf_counter()
    native = monte_carlo_ao(vol.data, lut, vol.spacing, st)
    native_s = time.perf_counter() - t0
    target = resize_trilinear(native, (n, n, n))
    unit = min(vol.spacing)
    diagonal = float(np.linalg.norm(vol.extent_mm))
    rows = {
        "volume": name,
        "native_shape": list(vol.shape),
        "native_spacing": list(vol.spacing),
        "grid": n,
        "grid_spacing": list(spacing),
        "rays": rays,
        "tf_seed": seed,
        "native_seconds": native_s,
        "variants": {},
    }
    for label, step in (
        ("step 0.5 (original units)", 0.5),
        ("step 1 grid voxel, corrected", min(spacing) / unit),
    ):
        t0 = time.perf_counter()
        ao = monte_carlo_ao(
            small, lut, spacing, st.replace(step=step), unit=unit, diagonal=diagonal
        )
        q = _quality(ao, target)
        q["seconds"] = time.perf_counter() - t0
        q["step"] = step
        rows["variants"][label] = q
    # What ignoring the rule costs: the small grid's own unit and diagonal.
    ao = monte_carlo_ao(small, lut, spacing, st)
    rows["variants"]["own grid frame (rule ignored)"] = _quality(ao, target)
    return rows


def plot_convergence(conv: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ks = sorted(int(k) for k in conv["rays"])
    rmse = [conv["rays"][k]["rmse"] for k in ks]
    ssim = [conv["rays"][k]["ssim2d"] for k in ks]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.4))
    ax[0].loglog(ks, rmse, "o-", label="N-ray GT")
    ax[0].loglog(ks, rmse[0] * (np.array(ks) / ks[0]) ** -1.0, "k:", label="∝ 1/N")
    ax[0].loglog(ks, rmse[0] * (np.array(ks) / ks[0]) ** -0.5, "k--", label="∝ 1/√N")
    ax[0].set_xlabel("rays per voxel N")
    ax[0].set_ylabel(f"RMSE vs {conv['reference_rays']} rays")
    ax[0].legend()
    ax[1].semilogx(ks, ssim, "o-")
    ax[1].set_xlabel("rays per voxel N")
    ax[1].set_ylabel("SSIM-2D vs reference")
    fig.suptitle(
        f"Ground-truth AO convergence ({conv['source']['volume']}, "
        f"{'×'.join(str(s) for s in [64] * 3)} grid, Fibonacci directions)"
    )
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m dvao.bench.ao", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("--json", required=True, metavar="OUT", help="write results here")
    p.add_argument(
        "--plot", default=None, metavar="PNG", help="convergence plot (e.g. docs/convergence.png)"
    )
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--seed", type=int, default=1, help="seed of the random TFs")
    p.add_argument("--quick", action="store_true", help="small sizes only (a smoke run)")
    p.add_argument("--no-real", action="store_true", help="skip the shared/data volumes")
    p.add_argument("--only", choices=("gt", "lao", "convergence", "resolution"), default=None)
    p.add_argument(
        "--device",
        default="cpu",
        help="where the ground truth is timed: cpu or cuda (with --only gt)",
    )
    args = p.parse_args(argv)
    sizes = (32,) if args.quick else (64, 128)
    result: dict[str, Any] = {
        "machine": machine_info(),
        "command": "python -m dvao.bench.ao " + " ".join(sys.argv[1:] if argv is None else argv),
    }
    if args.only == "resolution":
        result["resolution"] = bench_resolution(args.seed)
        write_json(args.json, result)
        return 0
    if args.device != "cpu" and args.only != "gt":
        p.error("--device other than cpu needs --only gt")
    gt, gts = bench_ground_truth(sizes, args.repeats, args.seed, args.device)
    if args.only in (None, "gt"):
        result["ground_truth"] = gt
    if args.only in (None, "lao"):
        result["lao"] = bench_lao(
            gts[max(sizes)],
            args.repeats,
            args.seed,
            max(sizes),
            real=not args.no_real and not args.quick,
        )
    if args.only in (None, "convergence"):
        counts = (16, 32) if args.quick else (16, 32, 64, 128, 256, 512, 1024)
        conv = bench_convergence(
            32 if args.quick else 64, args.seed, 256 if args.quick else 4096, counts
        )
        result["convergence"] = conv
        if args.plot:
            plot_convergence(conv, args.plot)
    write_json(args.json, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
