"""`dvao denoiser train` refuses every bad setting in one line with exit 2 before any work."""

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


def test_init_takes_a_shipped_name_and_a_run_folder_is_a_model(tmp_path, capsys):
    """``--init denoiser`` (a shipped name) starts from that model, and ``dvao:RUN`` of a
    denoiser run folder reads its best model, as ``RUN/best`` does."""
    from dvao.data.denoise import GridPlan, build_items
    from dvao.infer import ambient_occlusion
    from dvao.models import resolve_model, shipped_model_dir
    from dvao.samples import SAMPLE_VOLUME
    from dvao.tf import preset
    from dvao.volume import load_volume

    build_items([SAMPLE_VOLUME], tmp_path / "items", (GridPlan(24, 24, 2),), log=lambda *a: None)
    args = ["denoiser", "train", str(tmp_path / "items"), str(tmp_path / "items")]
    common = ["--steps", "2", "--eval-every", "2", "--patch", "16", "--threads", "1"]
    model = ["--hint-rays", "16", "--hint-step", "1"]
    assert main([*args, str(tmp_path / "run"), "--init", "denoiser", *common, *model]) == 0
    capsys.readouterr()
    rc = main([*args, str(tmp_path / "run2"), "--init", "paper", *common, *model])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "needs an AO-denoiser model" in err[0], err
    assert not (tmp_path / "run2").exists()
    assert resolve_model(tmp_path / "run") == tmp_path / "run" / "best"
    assert resolve_model("denoiser") == shipped_model_dir("denoiser")
    v = load_volume(SAMPLE_VOLUME)
    ao = ambient_occlusion(v, preset("ramp"), f"dvao:{tmp_path / 'run'}", brick=256).ao
    assert ao.shape == v.shape
