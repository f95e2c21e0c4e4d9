"""`dvao denoiser train` refuses every bad setting in one line with exit 2 before any work
(issue 27, items 6 and 11)."""

from __future__ import annotations

import pytest

from dvao.cli.main import main


@pytest.mark.parametrize(
    "bad",
    [
        ["--threads", "0"],
        ["--threads", "-1"],
        ["--eval-every", "0"],
        ["--eval-every", "-1"],
        ["--seed", "-1"],
        ["--batch", "0"],
        ["--batch", "-1"],
        ["--patch", "0"],
        ["--patch", "12"],
        ["--steps", "0"],
        ["--steps", "-1"],
        ["--warmup", "-1"],
        ["--lr", "-1"],
        ["--lr", "nan"],
        ["--lr", "inf"],
        ["--lr-final", "nan"],
        ["--mse-weight", "nan"],
        ["--mse-weight", "-1"],
        ["--max-minutes", "-1"],
        ["--max-minutes", "nan"],
    ],
)
def test_a_bad_setting_is_one_line_and_nothing_is_written(tmp_path, capsys, bad):
    (tmp_path / "items").mkdir()
    rc = main(
        [
            "denoiser",
            "train",
            str(tmp_path / "items"),
            str(tmp_path / "items"),
            str(tmp_path / "run"),
            *bad,
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("dvao: error: "), err
    assert "Traceback" not in err[0]
    assert not (tmp_path / "run").exists()


def test_a_patch_larger_than_every_item_is_refused_before_training(tmp_path, capsys):
    from dvao.data.denoise import GridPlan, build_items
    from dvao.samples import SAMPLE_VOLUME

    plan = (GridPlan(24, 24, 1),)
    build_items([SAMPLE_VOLUME], tmp_path / "items", plan, log=lambda *a: None)
    args = ["denoiser", "train", str(tmp_path / "items"), str(tmp_path / "items")]
    rc = main([*args, str(tmp_path / "run"), "--patch", "200", "--hint-rays", "8"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "larger than every item" in err[0], err
