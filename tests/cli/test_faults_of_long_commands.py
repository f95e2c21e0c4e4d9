"""The writing commands that run long (``denoiser items``, ``denoiser train``, ``bench scale``,
``reproduce dataset``, ``reproduce table1``, ``demo``) under two faults, at a tiny
scale: a full disk (a small tmpfs, :func:`full_disk`) fails in one line and leaves what an earlier
run wrote as it was; a kill right before the N-th file commit (``dvao.atomic``'s ``os.replace``,
N = 1, 2, 3) leaves only whole files under final names, and the same command run again succeeds.

``dvao evaluate``, ``info``, ``model summary|info`` and ``tf presets`` write no file.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from cli_cases import final_files, readable, run_killed, snapshot

from dvao.samples import SAMPLE_VOLUME

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _blob(n: int, seed: int) -> np.ndarray:
    """A noisy ball in a noisy background: histogram peaks near 0.2 and 0.8."""
    rng = np.random.default_rng(seed)
    z, y, x = np.mgrid[:n, :n, :n]
    ball = (x - n / 2) ** 2 + (y - n / 2) ** 2 + (z - n / 2) ** 2 < (n / 3) ** 2
    return (np.where(ball, 200.0, 50.0) + rng.normal(0, 8, (n, n, n))).astype(np.float32)


def _reproduce_inputs(root: Path) -> list:
    """Two training volumes, one validation volume and its pinned-set file; the options of a
    reproduction at 16³ with one cell."""
    from dvao.data.build_item import source_sha256

    data = root / "data"
    data.mkdir(parents=True, exist_ok=True)
    for i, name in enumerate(["ct-a", "ct-b", "test-ct"]):
        np.save(data / f"{name}.npy", _blob(18 + 2 * i, i))
    pinned = {"name": "test-ct", "path": "test-ct.npy", "kind": "CT (HU)"}
    pinned["sha256"] = source_sha256(data / "test-ct.npy")
    (root / "validation.json").write_text(
        json.dumps({"volumes": [pinned], "excluded": ["test-ct.npy"]}), encoding="utf-8"
    )
    return ["--data-root", data, "--validation-file", root / "validation.json"] + [
        "--size", "16", "--tfs-per-volume", "2", "--test-tfs", "1", "--steps", "3",
        "--seeds", "0", "--filters", "2", "--max-filters", "8", "--threads", "1",
        "--strategies", "preclassified", "--losses", "mse", "--val-items", "2",
        "--lao-rays", "4", "--mc-rays", "4",
        "--train-volume", data / "ct-a.npy", "CT", "--train-volume", data / "ct-b.npy", "CT",
    ]  # fmt: skip


def _denoiser_items(root: Path, out: Path, count: int = 1) -> list:
    return ["denoiser", "items", out, SAMPLE_VOLUME, "--items", str(count), "0", "0"]


def _denoiser_train(items: Path, run: Path, steps: int = 2) -> list:
    return ["denoiser", "train", items, items, run, "--steps", str(steps), "--patch", "16"] + [
        "--eval-every",
        "1",
        "--hint-rays",
        "16",
        "--hint-step",
        "1",
        "--threads",
        "1",
    ]


def _bench_scale(root: Path, out: Path, method: str = "mc-4") -> list:
    return ["bench", "scale", SAMPLE_VOLUME, "--tf", "ramp", "--grid", "16"] + [
        "--methods", method, "--repeats", "1", "--ground-truth", "16", "--cache", out / "gt",
        "--work", out / "grids", "--json", out / "scale.json",
    ]  # fmt: skip


def _reproduce(root: Path, out: Path, study: str) -> list:
    return ["reproduce", study, "--work", out / "w", *_reproduce_inputs(root)]


@pytest.fixture(scope="module")
def items(tmp_path_factory) -> Path:
    """One denoiser item of the bone sample (what ``denoiser train`` reads)."""
    from dvao.data.denoise import GridPlan, build_items

    folder = tmp_path_factory.mktemp("items") / "items"
    build_items([SAMPLE_VOLUME], folder, (GridPlan(24, 24, 1),), log=lambda *a: None)
    return folder


def _kill_cases(root: Path, items: Path) -> dict[str, list]:
    out = root / "out"
    return {
        "denoiser items": _denoiser_items(root, out / "items"),
        "denoiser train": _denoiser_train(items, out / "run"),
        "bench scale": _bench_scale(root, out),
        "reproduce dataset": _reproduce(root, out, "dataset"),
        "reproduce table1": _reproduce(root, out, "table1"),
    }


@pytest.mark.parametrize("n", [1, 2, 3])
@pytest.mark.parametrize(
    "command",
    ["denoiser items", "denoiser train", "bench scale", "reproduce dataset", "reproduce table1"],
)
def test_a_killed_long_command_leaves_whole_files_and_its_rerun_succeeds(
    tmp_path, dvao, monkeypatch, items, command, n
):
    argv = _kill_cases(tmp_path, items)[command]
    (tmp_path / "out").mkdir()
    if run_killed(dvao, monkeypatch, argv, n) is None:
        return  # fewer than n commits: nothing to interrupt
    for path in final_files(tmp_path / "out"):
        readable(path)
    rc, _, err = dvao(*argv)
    assert rc == 0, err
    for path in final_files(tmp_path / "out"):
        readable(path)


def _demo_outputs(out: Path) -> None:
    """Earlier outputs of ``dvao demo`` (what a kill or a full disk must leave as they were)."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "random-tf.json").write_text('{"earlier": "run"}\n', encoding="utf-8")
    (out / "compare.json").write_text('{"earlier": "run"}\n', encoding="utf-8")
    (out / "compare.png").write_bytes(b"an earlier figure")


def test_a_demo_killed_at_its_first_commit_keeps_the_earlier_outputs(tmp_path, dvao, monkeypatch):
    out = tmp_path / "demo"
    _demo_outputs(out)
    before = snapshot(out)
    assert run_killed(dvao, monkeypatch, ["demo", "--out", out], 1) is not None
    assert snapshot(out) == before


@pytest.mark.slow
@pytest.mark.parametrize("n", [1, 2, 3])
def test_a_killed_demo_leaves_whole_files_and_reruns(tmp_path, dvao, monkeypatch, n):
    out = tmp_path / "demo"
    _demo_outputs(out)
    before = snapshot(out)
    assert run_killed(dvao, monkeypatch, ["demo", "--out", out], n) is not None
    for path in final_files(out):
        if path.name not in before:
            readable(path)
    rc, _, err = dvao("demo", "--out", out)
    assert rc == 0, err
    for path in final_files(out):
        readable(path)
    assert json.loads((out / "compare.json").read_text(encoding="utf-8"))["methods"]


def _without_filler(folder: Path) -> dict[str, str]:
    return {k: v for k, v in snapshot(folder).items() if k != "filler"}


def test_long_commands_on_a_full_disk_fail_in_one_line_and_keep_what_was_written(
    tmp_path, dvao, full_disk, items
):
    """Each command first succeeds on the small disk, then the disk is filled and a run that has
    to write more (more items, more steps, another method, the next study) fails in one line,
    leaving every earlier file as it was; ``demo`` finds earlier outputs of its own."""
    disk = full_disk.path
    first = {
        "denoiser items": _denoiser_items(tmp_path, disk / "items"),
        "denoiser train": _denoiser_train(items, disk / "run", steps=2),
        "bench scale": _bench_scale(tmp_path, disk / "scale"),
        "reproduce dataset": _reproduce(tmp_path, disk, "dataset"),
    }
    for name, argv in first.items():
        rc, _, err = dvao(*argv)
        assert rc == 0, (name, err)
    _demo_outputs(disk / "demo")
    before = _without_filler(disk)
    full_disk.fill(leave=0)
    more = {
        "denoiser items": _denoiser_items(tmp_path, disk / "items", count=2),
        "denoiser train": [*_denoiser_train(items, disk / "run", steps=4), "--resume"],
        "bench scale": _bench_scale(tmp_path, disk / "scale", method="mc-8"),
        "reproduce table1": _reproduce(tmp_path, disk, "table1"),
        "demo": ["demo", "--out", disk / "demo"],
    }
    for name, argv in more.items():
        rc, _, err = dvao(*argv)
        errors = [line for line in err.splitlines() if line.startswith("dvao: error: ")]
        assert rc == 2 and "Traceback" not in err, (name, err)
        # progress lines may come first; the error is the last line, and the only one
        assert len(errors) == 1 and err.strip().splitlines()[-1] == errors[0], (name, err)
        assert "No space left on device" in errors[0] and str(disk) in errors[0], (name, err)
        assert "peak_kib" not in err, (name, err)
        assert _without_filler(disk) == before, name
