"""``dvao ao``: output on the input grid, sidecar record, JSON, refusals (exit 2, one line)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dvao.ao import AOSettings, local_ambient_occlusion, monte_carlo_ao
from dvao.cli.main import main
from dvao.tf.formats import write_tf
from dvao.tf.transfer_function import TransferFunction
from dvao.volume.io import read_volume, write_volume
from dvao.volume.volume import Volume

TF = TransferFunction([[0.0, 0.0], [0.4, 0.0], [0.7, 0.6], [1.0, 0.6]])


@pytest.fixture
def case(tmp_path, rng):
    data = (rng.random((10, 12, 11)) * 1000).astype(np.float32)
    vol = Volume(data, spacing=(2.5, 1.4, 1.4), origin=(3.0, -2.0, 7.5))
    write_volume(vol, tmp_path / "vol.nrrd")
    write_tf(TF, tmp_path / "tf.json")
    return tmp_path, vol


def test_mc_writes_the_kernels_result_on_the_input_grid(case, capsys):
    tmp, vol = case
    rc = main(
        [
            "ao",
            str(tmp / "vol.nrrd"),
            "--tf",
            str(tmp / "tf.json"),
            "-o",
            str(tmp / "ao.nrrd"),
            "--rays",
            "24",
            "--json",
        ]
    )
    assert rc == 0
    record = json.loads(capsys.readouterr().out)
    ao = read_volume(tmp / "ao.nrrd")
    assert ao.shape == vol.shape and ao.spacing == pytest.approx(vol.spacing)
    assert ao.origin == pytest.approx(vol.origin)
    norm = (vol.data - vol.data.min()) / (vol.data.max() - vol.data.min())
    want = monte_carlo_ao(norm, TF.lookup_table(), vol.spacing, AOSettings(rays=24))
    assert np.abs(ao.data - want).max() <= 1e-5
    assert record["rays"] == 24 and record["method"] == "mc-24" and record["device"] == "cpu"
    assert record["backend"] == "numba"
    assert record["seconds"] > 0 and record["samples_per_second"] > 0
    assert (
        json.loads((tmp / "ao.nrrd.json").read_text())["settings"] == AOSettings(rays=24).to_dict()
    )


def test_lao_preset_and_npy_output(case):
    tmp, vol = case
    rc = main(
        [
            "ao",
            str(tmp / "vol.nrrd"),
            "--tf",
            str(tmp / "tf.json"),
            "-o",
            str(tmp / "lao.npy"),
            "--preset",
            "lao-16",
            "--no-progress",
        ]
    )
    assert rc == 0
    got = np.load(tmp / "lao.npy")
    norm = (vol.data - vol.data.min()) / (vol.data.max() - vol.data.min())
    want = local_ambient_occlusion(norm, TF.lookup_table(), vol.spacing, AOSettings(rays=16))
    assert np.abs(got - want).max() <= 1e-5
    assert json.loads((tmp / "lao.npy.json").read_text())["method"].startswith("lao-")


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--rays", "0"], "--rays must be a positive"),
        (["--step", "-1"], "--step must be a positive"),
        (["--preset", "lao-7"], "unknown preset"),
        (["--method", "mc", "--preset", "lao-16"], "use it with --method lao"),
        (["--device", "tpu"], "unknown device"),
        (["--device", "cuda:x"], "unknown device"),
    ],
)
def test_bad_options_fail_with_one_line(case, capsys, extra, message):
    tmp, _ = case
    rc = main(
        [
            "ao",
            str(tmp / "vol.nrrd"),
            "--tf",
            str(tmp / "tf.json"),
            "-o",
            str(tmp / "x.npy"),
            *extra,
        ]
    )
    err = capsys.readouterr().err
    assert rc == 2 and message in err and err.count("\n") == 1
    assert not (tmp / "x.npy").exists()


def test_transparent_tf_is_refused_unless_allowed(case, capsys):
    tmp, vol = case
    write_tf(TransferFunction([[0.0, 0.0], [1.0, 0.0]]), tmp / "clear.json")
    args = [
        "ao",
        str(tmp / "vol.nrrd"),
        "--tf",
        str(tmp / "clear.json"),
        "-o",
        str(tmp / "one.npy"),
    ]
    assert main(args) == 2 and "AO = 1 everywhere" in capsys.readouterr().err
    assert main([*args, "--allow-transparent"]) == 0
    assert np.all(np.load(tmp / "one.npy") == 1.0)


def test_working_set_beyond_memory_is_refused(case, capsys, monkeypatch):
    tmp, _ = case
    import dvao.cli.ao as cli_ao

    monkeypatch.setattr(cli_ao, "available_memory", lambda: 1000)
    rc = main(["ao", str(tmp / "vol.nrrd"), "--tf", str(tmp / "tf.json"), "-o", str(tmp / "x.npy")])
    assert rc == 2 and "GiB are available" in capsys.readouterr().err


def test_a_tiny_step_is_refused_with_its_cost_before_any_work(tmp_path, capsys):
    from dvao.cli.main import main

    np.save(tmp_path / "v.npy", np.random.default_rng(0).random((128, 128, 128), np.float32))
    out = tmp_path / "ao.npy"
    rc = main(["ao", str(tmp_path / "v.npy"), "--tf", "ramp", "--step", "1e-3", "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--allow-slow" in err[0] and "samples" in err[0]
    assert not out.exists()


def test_method_auto_takes_the_benchmarks_pick_and_says_which(tmp_path, capsys):
    from dvao.cli.main import main
    from dvao.infer import choose_method

    np.save(tmp_path / "v.npy", np.random.default_rng(0).random((20, 24, 16), np.float32))
    out = tmp_path / "ao.npy"
    assert main(["ao", str(tmp_path / "v.npy"), "--tf", "ramp", "--method", "auto", "--json",
                 "-o", str(out)]) == 0  # fmt: skip
    record = json.loads(capsys.readouterr().out)
    name, why = choose_method((20, 24, 16))
    assert record["auto"] == why and record["method"] == name and out.exists()
    rc = main(["ao", str(tmp_path / "v.npy"), "--tf", "ramp", "--method", "auto", "--rays", "8",
               "-o", str(tmp_path / "b.npy")])  # fmt: skip
    assert rc == 2 and "does not apply" in capsys.readouterr().err
