"""``dvao bench quality``: every AO method's quality against its time, on the same items.

For each volume, grid and TF: the 512-ray ground truth on that grid (cached on disk), then every
method through the one front door (:func:`dvao.infer.ambient_occlusion`), scored with SSIM-2D,
SSIM-3D and MSE over the TF's non-transparent bounding box (as the paper's crops) and SSIM-2D over
the whole grid. ``seconds`` is the median of ``repeats`` warm runs, interleaved across methods
after one warm-up run of each, of the front door's own ``seconds`` (all compute from the loaded
volume and TF to the AO on the volume's grid).

A grid ``N`` resamples the volume so that its longest axis has N voxels; the resampled volume is
then a scan in its own right (unit = its smallest spacing, reach = 10 % of its diagonal). Grid
``native`` keeps the file's grid.

Method docs: ``docs/benchmarks.md`` ("Quality against time"). Output: a table on stdout, JSON
(one record per volume, TF, grid and method, plus the machine) and a Pareto plot.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from dvao.data.pinned import DATA_ROOT, VALIDATION_FILE
from dvao.errors import DvaoError

DEFAULT_METHODS = (
    "mc-4",
    "mc-8",
    "mc-16",
    "mc-32",
    "mc-64",
    "mc-128",
    "mc-16@1",
    "mc-32@1",
    "mc-64@1",
    "mc-128@1",
    "lao-16",
    "lao-32",
    "mc-4+filter",
    "mc-8+filter",
    "mc-16+filter",
    "dvao",
    "dvao:denoiser-mc8",
    "dvao:paper",
)


def family(method: str) -> str:
    """The curve a method belongs to in the plot: mc, mc+filter, lao, or the model."""
    from dvao.infer import parse_method

    m = parse_method(method)
    if m.family == "dvao":
        return m.name
    at = f"@{m.step:g}" if m.step is not None else ""
    return m.family + at + ("+filter" if m.filter else "")


def _grid_volume(volume, grid):
    from dvao.volume.grid import resample_to_grid

    return volume if grid == "native" else resample_to_grid(volume, int(grid))


def _digest(volume, tf) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(volume.data).tobytes())
    h.update(repr((volume.shape, volume.spacing)).encode())
    h.update(tf.lookup_table().tobytes())
    return h.hexdigest()[:24]


LARGE_GROUND_TRUTH = 256**3
"""Above this many voxels the cached ground truth is marched slab by slab into a ``.zarr`` store
(:func:`dvao.outofcore.ambient_occlusion_to_zarr`): a killed run resumes where it stopped."""


def ground_truth(
    volume, tf, cache: Path | None, large: int = LARGE_GROUND_TRUTH
) -> tuple[np.ndarray, float | None]:
    """512-ray AO of ``volume`` (cached in ``cache`` by a digest of volume, spacing and TF):
    ``gt-DIGEST.npy``, or for volumes of more than ``large`` voxels ``gt-DIGEST.zarr``, computed
    slab by slab and resumable. Returns the AO and the seconds it took (None when cached)."""
    from dvao.infer import ambient_occlusion
    from dvao.volume import read_volume

    if cache is not None:
        digest = _digest(volume, tf)
        npy, zarr = cache / f"gt-{digest}.npy", cache / f"gt-{digest}.zarr"
        if npy.exists():
            return np.load(npy), None
        if zarr.exists():
            return read_volume(zarr).data, None
        if volume.data.size > large:
            from dvao.infer import parse_method
            from dvao.outofcore import ambient_occlusion_to_zarr

            cache.mkdir(parents=True, exist_ok=True)
            record = ambient_occlusion_to_zarr(volume, tf, parse_method("mc"), zarr, progress=True)
            return read_volume(zarr).data, record["seconds"]
    r = ambient_occlusion(volume, tf, "mc")
    if cache is not None:
        from dvao.atomic import atomic_path

        cache.mkdir(parents=True, exist_ok=True)
        with atomic_path(npy) as tmp:
            np.save(tmp, r.ao)
    return r.ao, r.record["seconds"]


def score(ao: np.ndarray, gt: np.ndarray, opacity: np.ndarray) -> dict[str, float]:
    """SSIM-2D, SSIM-3D, MSE over the TF's non-transparent box; SSIM-2D over the whole grid."""
    from dvao.tf import opacity_bounding_box

    box = opacity_bounding_box(opacity)
    if box is None:
        raise DvaoError("the TF leaves every voxel of this volume transparent")
    sl = tuple(slice(*_widen(lo, hi, n)) for (lo, hi), n in zip(box, ao.shape))
    crop = _metrics(ao[sl], gt[sl])
    whole = _metrics(ao, gt)
    return {**crop, "ssim2d_whole": whole["ssim2d"], "mse_whole": whole["mse"]}


SSIM_WINDOW = 11
"""SSIM's Gaussian window needs this many voxels along each windowed axis."""


def _widen(lo: int, hi: int, n: int) -> tuple[int, int]:
    """A box side widened to at least :data:`SSIM_WINDOW` voxels (within ``[0, n)``): by the
    shortfall on the far side and half of it on the near side, then shifted inside the grid."""
    need = min(n, SSIM_WINDOW) - (hi - lo)
    if need <= 0:
        return lo, hi
    lo, hi = max(0, lo - need // 2), min(n, hi + need)
    if hi - lo < SSIM_WINDOW:
        lo = max(0, hi - SSIM_WINDOW)
    return lo, hi


def _metrics(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """:func:`dvao.metrics.evaluate.ao_metrics` (in slabs for large volumes); SSIM-3D is NaN for
    volumes thinner than the window (a few-slice MR), SSIM-2D needs only the slices' rows and
    columns."""
    from dvao.metrics.evaluate import ao_metrics

    if min(a.shape) >= SSIM_WINDOW:
        return ao_metrics(a, b)
    import torch

    from dvao.metrics.ssim import mse, ssim2d

    p = torch.from_numpy(np.ascontiguousarray(a, np.float64))[None, None]
    t = torch.from_numpy(np.ascontiguousarray(b, np.float64))[None, None]
    return {"ssim2d": float(ssim2d(p, t)), "ssim3d": float("nan"), "mse": float(mse(p, t))}


def run_item(
    volume, tf, methods, repeats: int, cache: Path | None, log, precision: str = "auto"
) -> list[dict]:
    """Records of every method on one (volume on its grid, TF); learned methods in
    ``precision``. A denoiser that can report its confidence does, from its scored (untimed)
    run: the record's ``disagreement`` and ``trusted`` (:meth:`Denoiser.confidence`)."""
    from dvao.infer import ambient_occlusion, has_confidence, parse_method
    from dvao.tf import lookup

    opacity = lookup(tf.lookup_table(), volume.data)
    gt, gt_seconds = ground_truth(volume, tf, cache)
    parsed = [parse_method(m) for m in methods]
    scores, times, records = {}, {m: [] for m in methods}, {}
    for name, m in zip(methods, parsed):  # warm-up run, scored
        r = ambient_occlusion(volume, tf, m, precision=precision, confidence=has_confidence(m))
        scores[name] = score(r.ao, gt, opacity)
        records[name] = r.record
    for _ in range(repeats):  # interleaved timed runs
        for name, m in zip(methods, parsed):
            r = ambient_occlusion(volume, tf, m, precision=precision)
            times[name].append(r.record["seconds"])
    out = []
    for name in methods:
        t = times[name]
        out.append(
            {
                "method": name,
                **{k: float(v) for k, v in scores[name].items()},
                "seconds": statistics.median(t),
                "seconds_min": min(t),
                "seconds_max": max(t),
                "rays": records[name].get("rays"),
                "model": records[name].get("model"),
                "precision": records[name].get("precision"),
            }
        )
        c = records[name].get("confidence")
        if c is not None:
            out[-1].update(disagreement=c["disagreement"], trusted=c["trusted"])
        log(
            f"  {name:14s} SSIM-2D {scores[name]['ssim2d']:.4f}  MSE {scores[name]['mse']:.2e}  "
            f"{statistics.median(t):.3f} s"
        )
    if gt_seconds is not None:
        log(f"  (ground truth {gt_seconds:.1f} s)")
    return out


def items_from_set(set_path: Path, data_root: Path, volumes: list[str] | None):
    """``(name, path, [(tf_name, tf), ...])`` of the pinned validation set (sha256 checked)."""
    from dvao.data.build import source_sha256
    from dvao.data.pinned import pinned_set
    from dvao.tf.formats import tf_from_document

    doc = pinned_set(set_path)
    out = []
    for v in doc["volumes"]:
        if volumes and v["name"] not in volumes:
            continue
        path = data_root / v["path"]
        if not path.exists():
            raise DvaoError(f"{path}: validation volume missing (is --data right?)")
        if source_sha256(path) != v["sha256"]:
            raise DvaoError(f"{path}: sha256 differs from {set_path}; the set is pinned")
        if not isinstance(v.get("tfs"), list) or not v["tfs"]:
            raise DvaoError(f"{set_path}: volume {v['name']} lists no TFs")
        tfs = [(t["name"], tf_from_document(t["tf"], t["name"])) for t in v["tfs"]]
        out.append((v["name"], path, tfs))
    return out, doc.get("native")


def items_from_args(paths: list[str], tf_files: list[str], tfs: int):
    """``(name, path, [(tf_name, tf), ...])`` for volumes given on the command line."""
    from dvao.cli._tf_args import tf_for_volume
    from dvao.tf import random_transfer_function
    from dvao.volume import load_volume

    out = []
    for p in paths:
        v = load_volume(p)
        chosen = [(Path(f).name, tf_for_volume(f, v)) for f in tf_files]
        chosen += [(f"random-{s}", random_transfer_function(v.data, s)) for s in range(tfs)]
        if not chosen:
            raise DvaoError("no TF to score: give --tf FILE and/or --tfs N")
        out.append((Path(p).name, Path(p), chosen))
    return out


def summarize(records: list[dict]) -> dict[str, dict[str, dict[str, float]]]:
    """``grid → method → means`` (ssim2d, ssim3d, mse, ssim2d_whole, median seconds, items)."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for grid in dict.fromkeys(str(r["grid"]) for r in records):
        rows = [r for r in records if str(r["grid"]) == grid]
        out[grid] = {}
        for m in dict.fromkeys(r["method"] for r in rows):
            sel = [r for r in rows if r["method"] == m]
            out[grid][m] = {
                k: float(np.nanmean([r[k] for r in sel]))
                for k in ("ssim2d", "ssim3d", "mse", "ssim2d_whole")
            }
            out[grid][m]["seconds"] = float(np.median([r["seconds"] for r in sel]))
            out[grid][m]["items"] = len(sel)
    return out


def table(summary) -> str:
    lines = []
    for grid, methods in summary.items():
        n = next(iter(methods.values()))["items"]
        lines.append(f"\ngrid {grid} ({n} items)")
        lines.append("| method | SSIM-2D | SSIM-3D | MSE | SSIM-2D whole | median s |")
        lines.append("|---|---|---|---|---|---|")
        for m, s in sorted(methods.items(), key=lambda kv: kv[1]["seconds"]):
            lines.append(
                f"| {m} | {s['ssim2d']:.4f} | {s['ssim3d']:.4f} | {s['mse']:.2e} | "
                f"{s['ssim2d_whole']:.4f} | {s['seconds']:.3f} |"
            )
    return "\n".join(lines)


def plot(summary, path: str | Path, title: str = "") -> None:
    """SSIM-2D against seconds (log), one curve per method family and grid, points labelled."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dvao.atomic import atomic_path

    grids = list(summary)
    fig, axes = plt.subplots(1, len(grids), figsize=(6 * len(grids), 4.8), squeeze=False)
    for ax, grid in zip(axes[0], grids):
        by_family: dict[str, list] = {}
        for m, s in summary[grid].items():
            by_family.setdefault(family(m), []).append((s["seconds"], s["ssim2d"], m))
        for fam, pts in sorted(by_family.items()):
            pts.sort()
            xs, ys, names = zip(*pts)
            ax.plot(xs, ys, "o-" if len(pts) > 1 else "s", label=fam)
            for x, y, n in pts:
                ax.annotate(n, (x, y), textcoords="offset points", xytext=(4, -10), fontsize=7)
        ax.set_xscale("log")
        ax.set_xlabel("seconds (warm median, log scale)")
        ax.set_ylabel("mean SSIM-2D (TF box)")
        ax.set_title(f"grid {grid}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    from dvao.bench._method import machine_info, write_json
    from dvao.infer import parse_method

    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    methods = args.methods or list(DEFAULT_METHODS)
    for m in methods:
        parse_method(m)  # unknown names refused before any work
    if args.repeats < 1:
        raise DvaoError(f"--repeats must be at least 1, got {args.repeats}")
    if args.max_tfs is not None and args.max_tfs < 1:
        raise DvaoError(f"--max-tfs must be at least 1, got {args.max_tfs}")
    if args.only and args.volumes:
        raise DvaoError("--only picks volumes of the pinned set; it does not apply to VOLUME")
    grids = []
    for g in args.grid or ["64"]:
        if g != "native" and not (g.isdigit() and 8 <= int(g) <= 1024):
            raise DvaoError(f"--grid takes a longest axis in 8…1024 or 'native', got {g!r}")
        grids.append(g)
    from dvao.cli._common import check_output_folder, check_outputs

    inputs = [*args.volumes, *(args.tf or [])]
    if not args.volumes:
        inputs += [args.set, args.data]
    check_outputs([args.json, args.plot, args.front], inputs)  # no output may replace an input
    if args.plot and Path(args.plot).suffix.lower() not in (".png", ".pdf", ".svg"):
        raise DvaoError(f"--plot {args.plot}: the plot is written as .png, .pdf or .svg")
    if args.cache:
        check_output_folder(args.cache, inputs)
    if args.volumes:
        items = items_from_args(args.volumes, args.tf or [], args.tfs)
        native = None
    else:
        items, native = items_from_set(Path(args.set), Path(args.data), args.only)
        missing = sorted(set(args.only or []) - {name for name, *_ in items})
        if missing:
            raise DvaoError(f"--only: no volume {', '.join(missing)} in the pinned set {args.set}")
    cache = Path(args.cache) if args.cache else None
    log = print if not args.quiet else (lambda *a, **k: None)
    from dvao.volume import load_volume

    records = []
    peak = {}
    for name, path, tfs in items:
        volume = load_volume(path)
        for grid in grids:
            if grid == "native" and args.native_only_set and native and name != native:
                continue
            v = _grid_volume(volume, grid)
            for tf_name, tf in tfs[: args.max_tfs] if args.max_tfs else tfs:
                log(f"{name} grid {grid} {list(v.shape)} TF {tf_name}")
                before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
                for r in run_item(v, tf, methods, args.repeats, cache, log, args.precision):
                    records.append(
                        {"volume": name, "tf": tf_name, "grid": grid, "shape": list(v.shape), **r}
                    )
                if grid == "native":
                    peak[name] = max(before, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
    summary = summarize(records)
    print(table(summary))
    doc = {
        "benchmark": "quality",
        "started": started,
        "command": " ".join(sys.argv),
        "machine": machine_info(),
        "methods": methods,
        "repeats": args.repeats,
        "peak_rss_mib_native": {k: v / 1024 for k, v in peak.items()},
        "summary": summary,
        "records": records,
    }
    if args.json:
        write_json(args.json, doc)
    if args.plot:
        plot(summary, args.plot, title=f"{len(records)} records, {time.strftime('%Y-%m-%d')}")
    if args.front:
        write_front(args.front, summary, doc["machine"], doc["command"], started)
    return 0


def write_front(path, summary, machine, command: str, measured: str | None = None) -> None:
    """The summary ``--method auto`` chooses from (:func:`dvao.infer.choose_method`): per
    numeric grid, each method's mean SSIM-2D and median seconds, merged method by method into
    an existing file (a run of a few methods replaces those and keeps the others). Each entry
    names the run that measured it (``measured``: its start time), so that a file holding
    several runs says so; compare times only within one run."""
    from dvao.atomic import atomic_write_text

    path = Path(path)
    doc = {"grids": {}}
    if path.exists():
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except ValueError:
            raise DvaoError(f"{path}: not a front file (JSON); refusing to replace it") from None
    for grid, methods in summary.items():
        if grid.isdigit():
            doc["grids"].setdefault(grid, {}).update(
                {
                    m: {
                        "ssim2d": s["ssim2d"],
                        "mse": s["mse"],
                        "seconds": s["seconds"],
                        "measured": measured,
                    }
                    for m, s in methods.items()
                }
            )
    doc["about"] = (
        "Mean SSIM-2D (TF box) and median warm seconds per method on the pinned validation set "
        "(BENCHMARKS.md, Quality against time); read by --method auto."
    )
    doc["machine"] = {k: machine.get(k) for k in ("cpu", "cores", "torch", "numba") if k in machine}
    doc["commands"] = [*(c for c in doc.get("commands", [doc.get("command")]) if c), command]
    doc.pop("command", None)
    atomic_write_text(path, json.dumps(doc, indent=1) + "\n")


def add_arguments(p: argparse.ArgumentParser) -> None:
    from dvao.nn.precision import DEFAULT_PRECISION, PRECISION_HELP, PRECISIONS

    p.add_argument("volumes", nargs="*", metavar="VOLUME", help="volumes (default: the pinned set)")
    p.add_argument("--tf", action="append", metavar="FILE", help="a TF file or preset to score")
    p.add_argument("--tfs", type=int, default=0, help="random TFs (paper generator) per volume")
    p.add_argument(
        "--grid", action="append", metavar="N", help="longest axis N, or 'native' (repeatable)"
    )
    p.add_argument("--methods", nargs="+", metavar="M", help="method names (dvao ao --method)")
    p.add_argument("--repeats", type=int, default=5, help="timed runs per method (default 5)")
    p.add_argument(
        "--precision",
        choices=PRECISIONS,
        default=DEFAULT_PRECISION,
        help=PRECISION_HELP + " (learned methods; each record names the concrete one)",
    )
    p.add_argument("--json", metavar="OUT", help="write every record and the summary")
    p.add_argument("--plot", metavar="OUT.png", help="write the Pareto plot")
    p.add_argument(
        "--front", metavar="FILE", help="merge per-grid means into FILE (what --method auto reads)"
    )
    p.add_argument("--set", default=str(VALIDATION_FILE), help="the pinned validation set (JSON)")
    p.add_argument("--data", default=str(DATA_ROOT), help="folder the set's paths are under")
    p.add_argument("--only", nargs="+", metavar="NAME", help="only these volumes of the set")
    p.add_argument("--max-tfs", type=int, default=None, help="at most this many TFs per volume")
    p.add_argument(
        "--native-only-set",
        action="store_true",
        help="grid 'native' only for the set's designated largest volume",
    )
    p.add_argument("--cache", default=None, help="folder to cache ground truths in")
    p.add_argument("--quiet", action="store_true")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m dvao.bench.quality", description=__doc__)
    add_arguments(p)
    try:
        return run(p.parse_args(argv))
    except DvaoError as exc:
        print(f"dvao bench quality: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
