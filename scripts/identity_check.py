"""Identity check: same outputs and same speed for two source trees, through the CLI only.

A refactoring must leave every output as it was. This script checks that for any two checkouts
of this repository (``--old`` and ``--new``): it runs each as ``python -m dvao.cli.main COMMAND
...`` with that tree's ``src/`` first on ``PYTHONPATH``, so only the command-line interface is
used and the script does not depend on where a module lives in either tree. Both trees run with
the interpreter given by ``--python`` (default: the one running this script) and the same thread
counts.

Identity part (always). The script writes a fixed set of inputs once into ``WORK/inputs``:

* ``random48.npy``: a seeded random 48³ float32 volume (smoothed noise, so that it has
  structure), and ``tf-random.json``: a ParaView JSON TF for it, written once by the old tree's
  ``dvao tf random --seed 7 --format paraview``;
* ``bone.tif`` and ``bone_tf.json``: the packaged sample (``src/dvao/samples``) copied from the
  old tree (the script notes whether the new tree ships the same bytes);
* ``models/NAME``: copies of the old tree's shipped model folders (``paper``, ``denoiser``,
  ``denoiser-c2``), given to both trees as explicit paths, so that both load identical weights.

For each input it computes, with each tree, ``dvao ao`` by every method family (the 512-ray
ground truth, Monte Carlo with 16 and 64 rays, at step 1, with the guided filter, LAO with spread
and with boundary light, the learned AO of both denoisers and of the paper's network), ``dvao
predict`` with the paper's network in bf16 and float32 and with the denoiser, a DVR image without
AO and with the old tree's ground-truth AO (``dvao render --ao FILE``), and on the random volume
``dvao bench quality`` (its quality figures; seconds differ by nature). Arrays are compared
exactly (``np.array_equal`` and the sha256 of dtype, shape and bytes); a table is printed and
``WORK/identity.json`` written. Exit status 1 if any output differs or a command fails.

Timing part (``--timing``). A few representative commands (MC-64, LAO-32, the learned AO, one
render) run old and new interleaved, A B A B ..., one warm-up run of each, then ``--pairs``
pairs (default 7). Each run is timed as the wall time of ``subprocess.run`` with
``time.perf_counter`` (interpreter start, imports and numba cache loads included). Per command
the report gives the median of the per-pair ratios new/old and their min and max, and passes if
the median lies within ±10 % (``--tolerance``). ``WORK/timing.json`` records the machine (CPU
model, cores, load averages before and after), both commit hashes and the command lines. Run it on
a quiet machine; its exit status is 1 if any command fails the tolerance.

Training part (``--train-data DATASET``): both trees train the paper's network 30 steps on the
same items and their logs must be equal, bit for bit.

Denoiser training part (``--denoiser-items FOLDER``, a folder of ``dvao denoiser items``, used as
both training and tune items): each tree trains a small denoiser 8 steps in one go, and 4 steps
then resumed to 8; every tune score it prints (wall minutes aside) and the bytes of both runs'
``best/model.safetensors`` must be equal across trees.

Usage (from the repository root; the old tree as a git worktree outside the repository)::

    git worktree add --detach /tmp/dvao-old OLD_COMMIT
    git worktree add --detach /tmp/dvao-new HEAD
    nice -n 5 .venv/bin/python scripts/identity_check.py \\
        --old /tmp/dvao-old --new /tmp/dvao-new --work /tmp/dvao-identity
    .venv/bin/python scripts/identity_check.py --old /tmp/dvao-old --new /tmp/dvao-new \\
        --work /tmp/dvao-identity --timing --skip-identity --pairs 7

``--new .`` works too, but then the new side is the working tree with whatever is not yet
committed in ``src/`` (the JSON counts those files, and the script warns); a worktree of a commit
is what the check is about.

``--timing-input`` picks the timing volume (``bone``, the 128³ sample, by default; ``random48``
for a quick check that the timing part works). ``--skip-identity`` runs the timing part alone.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

CLI_MODULE = "dvao.cli.main"
"""The module both trees run: ``python -m dvao.cli.main``."""

SEED = 20261215
"""Seed of the random input volume."""

TF_SEED = 7
"""Seed of ``dvao tf random`` for the random volume's TF."""

RENDER_SIZE = ("256", "256")

MODELS = ("paper", "denoiser", "denoiser-c2")
"""Shipped model folders copied from the old tree and given to both trees by path."""

AO_METHODS: dict[str, list[str]] = {
    "ao-gt-mc512": ["--method", "mc"],
    "ao-mc16": ["--method", "mc-16"],
    "ao-mc64": ["--method", "mc-64"],
    "ao-mc16-step1": ["--method", "mc-16@1"],
    "ao-mc8-filter": ["--method", "mc-8+filter"],
    "ao-lao16-spread": ["--method", "lao-16"],
    "ao-lao32-spread": ["--method", "lao-32"],
    "ao-lao16-boundary": ["--method", "lao-boundary-16"],
    "ao-lao32-boundary": ["--method", "lao", "--preset", "lao-32"],
}
"""``dvao ao`` method flags, Monte Carlo and LAO."""

LEARNED_AO: dict[str, tuple[str, list[str]]] = {
    "ao-dvao-denoiser": ("denoiser", ["--precision", "float32"]),
    "ao-dvao-denoiser-c2": ("denoiser-c2", ["--precision", "float32"]),
    "ao-dvao-denoiser-bricks": ("denoiser", ["--precision", "float32", "--brick", "96"]),
    "ao-dvao-paper": ("paper", ["--precision", "float32"]),
}
"""``dvao ao --method dvao:PATH`` with a copied model folder and these flags."""

PREDICT_CASES: dict[str, tuple[str, str]] = {
    "predict-paper-bf16": ("paper", "bf16"),
    "predict-paper-float32": ("paper", "float32"),
    "predict-denoiser-float32": ("denoiser", "float32"),
}
"""``dvao predict --model PATH --precision P``."""

BENCH_METHODS = ("mc-16", "mc-16@1+filter", "lao-16")
"""Methods of the ``dvao bench quality`` case (plus the copied denoiser by path)."""

TIMING_KEYS = (
    "seconds", "machine", "created", "started", "finished", "date", "loadavg", "command", "path",
    "cache",
)  # fmt: skip
"""Keys of a JSON output whose values differ by nature (any key containing one of these)."""


# ----------------------------------------------------------------------------------------------
# Helpers without subprocesses (tested in tests/test_identity_check.py)


def array_digest(a: np.ndarray) -> str:
    """sha256 of an array's dtype, shape and C-order bytes (equal digests: identical arrays)."""
    a = np.ascontiguousarray(a)
    h = hashlib.sha256()
    h.update(f"{a.dtype.str}{a.shape}".encode())
    h.update(a.tobytes())
    return h.hexdigest()


def compare_arrays(old: np.ndarray, new: np.ndarray) -> dict:
    """Exact comparison: identical (same dtype, shape and values, NaNs equal), digests, and for
    different arrays of one shape the largest absolute difference and the count of differing
    elements."""
    same_layout = old.dtype == new.dtype and old.shape == new.shape
    identical = bool(same_layout and np.array_equal(old, new, equal_nan=old.dtype.kind == "f"))
    out = {
        "old_sha256": array_digest(old),
        "new_sha256": array_digest(new),
        "identical": identical,
        "dtype": [old.dtype.str, new.dtype.str],
        "shape": [list(old.shape), list(new.shape)],
        "max_abs_diff": 0.0,
        "differing": 0,
    }
    if not identical:
        if old.shape == new.shape:
            d = np.abs(old.astype(np.float64) - new.astype(np.float64))
            out["max_abs_diff"] = float(np.nanmax(d)) if d.size else 0.0
            out["differing"] = int(np.count_nonzero(old != new))
        else:
            out["max_abs_diff"] = None
            out["differing"] = None
    return out


def pair_ratios(old_times: list[float], new_times: list[float]) -> list[float]:
    """new/old of each interleaved pair."""
    if len(old_times) != len(new_times):
        raise ValueError("one old and one new time per pair")
    return [n / o for o, n in zip(old_times, new_times, strict=True)]


def summarize_ratios(ratios: list[float], tolerance: float = 0.10) -> dict:
    """Median, min and max of the per-pair ratios and whether the median is within ±tolerance."""
    if not ratios:
        raise ValueError("no pairs")
    median = statistics.median(ratios)
    return {
        "median_ratio": median,
        "min_ratio": min(ratios),
        "max_ratio": max(ratios),
        "pairs": len(ratios),
        "tolerance": tolerance,
        "pass": abs(median - 1.0) <= tolerance,
    }


def random_volume(size: int = 48, seed: int = SEED) -> np.ndarray:
    """A seeded random float32 volume in [0, 1]: uniform noise, box-blurred three times along each
    axis (wrap-around) so that the TF sees blobs instead of white noise."""
    rng = np.random.default_rng(seed)
    v = rng.random((size, size, size))
    for _ in range(3):
        for axis in range(3):
            v = sum(np.roll(v, s, axis=axis) for s in range(-2, 3)) / 5.0
    v = (v - v.min()) / (v.max() - v.min())
    return v.astype(np.float32)


def format_table(rows: list[dict]) -> str:
    """Markdown table: output, old sha, new sha, identical, max abs diff."""
    lines = [
        "| output | old sha256 | new sha256 | identical | max abs diff |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        if r.get("error"):
            lines.append(f"| {r['name']} | – | – | error | {r['error']} |")
            continue
        diff = "" if r["identical"] else f"{r['max_abs_diff']:.3g} ({r['differing']} elements)"
        lines.append(
            f"| {r['name']} | {r['old_sha256'][:12]} | {r['new_sha256'][:12]} | "
            f"{'yes' if r['identical'] else 'no'} | {diff} |"
        )
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# Trees and runs


@dataclass
class Tree:
    label: str
    root: Path
    python: str
    threads: int
    env: dict = field(default_factory=dict)

    def __post_init__(self):
        self.root = self.root.resolve()
        src = self.root / "src"
        if not (src / "dvao" / "cli" / "main.py").is_file():
            raise SystemExit(f"{self.root}: no src/dvao/cli/main.py (not a dvao checkout?)")
        env = dict(os.environ)
        env["PYTHONPATH"] = str(src) + (
            os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else ""
        )
        for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
            env[var] = str(self.threads)
        env.pop("PYTHONSTARTUP", None)
        self.env = env

    def command(self, args: list[str]) -> list[str]:
        return [self.python, "-m", CLI_MODULE, *args]

    def run(self, args: list[str], cwd: Path, timeout: float) -> subprocess.CompletedProcess:
        return subprocess.run(
            self.command(args),
            cwd=cwd,
            env=self.env,
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )

    def check_import(self, cwd: Path) -> str:
        """The file ``import dvao`` resolves to under this tree's environment (must be its own)."""
        out = subprocess.run(
            [self.python, "-c", "import dvao; print(dvao.__file__)"],
            cwd=cwd,
            env=self.env,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        if not Path(out).resolve().is_relative_to(self.root / "src"):
            raise SystemExit(f"{self.label} tree: import dvao gives {out}, not {self.root}/src")
        return out

    def git(self) -> dict:
        def git(*a):
            r = subprocess.run(
                ["git", "-C", str(self.root), *a], capture_output=True, text=True, check=False
            )
            return r.stdout.strip() if r.returncode == 0 else None

        dirty = git("status", "--porcelain", "--", "src")
        return {
            "root": str(self.root),
            "commit": git("rev-parse", "HEAD"),
            "subject": git("log", "-1", "--format=%s"),
            "src_uncommitted_changes": None if dirty is None else len(dirty.splitlines()),
        }


def _tail(text: str, n: int = 400) -> str:
    text = (text or "").strip().replace("\n", " | ")
    return text[-n:]


def strip_timing(doc):
    """A JSON document without the values that differ between runs by nature (wall times, the
    machine, dates, paths of the work folder): keys containing one of :data:`TIMING_KEYS`."""
    if isinstance(doc, dict):
        return {
            k: strip_timing(v)
            for k, v in doc.items()
            if not any(t in str(k).lower() for t in TIMING_KEYS)
        }
    if isinstance(doc, list):
        return [strip_timing(v) for v in doc]
    return doc


def load_output(path: Path) -> np.ndarray:
    """An output as an array: ``.npy`` as stored, ``.png`` as pixels, ``.json`` as the UTF-8
    bytes of its canonical form (sorted keys) without :func:`strip_timing`'s values."""
    if path.suffix == ".npy":
        return np.load(path, allow_pickle=False)
    if path.suffix == ".png":
        from PIL import Image

        with Image.open(path) as im:
            return np.asarray(im)
    if path.suffix == ".json":
        doc = strip_timing(json.loads(path.read_text(encoding="utf-8")))
        text = json.dumps(doc, sort_keys=True, allow_nan=True)
        return np.frombuffer(text.encode(), np.uint8)
    raise ValueError(f"no reader for {path}")


def file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def find_model(tree: Tree, name: str) -> Path:
    p = tree.root / "src" / "dvao" / "models" / name
    if not ((p / "model.safetensors").is_file() and (p / "config.json").is_file()):
        raise SystemExit(f"{tree.label} tree: no model folder src/dvao/models/{name}")
    return p


def prepare_inputs(old: Tree, new: Tree, work: Path, timeout: float) -> dict:
    """Write the fixed inputs once (random volume, its TF by the old tree, sample, model copy)."""
    inputs = work / "inputs"
    inputs.mkdir(parents=True, exist_ok=True)
    notes = {}
    vol = inputs / "random48.npy"
    if not vol.exists():
        np.save(vol, random_volume(48))
    tf = inputs / "tf-random.json"
    if not tf.exists():
        r = old.run(
            [
                "tf",
                "random",
                str(vol),
                "--seed",
                str(TF_SEED),
                "-o",
                str(tf),
                "--format",
                "paraview",
            ],
            work,
            timeout,
        )
        if r.returncode != 0:
            raise SystemExit(f"old tree could not write the TF: {_tail(r.stderr)}")
    samples_old = old.root / "src" / "dvao" / "samples"
    samples_new = new.root / "src" / "dvao" / "samples"
    for src_name, dst_name in (
        ("bone_128x128x128.tif", "bone.tif"),
        ("bone_tf.json", "bone_tf.json"),
    ):
        dst = inputs / dst_name
        if not dst.exists():
            shutil.copyfile(samples_old / src_name, dst)
        other = samples_new / src_name
        notes[f"sample {src_name} same bytes in both trees"] = other.is_file() and file_sha256(
            other
        ) == file_sha256(dst)
    for name in MODELS:
        model = inputs / "models" / name
        old_model, new_model = find_model(old, name), find_model(new, name)
        if not model.exists():
            shutil.copytree(old_model, model)
        notes[f"model {name} weights same bytes in both trees"] = file_sha256(
            new_model / "model.safetensors"
        ) == file_sha256(model / "model.safetensors")
    files = {
        p.relative_to(inputs).as_posix(): file_sha256(p)
        for p in sorted(inputs.rglob("*"))
        if p.is_file()
    }
    return {"folder": str(inputs), "sha256": files, "notes": notes}


@dataclass
class Case:
    name: str
    args_for: object  # callable(out_path) -> list[str]
    suffix: str = ".npy"


def identity_cases(inputs: Path, work: Path) -> list[Case]:
    models = inputs / "models"
    vols = {
        "random48": (inputs / "random48.npy", inputs / "tf-random.json"),
        "bone": (inputs / "bone.tif", inputs / "bone_tf.json"),
    }
    cases = []
    for vname, (vol, tf) in vols.items():
        base = [str(vol), "--tf", str(tf)]
        for mname, flags in AO_METHODS.items():
            cases.append(
                Case(
                    f"{vname}/{mname}",
                    lambda out, base=base, flags=flags: [
                        "ao",
                        *base,
                        *flags,
                        "--no-progress",
                        "-o",
                        str(out),
                    ],  # fmt: skip
                )
            )
        for mname, (model, flags) in LEARNED_AO.items():
            method = f"dvao:{models / model}"
            cases.append(
                Case(
                    f"{vname}/{mname}",
                    lambda out, base=base, method=method, flags=flags: [
                        "ao",
                        *base,
                        "--method",
                        method,
                        *flags,
                        "--no-progress",
                        "-o",
                        str(out),
                    ],  # fmt: skip
                )
            )
        for cname, (model, prec) in PREDICT_CASES.items():
            path = str(models / model)
            cases.append(
                Case(
                    f"{vname}/{cname}",
                    lambda out, base=base, path=path, prec=prec: [
                        "predict",
                        *base,
                        "--model",
                        path,
                        "--precision",
                        prec,
                        "-o",
                        str(out),
                    ],  # fmt: skip
                )
            )
        render = ["render", *base, "--size", *RENDER_SIZE]
        cases.append(
            Case(
                f"{vname}/render-no-ao",
                lambda out, render=render: [*render, "-o", str(out)],
                ".png",
            )
        )
        # The same AO volume for both trees: the old tree's ground truth (checks the renderer
        # alone, whatever the AO comparison says).
        gt = work / "old" / vname / ("ao-gt-mc512.npy")
        cases.append(
            Case(
                f"{vname}/render-gt-ao",
                lambda out, render=render, gt=gt: [*render, "--ao", str(gt), "-o", str(out)],
                ".png",
            )
        )
    vol, tf = vols["random48"]
    methods = [*BENCH_METHODS, f"dvao:{models / 'denoiser'}"]
    cases.append(
        Case(
            "random48/bench-quality",
            lambda out: [
                "bench",
                "quality",
                str(vol),
                "--tf",
                str(tf),
                "--grid",
                "48",
                "--methods",
                *methods,
                "--repeats",
                "1",
                "--precision",
                "float32",
                "--quiet",
                "--json",
                str(out),
            ],  # fmt: skip
            ".json",
        )
    )
    return cases


def run_identity(old: Tree, new: Tree, work: Path, timeout: float, only: list[str] | None) -> dict:
    meta = prepare_inputs(old, new, work, timeout)
    inputs = Path(meta["folder"])
    rows = []
    for case in identity_cases(inputs, work):
        if only and not any(s in case.name for s in only):
            continue
        row = {"name": case.name}
        outs = {}
        for tree in (old, new):
            out = work / tree.label / (case.name + case.suffix)
            out.parent.mkdir(parents=True, exist_ok=True)
            out.unlink(missing_ok=True)
            args = case.args_for(out)
            t0 = time.perf_counter()
            r = tree.run(args, work, timeout)
            row[f"{tree.label}_seconds"] = time.perf_counter() - t0
            row[f"{tree.label}_command"] = tree.command(args)
            if r.returncode != 0 or not out.is_file():
                row["error"] = f"{tree.label} exit {r.returncode}: {_tail(r.stderr, 200)}"
                break
            outs[tree.label] = out
        if "error" not in row:
            row.update(compare_arrays(load_output(outs["old"]), load_output(outs["new"])))
            row["old_file_sha256"] = file_sha256(outs["old"])
            row["new_file_sha256"] = file_sha256(outs["new"])
        rows.append(row)
        status = "error" if row.get("error") else ("same" if row["identical"] else "DIFFERENT")
        print(f"  {case.name}: {status}", file=sys.stderr, flush=True)
    return {"inputs": meta, "rows": rows}


# ----------------------------------------------------------------------------------------------
# Timing


def timing_commands(inputs: Path, work: Path, volume: str) -> dict[str, object]:
    vols = {
        "bone": (inputs / "bone.tif", inputs / "bone_tf.json"),
        "random48": (inputs / "random48.npy", inputs / "tf-random.json"),
    }
    vol, tf = vols[volume]
    denoiser = f"dvao:{inputs / 'models' / 'denoiser'}"
    base = [str(vol), "--tf", str(tf), "--no-progress"]
    return {
        "ao-mc64": lambda out: ["ao", *base, "--method", "mc-64", "-o", str(out)],
        "ao-lao32-spread": lambda out: ["ao", *base, "--method", "lao-32", "-o", str(out)],
        "ao-dvao-denoiser": lambda out: [
            "ao",
            *base,
            "--method",
            denoiser,
            "--precision",
            "float32",
            "-o",
            str(out),
        ],  # fmt: skip
        "render-no-ao-512": lambda out: [
            "render",
            str(vol),
            "--tf",
            str(tf),
            "-o",
            str(out.with_suffix(".png")),
        ],  # fmt: skip
    }


def machine() -> dict:
    cpu = platform.processor() or None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = None
    return {
        "cpu_model": cpu,
        "cores": os.cpu_count(),
        "usable_cores": usable,
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "loadavg": list(os.getloadavg()),
    }


def timed(tree: Tree, args: list[str], work: Path, timeout: float) -> float:
    t0 = time.perf_counter()
    r = tree.run(args, work, timeout)
    seconds = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{tree.label}: {' '.join(args)} failed: {_tail(r.stderr)}")
    return seconds


def run_timing(
    old: Tree, new: Tree, work: Path, pairs: int, tolerance: float, volume: str, timeout: float
) -> dict:
    meta = prepare_inputs(old, new, work, timeout)
    out_dir = work / "timing"
    out_dir.mkdir(parents=True, exist_ok=True)
    results = {}
    before = list(os.getloadavg())
    for name, args_for in timing_commands(Path(meta["folder"]), work, volume).items():
        args = {t.label: args_for(out_dir / f"{name}-{t.label}.npy") for t in (old, new)}
        warm = {t.label: timed(t, args[t.label], work, timeout) for t in (old, new)}
        times = {"old": [], "new": []}
        for _ in range(pairs):  # A B A B ...
            for t in (old, new):
                times[t.label].append(timed(t, args[t.label], work, timeout))
        ratios = pair_ratios(times["old"], times["new"])
        results[name] = {
            **summarize_ratios(ratios, tolerance),
            "ratios": ratios,
            "old_seconds": times["old"],
            "new_seconds": times["new"],
            "warmup_seconds": warm,
            "old_median_seconds": statistics.median(times["old"]),
            "new_median_seconds": statistics.median(times["new"]),
            "old_command": old.command(args["old"]),
            "new_command": new.command(args["new"]),
        }
        r = results[name]
        print(
            f"  {name}: median new/old {r['median_ratio']:.3f} "
            f"(min {r['min_ratio']:.3f}, max {r['max_ratio']:.3f}) "
            f"{'pass' if r['pass'] else 'FAIL'}",
            file=sys.stderr,
            flush=True,
        )
    m = machine()
    m["loadavg_before"] = before
    m["loadavg_after"] = m.pop("loadavg")
    return {"machine": m, "volume": volume, "pairs": pairs, "commands": results}


def timing_table(results: dict) -> str:
    lines = [
        "| command | old median s | new median s | median new/old | min–max | ±10 % |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        lines.append(
            f"| {name} | {r['old_median_seconds']:.3f} | {r['new_median_seconds']:.3f} | "
            f"{r['median_ratio']:.3f} | {r['min_ratio']:.3f}–{r['max_ratio']:.3f} | "
            f"{'pass' if r['pass'] else 'fail'} |"
        )
    return "\n".join(lines)


TRAIN_ARGS = [
    "--injection", "preclassified", "--loss", "dssim2d+mse", "--filters", "8", "--steps", "30",
    "--val-every", "15", "--val-items", "4", "--threads", "1", "--seed", "0", "--no-progress",
    "--precision", "float32",
]  # fmt: skip


def run_training(old: Tree, new: Tree, data: Path, work: Path, timeout: float) -> dict:
    """Both trees train the same network on the same items for 30 steps (one thread, seed 0):
    every step's loss and every validation's scores must be equal, bit for bit."""
    logs = {}
    for tree in (old, new):
        out = work / f"train-{tree.label}"
        shutil.rmtree(out, ignore_errors=True)
        args = ["train", "--data", str(data), "--out", str(out), *TRAIN_ARGS]
        r = tree.run(args, work, timeout)
        if r.returncode != 0:
            raise SystemExit(f"{tree.label} tree: dvao train failed: {_tail(r.stderr)}")
        lines = (out / "log.jsonl").read_text().splitlines()
        # Wall-clock fields differ by nature; everything else must be equal.
        logs[tree.label] = [
            {k: v for k, v in json.loads(line).items() if k != "seconds"} for line in lines
        ]
    a, b = logs["old"], logs["new"]
    return {
        "data": str(data),
        "args": TRAIN_ARGS,
        "entries": [len(a), len(b)],
        "identical": a == b,
        "losses": [e["loss"] for e in b if "loss" in e],
        "validations": [e["val"] for e in b if "val" in e],
    }


DENOISER_ARGS = [
    "--steps", "8", "--eval-every", "4", "--batch", "2", "--patch", "24", "--filters", "8", "16",
    "--lr", "1e-3", "--warmup", "2", "--threads", "1", "--seed", "0", "--precision", "float32",
]  # fmt: skip


def _steps(args: list[str], steps: int) -> list[str]:
    i = args.index("--steps")
    return [*args[: i + 1], str(steps), *args[i + 2 :]]


def run_denoiser_training(old: Tree, new: Tree, items: Path, work: Path, timeout: float) -> dict:
    """Both trees train the same small denoiser on the same items: 8 steps in one go, and 4 steps
    then resumed to 8. The printed tune scores and the best weights must be equal, bit for bit."""
    out: dict[str, dict] = {}
    for tree in (old, new):
        rec: dict[str, object] = {}
        for name, legs in (("full", [(8, False)]), ("resumed", [(4, False), (8, True)])):
            run = work / f"denoiser-{tree.label}-{name}"
            shutil.rmtree(run, ignore_errors=True)
            entries = []
            for steps, resume in legs:
                args = ["denoiser", "train", str(items), str(items), str(run)]
                args += _steps(DENOISER_ARGS, steps) + (["--resume"] if resume else [])
                r = tree.run(args, work, timeout)
                if r.returncode != 0:
                    raise SystemExit(f"{tree.label} tree: dvao denoiser train failed: {_tail(r.stderr)}")  # fmt: skip
                for line in r.stdout.splitlines():
                    if line.startswith("{"):
                        entries.append(
                            {k: v for k, v in json.loads(line).items() if k != "minutes"}
                        )
            weights = (run / "best" / "model.safetensors").read_bytes()
            rec[name] = {"entries": entries, "best_sha256": hashlib.sha256(weights).hexdigest()}
        out[tree.label] = rec
    same = all(out["old"][n] == out["new"][n] for n in ("full", "resumed"))
    return {"items": str(items), "args": DENOISER_ARGS, "trees": out, "identical": same}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--old", required=True, type=Path, help="checkout before the change")
    p.add_argument("--new", required=True, type=Path, help="checkout after the change")
    p.add_argument("--work", required=True, type=Path, help="folder for inputs, outputs, JSON")
    p.add_argument("--python", default=sys.executable, help="interpreter for both trees")
    p.add_argument(
        "--threads",
        type=int,
        default=len(os.sched_getaffinity(0))
        if hasattr(os, "sched_getaffinity")
        else os.cpu_count(),
        help="OMP/MKL/NUMBA thread count for both trees (bf16 predictions depend on it)",
    )
    p.add_argument("--timing", action="store_true", help="also run the interleaved timing part")
    p.add_argument("--skip-identity", action="store_true", help="timing part only")
    p.add_argument("--pairs", type=int, default=7, help="timed A/B pairs per command (default 7)")
    p.add_argument("--tolerance", type=float, default=0.10, help="allowed |median - 1| (0.10)")
    p.add_argument(
        "--timing-input",
        choices=("bone", "random48"),
        default="bone",
        help="timing volume: bone (128³ sample, default) or random48 (a quick check)",
    )
    p.add_argument(
        "--train-data",
        type=Path,
        help="also train 30 steps with each tree on this dataset folder and compare the logs",
    )
    p.add_argument(
        "--denoiser-items",
        type=Path,
        help="also train a small denoiser with each tree on these items and compare, bit for bit",
    )
    p.add_argument("--only", nargs="*", help="identity cases whose name contains one of these")
    p.add_argument("--timeout", type=float, default=3600.0, help="seconds per command")
    a = p.parse_args(argv)
    if a.pairs < 1:
        p.error("--pairs must be at least 1")

    work = a.work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    old = Tree("old", a.old, a.python, a.threads)
    new = Tree("new", a.new, a.python, a.threads)
    trees = {}
    for t in (old, new):
        trees[t.label] = {**t.git(), "dvao_imported_from": t.check_import(work)}
        if trees[t.label]["src_uncommitted_changes"]:
            print(
                f"warning: {t.label} tree {t.root} has {trees[t.label]['src_uncommitted_changes']} "
                "uncommitted change(s) under src/; its outputs are not those of its commit",
                file=sys.stderr,
            )
    common = {
        "trees": trees,
        "python": a.python,
        "threads": a.threads,
        "cli": f"python -m {CLI_MODULE}",
        "nice": os.nice(0),
    }
    status = 0
    if not a.skip_identity:
        print("identity:", file=sys.stderr)
        ident = run_identity(old, new, work, a.timeout, a.only)
        doc = {**common, **ident}
        (work / "identity.json").write_text(json.dumps(doc, indent=1) + "\n")
        print(format_table(ident["rows"]))
        bad = [r["name"] for r in ident["rows"] if r.get("error") or not r["identical"]]
        print(f"\n{len(ident['rows']) - len(bad)}/{len(ident['rows'])} identical; "
              f"JSON: {work / 'identity.json'}")  # fmt: skip
        status |= 1 if bad else 0
    if a.train_data:
        print("training:", file=sys.stderr)
        tr = run_training(old, new, a.train_data.resolve(), work, a.timeout)
        (work / "training.json").write_text(json.dumps({**common, **tr}, indent=1) + "\n")
        print(f"training, 30 steps on {tr['data']}: {tr['entries'][1]} log entries, "
              f"{'identical' if tr['identical'] else 'DIFFERENT'}; JSON: {work / 'training.json'}")  # fmt: skip
        status |= 0 if tr["identical"] else 1
    if a.denoiser_items:
        print("denoiser training:", file=sys.stderr)
        dn = run_denoiser_training(old, new, a.denoiser_items.resolve(), work, a.timeout)
        (work / "denoiser-training.json").write_text(json.dumps({**common, **dn}, indent=1) + "\n")
        n = len(dn["trees"]["new"]["full"]["entries"])
        print(f"denoiser training on {dn['items']}: {n} scored steps, "
              f"{'identical' if dn['identical'] else 'DIFFERENT'}; "
              f"JSON: {work / 'denoiser-training.json'}")  # fmt: skip
        status |= 0 if dn["identical"] else 1
    if a.timing:
        print("timing:", file=sys.stderr)
        tim = run_timing(old, new, work, a.pairs, a.tolerance, a.timing_input, a.timeout)
        (work / "timing.json").write_text(json.dumps({**common, **tim}, indent=1) + "\n")
        print()
        print(timing_table(tim["commands"]))
        m = tim["machine"]
        print(f"\n{m['cpu_model']}, {m['cores']} cores, load {m['loadavg_before']} -> "
              f"{m['loadavg_after']}; JSON: {work / 'timing.json'}")  # fmt: skip
        status |= 0 if all(r["pass"] for r in tim["commands"].values()) else 1
    return status


if __name__ == "__main__":
    sys.exit(main())
