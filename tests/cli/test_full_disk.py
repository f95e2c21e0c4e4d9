"""A command whose output does not fit on the disk fails in one line and leaves the file it would
have replaced, and its sidecar, as they were."""

from __future__ import annotations

import numpy as np
import pytest
from cli_cases import assert_one_line_error, snapshot

from dvao.volume import Volume
from dvao.volume.io import write_volume

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.parametrize("ending", [".nii.gz", ".nii", ".nrrd", ".mha"])
def test_dvao_ao_on_a_full_disk_keeps_the_old_output(work, dvao, full_disk, ending):
    z, y, x = np.mgrid[:48, :48, :48]
    data = ((np.sin(x / 3.0) * np.cos(y / 4.0) + z / 48.0) * 1000).astype(np.int16)
    write_volume(Volume(data), work / "big.nrrd")
    out = full_disk.path / f"keep{ending}"
    args = ["ao", work / "big.nrrd", "--tf", work / "tf.json", "-o", out, "--no-progress"]
    rc, _, err = dvao(*args, "--method", "mc-4")
    assert rc == 0, err
    before = snapshot(full_disk.path)
    full_disk.fill(leave=20_000)
    before_filled = {k: v for k, v in snapshot(full_disk.path).items() if k != "filler"}
    assert before_filled == {k: v for k, v in before.items() if k != "filler"}
    rc, _, err = dvao(*args, "--method", "mc-8")
    assert_one_line_error(rc, err, "cannot write")
    after = {k: v for k, v in snapshot(full_disk.path).items() if k != "filler"}
    assert after == before_filled


def _commands():
    from test_outputs_never_replace_inputs import COMMANDS

    return COMMANDS


@pytest.mark.parametrize("command", list(_commands()))
def test_every_writing_command_on_a_full_disk_fails_in_one_line_and_keeps_the_old_output(
    work, dvao, full_disk, command
):
    """Each command of the output-protection catalogue, its output on a full disk."""
    build, _, ext = _commands()[command]
    out = full_disk.path / f"out{ext}"
    rc, _, err = dvao(*build(work, out))
    assert rc == 0, err
    before = snapshot(full_disk.path)
    full_disk.fill(leave=0)
    rc, _, err = dvao(*build(work, out))
    assert_one_line_error(rc, err)
    after = snapshot(full_disk.path)
    assert {k: v for k, v in after.items() if k != "filler"} == {
        k: v for k, v in before.items() if k != "filler"
    }


def test_training_and_item_builds_on_a_full_disk_fail_in_one_line(work, dvao, full_disk):
    """dvao train, denoiser items, denoiser train and denoiser export, their folders on a full
    disk: one line, exit 2, and no file under a final name that does not read back."""
    from cli_cases import make_dataset

    from dvao.data.denoise import GridPlan, build_items, read_item
    from dvao.samples import SAMPLE_VOLUME

    data = make_dataset(work / "ds")
    build_items([SAMPLE_VOLUME], work / "items", (GridPlan(24, 24, 1),), log=lambda *a: None)
    trained = ["denoiser", "train", work / "items", work / "items", work / "run-ok"]
    trained += ["--steps", "2", "--patch", "16", "--eval-every", "1", "--threads", "1"]
    assert dvao(*trained, "--hint-rays", "16", "--hint-step", "1")[0] == 0
    full_disk.fill(leave=0)
    runs = {
        "train": ["train", "--data", data, "--out", full_disk.path / "run", "--steps", "2"],
        "denoiser items": ["denoiser", "items", full_disk.path / "items", SAMPLE_VOLUME],
        "denoiser train": ["denoiser", "train", work / "items", work / "items"]
        + [full_disk.path / "drun", "--steps", "2", "--patch", "16", "--eval-every", "1"]
        + ["--hint-rays", "16", "--hint-step", "1", "--threads", "1"],
        "denoiser export": ["denoiser", "export", work / "run-ok", full_disk.path / "model"],
    }
    for name, argv in runs.items():
        rc, _, err = dvao(*argv)
        assert rc == 2, (name, err)
        assert_one_line_error(rc, err)
    for item in (full_disk.path / "items").glob("*.safetensors"):
        read_item(item)  # nothing broken under a final name
    assert not (full_disk.path / "model").exists()  # the model folder is renamed in only whole
