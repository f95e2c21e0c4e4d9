"""Validation volumes are for scoring only: every command that takes volumes or items for training
refuses the pinned validation set's volumes (by content, so a renamed copy too) in one line."""

from __future__ import annotations

import shutil

import pytest

from dvao.cli.main import main
from dvao.data.build import build_dataset
from dvao.data.build_item import BuildConfig
from dvao.data.pinned import VALIDATION_FILE, check_training_sources
from dvao.errors import DvaoError
from dvao.samples import SAMPLE_VOLUME

pytestmark = pytest.mark.skipif(
    not VALIDATION_FILE.exists(), reason="a checkout without the pinned validation set"
)
CEMENT = SAMPLE_VOLUME.with_name("cement_128x128x128.tif")  # a pinned volume, shipped as sample


def _one_line_refusal(capsys, *args) -> str:
    rc = main([str(a) for a in args])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "pinned validation set" in err[0], err
    return err[0]


@pytest.fixture
def renamed(tmp_path):
    copy = tmp_path / "my_scan.tif"
    shutil.copy(CEMENT, copy)
    return copy


def test_dataset_build_refuses_a_validation_volume_also_renamed(tmp_path, renamed, capsys):
    for volume in (CEMENT, renamed):
        out = tmp_path / f"ds-{volume.stem}"
        line = _one_line_refusal(capsys, "dataset", "build", volume, "--out", out, "--size", "12")
        assert "cement" in line
        assert not list(out.glob("*.safetensors")) if out.exists() else True


def test_denoiser_items_refuses_a_validation_volume(tmp_path, renamed, capsys):
    _one_line_refusal(capsys, "denoiser", "items", tmp_path / "items", renamed)
    assert not (tmp_path / "items").exists()


def test_train_refuses_a_dataset_that_holds_a_validation_volume(tmp_path, capsys):
    # Built as a test set is (the only way such items come to be), then offered for training.
    config = BuildConfig(size=16, rays=8)
    build_dataset([CEMENT], tmp_path / "ds", config, 2, progress=False, for_training=False)
    _one_line_refusal(capsys, "train", "--data", tmp_path / "ds", "--out", tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_other_volumes_pass(tmp_path):
    check_training_sources([("a scan of mine", "0" * 64)])
    with pytest.raises(DvaoError, match="pinned"):
        check_training_sources(
            [("x", "2f7b87cc9d0262b180ec48d31edae3aa90307795e46b8ba63aa6afd84894a674")]
        )
