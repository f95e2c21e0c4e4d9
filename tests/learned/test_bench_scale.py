"""`dvao bench scale` on a small grid: a row per method with seconds, peak memory and quality,
and no output onto an input."""

from __future__ import annotations

import json

from dvao.cli.main import main
from dvao.samples import SAMPLE_VOLUME


def test_scale_rows_and_refusals(tmp_path, capsys):
    args = ["bench", "scale", str(SAMPLE_VOLUME), "--tf", "ramp", "--work", str(tmp_path / "w")]
    out = tmp_path / "scale.json"
    rc = main(
        [*args, "--grid", "24", "--methods", "mc-4", "--repeats", "1"]
        + ["--ground-truth", "24", "--cache", str(tmp_path / "gt"), "--json", str(out)]
    )
    assert rc == 0, capsys.readouterr().err
    (row,) = json.loads(out.read_text())["rows"]
    assert row["grid"] == 24 and row["method"] == "mc-4" and row["repeats"] == 1
    assert 0 < row["seconds_median"] and 0.05 < row["peak_gib"] < 4  # a real process's VmHWM
    assert 0 < row["ssim2d"] < 1  # 4 rays against the 512-ray ground truth
    capsys.readouterr()
    copy = tmp_path / "v.tif"
    copy.write_bytes(SAMPLE_VOLUME.read_bytes())
    rc = main(["bench", "scale", str(copy), "--tf", "ramp", "--json", str(copy)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "input" in err[0], err
    assert copy.read_bytes() == SAMPLE_VOLUME.read_bytes()
