"""A kill between any two writes of a command: the process stops right before its
N-th file commit (every file dvao writes is committed by one rename in ``dvao.atomic``), for N =
1, 2, 3; then every file under a final name must read back whole, and the command run again must
succeed and give what an uninterrupted run gives."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from cli_cases import KillAtCommit, Killed, final_files, make_dataset, readable, run_killed

from dvao import atomic as atomic_module
from dvao.samples import SAMPLE_VOLUME

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _commands(w: Path) -> dict[str, list]:
    from test_outputs_never_replace_inputs import COMMANDS

    data = make_dataset(w / "ds") if not (w / "ds").exists() else w / "ds"
    out = w / "out"
    catalogue = {
        name: build(w, out / f"output{ext}")
        for name, (build, _, ext) in COMMANDS.items()
        if name not in ("ao", "render", "tf random")
    }
    return catalogue | {
        "ao": ["ao", w / "vol.nrrd", "--tf", w / "tf.json", "-o", out / "ao.nrrd", "--rays", "4"]
        + ["--no-progress"],
        "render": ["render", w / "vol.nrrd", "--tf", w / "tf.json", "--ao", w / "ao.nrrd"]
        + ["-o", out / "img.png", "--size", "8", "8"],
        "tf random": ["tf", "random", w / "vol.nrrd", "--seed", "1", "-o", out / "tf.json"],
        "dataset build": ["dataset", "build", SAMPLE_VOLUME, "--out", out / "ds", "--size", "16"]
        + ["--rays", "8", "--tfs-per-volume", "3", "--no-progress"],
        "train": ["train", "--data", data, "--out", out / "run", "--steps", "3"]
        + ["--filters", "4", "--max-filters", "8", "--checkpoint-every", "1", "--val-every", "1"],
        "bench quality": ["bench", "quality", w / "vol.nrrd", "--grid", "16", "--tfs", "1"]
        + ["--methods", "mc-4", "mc-8", "--repeats", "1", "--json", out / "q.json"]
        + ["--cache", out / "gt", "--quiet"],
    }


ALL = (
    "ao",
    "predict",
    "compare -o",
    "compare --table",
    "render",
    "render dvao",
    "tf random",
    "tf convert",
    "tf show",
    "dataset build",
    "train",
    "bench quality",
)


@pytest.mark.parametrize("n", [1, 2, 3])
@pytest.mark.parametrize("command", ALL)
def test_a_kill_before_any_commit_leaves_only_whole_files_and_a_rerun_succeeds(
    work, dvao, monkeypatch, command, n
):
    argv = _commands(work)[command]
    (work / "out").mkdir(exist_ok=True)
    if run_killed(dvao, monkeypatch, argv, n) is None:
        return  # the command committed fewer than n files: nothing to interrupt
    for path in final_files(work / "out"):
        readable(path)
    rc, _, err = dvao(*argv)
    assert rc == 0, err
    for path in final_files(work / "out"):
        readable(path)


def test_a_killed_ao_reruns_to_the_same_volume(work, dvao, monkeypatch):
    argv = _commands(work)["ao"]
    (work / "out").mkdir()
    assert dvao(*argv)[0] == 0
    from dvao.volume import read_volume

    reference = read_volume(work / "out" / "ao.nrrd").data
    monkeypatch.setattr(atomic_module, "os", KillAtCommit(2))  # the volume lands, the sidecar not
    with pytest.raises(Killed):
        dvao(*argv)
    monkeypatch.setattr(atomic_module, "os", os)
    assert dvao(*argv)[0] == 0
    np.testing.assert_array_equal(read_volume(work / "out" / "ao.nrrd").data, reference)


def test_a_kill_between_an_ao_volume_and_its_sidecar_never_pairs_it_with_another_runs_record(
    work, dvao, monkeypatch
):
    argv = _commands(work)["ao"]
    (work / "out").mkdir()
    assert dvao(*argv, "--method", "mc-4")[0] == 0
    sidecar = work / "out" / "ao.nrrd.json"
    assert json.loads(sidecar.read_text())["method"] == "mc-4"
    monkeypatch.setattr(atomic_module, "os", KillAtCommit(2))  # the volume lands, the sidecar not
    with pytest.raises(Killed):
        dvao(*argv, "--method", "mc-8")
    monkeypatch.setattr(atomic_module, "os", os)
    from dvao.volume import read_volume

    read_volume(work / "out" / "ao.nrrd")  # the mc-8 volume, whole
    assert not sidecar.exists()  # no record rather than mc-4's
    monkeypatch.setattr(atomic_module, "os", KillAtCommit(1))  # the volume does not land
    with pytest.raises(Killed):
        dvao(*argv, "--method", "mc-4")
    monkeypatch.setattr(atomic_module, "os", os)
    assert dvao(*argv, "--method", "mc-4")[0] == 0
    assert json.loads(sidecar.read_text())["method"] == "mc-4"
