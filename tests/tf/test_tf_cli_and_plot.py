"""``dvao tf`` sub-commands and the TF plot."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from dvao.cli.main import main
from dvao.tf import TransferFunction
from dvao.tf.formats import read_tf
from dvao.tf.plot import plot_tf
from dvao.tf.presets import PRESETS


@pytest.fixture
def volume_npy(tmp_path):
    """A 24³ volume in data units 0…1000 with two materials (at 300 and 700)."""
    z, y, x = np.mgrid[:24, :24, :24]
    r = np.sqrt((x - 12) ** 2 + (y - 12) ** 2 + (z - 12) ** 2)
    data = np.where(r < 5, 700.0, np.where(r < 9, 300.0, 0.0))
    data[0, 0, 0] = 1000.0  # the top of the range
    data += (np.arange(data.size).reshape(data.shape) % 7) * 2.0  # a little spread
    path = tmp_path / "vol.npy"
    np.save(path, data.astype(np.float32))
    return path


def test_random_writes_a_replayable_tf(tmp_path, volume_npy, capsys):
    out1, out2 = tmp_path / "a.json", tmp_path / "b.json"
    assert main(["tf", "random", str(volume_npy), "--seed", "5", "-o", str(out1)]) == 0
    assert "trapezoid" in capsys.readouterr().out
    assert main(["tf", "random", str(volume_npy), "--seed", "5", "-o", str(out2)]) == 0
    assert out1.read_bytes() == out2.read_bytes()
    tf = read_tf(out1)
    assert tf.meta["seed"] == 5 and tf.meta["variant"] == "paper"
    assert tf.data_range == (0.0, 1000.0)  # min-max normalisation of the volume
    centres = [t["center"] for t in tf.meta["trapezoids"]]
    assert all(min(abs(c * 1000 - 306), abs(c * 1000 - 706)) < 30 for c in centres)
    assert (
        main(
            [
                "tf",
                "random",
                str(volume_npy),
                "--seed",
                "5",
                "--variant",
                "authors-code",
                "--window",
                "0",
                "2000",
                "-o",
                str(tmp_path / "c.itf"),
            ]
        )
        == 0
    )
    assert read_tf(tmp_path / "c.itf").opacity_points.max() > 0


def test_random_on_a_constant_volume_is_a_clear_error(tmp_path, capsys):
    path = tmp_path / "flat.npy"
    np.save(path, np.ones((8, 8, 8), np.float32))
    assert main(["tf", "random", str(path), "--seed", "1", "-o", str(tmp_path / "t.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "constant or binary" in err
    assert not (tmp_path / "t.json").exists()


def test_convert_between_formats_and_presets(tmp_path, capsys):
    src = tmp_path / "bone.json"
    assert main(["tf", "convert", "ct-bone", str(src)]) == 0
    assert main(["tf", "convert", str(src), str(tmp_path / "bone.itf")]) == 0
    assert (
        main(
            [
                "tf",
                "convert",
                str(tmp_path / "bone.itf"),
                str(tmp_path / "pv.json"),
                "--format",
                "paraview",
            ]
        )
        == 0
    )
    a, b = read_tf(src), read_tf(tmp_path / "pv.json")
    np.testing.assert_allclose(a.lookup_table(), b.lookup_table(), atol=1e-6)
    assert a.data_range == (-1024.0, 3071.0)
    assert main(["tf", "convert", str(src), str(tmp_path / "x.vp")]) == 2
    assert "only be imported" in capsys.readouterr().err
    assert main(["tf", "convert", "no-such-thing", str(tmp_path / "y.json")]) == 2


def test_show_and_presets(tmp_path, volume_npy, capsys):
    png = tmp_path / "tf.png"
    assert main(["tf", "show", "ct-bone", "--volume", str(volume_npy), "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["tf", "presets", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in rows] == list(PRESETS)


def test_plot_draws_curve_and_colour_bar(tmp_path):
    import matplotlib.image as mpimg

    tf = TransferFunction(
        [[0.0, 0.0], [0.5, 1.0], [1.0, 1.0]], [[0.0, 1.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0]]
    )
    path = tmp_path / "p.png"
    plot_tf(tf, np.random.default_rng(0).random(1000), path=path)
    img = mpimg.imread(path)[..., :3]
    red = (img[..., 0] > 0.9) & (img[..., 1] < 0.2) & (img[..., 2] < 0.2)
    dark = img.sum(-1) < 0.3
    assert red.sum() > 500 and dark.sum() > 500
    assert not list(tmp_path.glob(".p.png.part-*"))


def test_cli_error_is_one_line_via_subprocess(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "dvao.cli.main",
            "tf",
            "convert",
            str(bad),
            str(tmp_path / "o.json"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "malformed JSON" in proc.stderr
