"""``dvao info``: through ``dvao.cli.main.main`` and, for the error paths, as a real process."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from dvao.cli.main import main
from dvao.volume import Volume
from dvao.volume.io import write_volume


def _two_material_volume(tmp_path) -> str:
    """Data 0..400 with two materials near 100 and 300: normalised peaks at 0.25 and 0.75."""
    rng = np.random.default_rng(0)
    data = np.zeros((20, 30, 40), dtype=np.float32)  # air at 0 (ignored by the peak finder)
    flat = data.reshape(-1)
    n = flat.size
    flat[: n // 3] = rng.normal(100.0, 6.0, n // 3)
    flat[n // 3 : n // 2] = rng.normal(300.0, 6.0, n // 2 - n // 3)
    flat[-1] = 400.0
    path = tmp_path / "two.nrrd"
    write_volume(Volume(data, spacing=(2.0, 1.0, 0.5), origin=(5.0, 6.0, 7.0)), path)
    return str(path)


def test_info_json(tmp_path, capsys):
    path = _two_material_volume(tmp_path)
    assert main(["info", path, "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["shape"] == [20, 30, 40]
    assert info["spacing"] == [2.0, 1.0, 0.5]
    assert info["dtype"] == "float32"
    assert info["min"] == 0.0
    assert info["max"] == 400.0
    assert info["origin"] == [5.0, 6.0, 7.0]
    assert info["direction"] == [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    assert info["format"] == "nrrd"
    peaks = info["peaks"]
    assert 1 <= len(peaks) <= 8
    low, high = info["min"], info["max"]
    top = sorted(peaks[:2], key=lambda p: p["position"])
    for peak, centre in zip(top, (100.0, 300.0)):
        assert peak["value"] == pytest.approx(centre, abs=3.0)
        assert peak["position"] == pytest.approx((centre - low) / (high - low), abs=0.01)
        assert peak["persistence"] > 0


def test_info_peaks_follow_the_window(tmp_path, capsys):
    path = _two_material_volume(tmp_path)
    assert main(["info", path, "--json", "--window", "0", "800", "--peaks", "2"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["normalization"] == {"rule": "window", "low": 0.0, "high": 800.0}
    assert len(info["peaks"]) == 2
    positions = sorted(p["position"] for p in info["peaks"])
    np.testing.assert_allclose(positions, [100 / 800, 300 / 800], atol=0.005)
    np.testing.assert_allclose(sorted(p["value"] for p in info["peaks"]), [100, 300], atol=4)


def test_info_human_output(tmp_path, capsys):
    path = _two_material_volume(tmp_path)
    assert main(["info", path]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    labels = [ln.split()[0] for ln in lines if ln and not ln.startswith(" ")]
    for label in ("shape", "spacing", "dtype", "range", "origin", "direction", "modality", "peaks"):
        assert label in labels
    assert "[z, y, x] = [20, 30, 40]" in out
    assert "(dz, dy, dx) = (2, 1, 0.5) mm" in out
    # values start in one column
    starts = {
        len(ln) - len(ln[len(ln.split()[0]) :].lstrip())
        for ln in lines
        if ln and not ln.startswith(" ")
    }
    assert len(starts) == 1


def test_info_npz_key(tmp_path, capsys):
    np.savez(
        tmp_path / "m.npz",
        ct=np.arange(24, dtype=np.int16).reshape(2, 3, 4),
        seg=np.zeros((2, 3, 4), np.uint8),
    )
    assert main(["info", str(tmp_path / "m.npz"), "--npz-key", "ct", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert (info["dtype"], info["min"], info["max"]) == ("int16", 0.0, 23.0)
    assert main(["info", f"{tmp_path / 'm.npz'}:seg", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["dtype"] == "uint8"


def test_info_errors_in_process(tmp_path, capsys):
    assert main(["info", str(tmp_path / "missing.nii.gz")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dvao: error: ") and err.count("\n") == 1


def test_volume_args_helpers(tmp_path):
    import argparse

    from dvao.cli._volume_args import add_volume_arguments, volume_from_args

    parser = argparse.ArgumentParser()
    parser.add_argument("volume")
    add_volume_arguments(parser)
    np.savez(
        tmp_path / "m.npz",
        ct=np.arange(24, dtype=np.int16).reshape(2, 3, 4) - 4,
        seg=np.zeros((2, 3, 4), np.uint8),
    )
    args = parser.parse_args([str(tmp_path / "m.npz"), "--npz-key", "ct", "--window", "0", "10"])
    v = volume_from_args(args, args.volume)
    expected = np.clip((np.arange(24).reshape(2, 3, 4) - 4) / 10.0, 0, 1)
    np.testing.assert_allclose(v.data, expected, atol=1e-7)
    assert v.meta["normalization"] == {"rule": "window", "low": 0.0, "high": 10.0}
    assert v.meta["value_range"] == (-4.0, 19.0)
    plain = volume_from_args(
        parser.parse_args([f"{tmp_path / 'm.npz'}:ct"]), f"{tmp_path / 'm.npz'}:ct"
    )
    assert plain.meta["normalization"]["rule"] == "minmax"
    assert (plain.data.min(), plain.data.max()) == (0.0, 1.0)


def _run(*args):
    return subprocess.run(
        [sys.executable, "-m", "dvao.cli.main", "info", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize(
    "name, payload",
    [
        ("missing.nii.gz", None),
        ("corrupt.nii.gz", b"\x1f\x8b\x08\x00garbage"),
        (
            "corrupt.mha",
            b"ObjectType = Image\nNDims = 3\nDimSize = 4 4 4\nElementType = MET_FLOAT\n"
            b"ElementDataFile = LOCAL\n" + b"\x00" * 40,
        ),
    ],
)
def test_cli_error_is_one_line_and_status_2(tmp_path, name, payload):
    path = tmp_path / name
    if payload is not None:
        path.write_bytes(payload)
    result = _run(str(path))
    assert result.returncode == 2
    assert result.stdout == ""
    assert result.stderr.startswith("dvao: error: ")
    assert result.stderr.count("\n") == 1, result.stderr
