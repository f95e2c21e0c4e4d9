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
