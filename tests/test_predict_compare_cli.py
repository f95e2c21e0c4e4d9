"""dvao predict and dvao compare end to end on small volumes, with a small untrained model."""

import json

import numpy as np
import pytest
import torch

from dvao.cli.main import main
from dvao.infer import Predictor
from dvao.models.folder import save_model_dir
from dvao.nn import ModelConfig, build_model
from dvao.tf import TransferFunction
from dvao.tf.formats import write_tf
from dvao.volume import Volume
from dvao.volume.io import load_volume, read_volume, write_volume


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    d = tmp_path_factory.mktemp("case")
    n = 20
    z, y, x = np.mgrid[:n, :n, :n]
    r = np.sqrt((x - 9.5) ** 2 + (y - 11) ** 2 + (z - 8) ** 2)
    data = (np.clip(1 - r / 7, 0, 1) * 1000).astype(np.int16)
    write_volume(Volume(data, spacing=(1.5, 1.0, 1.0), origin=(5, -3, 2)), d / "vol.nrrd")
    write_tf(TransferFunction([[0.0, 0.0], [0.3, 0.0], [0.6, 0.9], [1.0, 0.9]]), d / "tf.json")
    torch.manual_seed(0)
    config = ModelConfig(injection="preclassified", filters=4, max_filters=16, size=16)
    save_model_dir(d / "model", build_model(config), config)
    return d


def test_predict_with_a_transparent_tf_says_the_ao_is_one(case, capsys):
    write_tf(TransferFunction([[0.0, 0.0], [1.0, 0.0]]), case / "clear.json")
    out = case / "clear-ao.npy"
    args = ["predict", str(case / "vol.nrrd"), "--tf", str(case / "clear.json")]
    rc = main([*args, "--model", str(case / "model"), "-o", str(out), "--json"])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    assert report["kind"] == "paper" and report["crop_box"] is None
    assert "every voxel transparent" in report["note"]
    assert (np.load(out) == 1.0).all()


def test_predict_writes_the_prediction_on_the_input_grid(case, capsys):
    out = case / "ao.nii.gz"
    rc = main(
        [
            "predict",
            str(case / "vol.nrrd"),
            "--tf",
            str(case / "tf.json"),
            "--model",
            str(case / "model"),
            "-o",
            str(out),
            "--json",
            "--precision",
            "float32",
        ]
    )
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    assert report["device"] == "cpu" and report["seconds"] > 0
    ao = read_volume(out)
    src = read_volume(case / "vol.nrrd")
    assert ao.shape == src.shape and ao.spacing == pytest.approx(src.spacing)
    assert ao.origin == pytest.approx(src.origin)
    expected = (
        Predictor(case / "model", precision="float32")
        .predict(
            load_volume(case / "vol.nrrd"),
            TransferFunction([[0.0, 0.0], [0.3, 0.0], [0.6, 0.9], [1.0, 0.9]]),
        )
        .ao
    )
    np.testing.assert_allclose(ao.data, expected, atol=1e-6)
    sidecar = json.loads((case / "ao.nii.gz.json").read_text())
    assert sidecar["method"] == "dvao" and sidecar["model_config"]["size"] == 16


def test_predict_bad_input_is_one_line(case, capsys):
    rc = main(
        [
            "predict",
            str(case / "missing.nrrd"),
            "--tf",
            str(case / "tf.json"),
            "-o",
            str(case / "x.nrrd"),
        ]
    )
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dvao: error:")


def test_compare_table_and_figure(case, capsys):
    fig = case / "cmp.png"
    table = case / "cmp.json"
    rc = main(
        [
            "compare",
            str(case / "vol.nrrd"),
            "--tf",
            str(case / "tf.json"),
            "--model",
            str(case / "model"),
            "-o",
            str(fig),
            "--size",
            "48",
            "48",
            "--json",
            "--table",
            str(table),
        ]
    )
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    rows = {r["method"]: r for r in report["methods"]}
    assert set(rows) == {"ground truth", "DVAO", "LAO-32"}
    gt = rows["ground truth"]
    assert gt["ssim2d"] == pytest.approx(1.0) and gt["mse"] == 0.0
    # LAO (spread light) is brighter than the ground truth but correlated with it.
    assert 0.0 < rows["LAO-32"]["mse"] < 0.1
    assert fig.stat().st_size > 10_000 and fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads(table.read_text())["methods"] == report["methods"]


def test_compare_without_a_model_says_so(case, capsys, tmp_path):
    rc = main(
        [
            "compare",
            str(case / "vol.nrrd"),
            "--tf",
            str(case / "tf.json"),
            "--model",
            str(tmp_path / "none"),
            "-o",
            str(tmp_path / "c.png"),
            "--size",
            "32",
            "32",
            "--json",
        ]
    )
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    assert [r["method"] for r in report["methods"]] == ["ground truth", "LAO-32"]
    assert any("DVAO skipped" in note for note in report["notes"])
