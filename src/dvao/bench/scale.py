"""``dvao bench scale``: seconds and peak memory of AO methods as the grid grows.

Method. The scan is resampled (trilinear) to each grid ``N³`` and written once to a work folder.
Each (grid, method) runs ``repeats`` times, each time as its own process ``dvao ao VOLUME --tf TF
--method M -o OUT.npy --json``, so that the peak resident memory (the child's ``VmHWM``) is
that one run's: reading the volume, the AO and writing it, as a user meets them. The time is
the record's ``seconds`` (the AO computation alone: no file I/O, no model loading); the first
run of a process includes oneDNN's and numba's first-call costs, which are small next to the
work at these grids. Reported: median, min and max of the seconds, the largest peak, and, where
a 512-ray ground truth of that grid is cached or asked for (``--ground-truth``), SSIM-2D and MSE
in the TF's box (:func:`dvao.bench.quality.score`). Results go to ``--json``, with the machine.
With ``--zarr`` the grids are ``.zarr`` stores and the output ``OUT.zarr``: the run in slabs and
bricks of :mod:`dvao.outofcore`, whose memory does not grow with the volume.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from dvao.errors import DvaoError


def _grid_file(volume, grid: int, work: Path, ending: str = ".npz") -> Path:
    from dvao.volume import Volume, resize_trilinear
    from dvao.volume.io import write_volume

    path = work / f"grid-{grid}{ending}"
    if not path.exists():
        scale = [n / grid for n in volume.shape]
        spacing = tuple(s * f for s, f in zip(volume.spacing, scale))
        data = resize_trilinear(volume.data, (grid, grid, grid))
        write_volume(Volume(np.ascontiguousarray(data, np.float32), spacing=spacing), path)
    return path


_CHILD = (
    "import sys\n"
    "from dvao.cli.main import main\n"
    "rc = main(sys.argv[1:])\n"
    "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM:')]\n"
    "sys.stderr.write('peak_kib %s\\n' % (hwm[0].split()[1] if hwm else -1))\n"
    "sys.exit(rc)\n"
)
"""The child process: ``dvao`` itself, then its own peak resident memory on stderr: the kernel's
``VmHWM`` of its address space (``ru_maxrss`` is not usable here: Linux carries it over from the
forked parent across ``exec``, so a child of a large parent reports the parent's size)."""


def _run_once(
    volume: Path, tf: str, method: str, out: Path, brick: int | None, coarsen: int = 1
) -> dict:
    cmd = [sys.executable, "-c", _CHILD, "ao", str(volume), "--tf", str(tf), "--method", method]
    cmd += ["-o", str(out), "--json", "--no-progress", "--allow-slow"]
    if brick is not None and method.startswith("dvao"):
        cmd += ["--brick", str(brick)]
    if coarsen > 1:
        cmd += ["--coarsen", str(coarsen)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    lines = proc.stderr.strip().splitlines()
    if proc.returncode != 0 or not lines or not lines[-1].startswith("peak_kib "):
        said = [line for line in lines if not line.startswith("peak_kib ")]
        reason = said[-1].removeprefix("dvao: error: ") if said else f"status {proc.returncode}"
        raise DvaoError(f"dvao ao --method {method} failed: {reason}")
    record = json.loads(proc.stdout)
    peak = int(lines[-1].split()[1])
    if peak < 0:
        raise DvaoError("peak memory needs /proc/self/status (Linux)")
    return {"seconds": record["seconds"], "wall_seconds": wall, "peak_kib": peak, "record": record}


def run(args: argparse.Namespace) -> int:
    from dvao.bench._method import machine_info
    from dvao.bench.quality import ground_truth, score
    from dvao.cli._common import check_output_folder, check_outputs
    from dvao.cli._tf_args import tf_for_volume
    from dvao.tf import lookup
    from dvao.volume import load_volume, read_volume

    inputs = [args.volume, args.tf if Path(args.tf).exists() else None]
    check_outputs([args.json], inputs)  # no output may replace an input
    check_output_folder(args.work, inputs)
    for name in ("grid", "repeats"):
        values = args.grid if name == "grid" else [args.repeats]
        if any(v < (8 if name == "grid" else 1) for v in values):
            raise DvaoError(f"--{name} must be at least {8 if name == 'grid' else 1}")
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    source = read_volume(args.volume)  # data units: the TF reads every grid the same way
    tf_for_volume(args.tf, load_volume(args.volume))  # a bad TF is refused before any work
    rows = []
    for grid in args.grid:
        ending = ".zarr" if args.zarr else ".npz"
        path = _grid_file(source, grid, work, ending)
        out_path = work / f"out{'.zarr' if args.zarr else '.npy'}"
        gt = None
        if grid in args.ground_truth:
            v = load_volume(path)
            tf = tf_for_volume(args.tf, v)
            gt, _ = ground_truth(v, tf, Path(args.cache))
            opacity = lookup(tf.lookup_table(), v.data)
        for method in args.methods:
            runs = [
                _run_once(path, args.tf, method, out_path, args.brick, args.coarsen)
                for _ in range(args.repeats)
            ]
            secs = [r["seconds"] for r in runs]
            row = {
                "grid": grid,
                "voxels": grid**3,
                "method": method,
                "brick": args.brick,
                "coarsen": args.coarsen,
                "seconds_median": statistics.median(secs),
                "seconds_min": min(secs),
                "seconds_max": max(secs),
                "repeats": len(secs),
                "peak_gib": max(r["peak_kib"] for r in runs) / 2**20,
                "wall_seconds_median": statistics.median(r["wall_seconds"] for r in runs),
                "precision": runs[0]["record"].get("precision"),
                "zarr": bool(args.zarr),
            }
            if gt is not None:
                row.update(score(read_volume(out_path).data, gt, opacity))
            rows.append(row)
            print(json.dumps(row), flush=True)
    doc = {
        "benchmark": "scale",
        "command": " ".join(sys.argv),
        "volume": str(args.volume),
        "tf": str(args.tf),
        "machine": machine_info(),
        "rows": rows,
    }
    if args.json:
        from dvao.atomic import atomic_write_text

        atomic_write_text(args.json, json.dumps(doc, indent=2) + "\n")
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    from dvao.ao.coarse import FACTORS

    p.add_argument("volume", metavar="VOLUME", help="the scan to resample to each grid")
    p.add_argument("--tf", required=True, help="TF file or preset name")
    p.add_argument("--grid", type=int, nargs="+", default=[128, 256], help="grid edges N (N³)")
    p.add_argument("--methods", nargs="+", default=["dvao", "mc-16@1", "mc-64"])
    p.add_argument("--repeats", type=int, default=3, help="runs per grid and method")
    p.add_argument(
        "--coarsen",
        type=int,
        choices=FACTORS,
        default=1,
        help="dvao ao --coarsen for every method (the AO on a grid this many times coarser)",
    )
    p.add_argument("--brick", type=int, default=None, help="dvao ao --brick for learned methods")
    p.add_argument(
        "--ground-truth",
        type=int,
        nargs="*",
        default=[],
        metavar="N",
        help="grids whose 512-ray ground truth is computed (or read from --cache) to score",
    )
    p.add_argument("--cache", default="data-build/gt-cache", help="ground-truth cache folder")
    p.add_argument("--work", default="data-build/scale", help="folder of the resampled volumes")
    p.add_argument("--json", default=None, help="write the results here")
    p.add_argument(
        "--zarr",
        action="store_true",
        help="each grid as a .zarr store and the AO into OUT.zarr: the run in slabs and bricks "
        "that never holds the volume whole (dvao.outofcore)",
    )
