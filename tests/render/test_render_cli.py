"""``dvao render``: end to end through the command line."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from dvao.cli.main import main
from dvao.render import Camera, RenderSettings, read_png, render, to_uint8
from dvao.tf import TransferFunction
from dvao.tf.formats import write_tf
from dvao.volume import Volume
from dvao.volume.io import write_volume

TF = TransferFunction(
    [[0, 0], [0.4, 0], [0.6, 0.7], [1, 0.9]], [[0, 0.9, 0.4, 0.2], [1, 1, 0.9, 0.8]]
)


@pytest.fixture
def files(tmp_path):
    z, y, x = (np.mgrid[0:12, 0:16, 0:16] + 0.5) / np.array([12, 16, 16])[:, None, None, None] - 0.5
    vol = np.clip(1.2 - 2.4 * np.sqrt(x**2 + y**2 + z**2), 0, 1).astype(np.float32) * 100
    write_volume(Volume(vol, spacing=(2.0, 1.5, 1.5)), tmp_path / "vol.nrrd")
    write_tf(TF, tmp_path / "tf.json")
    return tmp_path, vol / 100


def _args(tmp, *extra):
    return [
        "render",
        str(tmp / "vol.nrrd"),
        "--tf",
        str(tmp / "tf.json"),
        "-o",
        str(tmp / "out.png"),
        "--size",
        "24",
        "20",
        "--azimuth",
        "40",
        "--elevation",
        "15",
        "--zoom",
        "0.8",
        *extra,
    ]


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dvao: error: ")
    return err[0]


def test_render_writes_the_same_image_as_the_library(files):
    tmp, vol = files
    assert main(_args(tmp, "--background", "0.1", "0.2", "0.3", "--step", "0.7")) == 0
    image = read_png(tmp / "out.png")
    assert image.shape == (20, 24, 3)
    want = render(
        vol,
        (2.0, 1.5, 1.5),
        TF,
        camera=Camera(azimuth=40, elevation=15, zoom=0.8),
        settings=RenderSettings(width=24, height=20, step=0.7, background=(0.1, 0.2, 0.3)),
    )
    np.testing.assert_array_equal(np.round(image * 255).astype(np.uint8), to_uint8(want))
    from PIL import Image

    with Image.open(tmp / "out.png") as img:
        meta = json.loads(img.text["dvao"])
    assert meta["camera"]["azimuth"] == 40 and meta["settings"]["step"] == 0.7


def test_ao_file_on_a_coarser_grid_of_the_same_box(files, tmp_path):
    tmp, vol = files
    # 6 x 8 x 8 voxels of 4 x 3 x 3 mm cover the volume's 24 x 24 x 24 mm.
    write_volume(
        Volume(np.full((6, 8, 8), 0.5, np.float32), spacing=(4.0, 3.0, 3.0)), tmp / "ao.nrrd"
    )
    assert main(_args(tmp, "--ao", str(tmp / "ao.nrrd"), "--no-shading")) == 0
    dim = read_png(tmp / "out.png")
    assert main(_args(tmp, "--no-shading")) == 0
    plain = read_png(tmp / "out.png")
    # Black background, shading off: AO_s = 0.5 halves every pixel.
    assert np.abs(dim - 0.5 * plain).max() <= 1 / 255 + 1e-6
    assert plain.max() > 0.3


def test_ao_file_must_cover_the_volume_box(files, capsys):
    tmp, _ = files
    write_volume(Volume(np.ones((6, 8, 8), np.float32), spacing=(2.0, 1.5, 1.5)), tmp / "ao.nrrd")
    assert main(_args(tmp, "--ao", str(tmp / "ao.nrrd"))) == 2
    assert "resample it onto the volume's box" in _error_line(capsys)
    assert not (tmp / "out.png").exists()


def test_npy_ao_of_the_volume_shape_is_accepted(files):
    tmp, _ = files
    np.save(tmp / "ao.npy", np.ones((12, 16, 16), np.float32))
    assert main(_args(tmp, "--ao", str(tmp / "ao.npy"))) == 0
    with_ao = read_png(tmp / "out.png")
    assert main(_args(tmp)) == 0
    np.testing.assert_array_equal(with_ao, read_png(tmp / "out.png"))  # AO ≡ 1 changes nothing


@pytest.mark.parametrize(
    "extra,needle",
    [
        (["--ao-strength", "2"], "ao_strength"),
        (["--size", "0", "10"], "width"),
        (["--background", "0", "0", "5"], "background"),
        (["--zoom", "-1"], "zoom"),
        (["--ao-method", "dvao", "--model", "/nonexistent/model"], "model"),
    ],
)
def test_bad_options_give_one_error_line(files, capsys, extra, needle):
    tmp, _ = files
    assert main(_args(tmp, *extra)) == 2
    assert needle in _error_line(capsys)


def test_ao_values_outside_the_unit_range_are_refused(files, capsys):
    tmp, _ = files
    np.save(tmp / "ao.npy", np.full((12, 16, 16), 3.0, np.float32))
    assert main(_args(tmp, "--ao", str(tmp / "ao.npy"))) == 2
    assert "AO values" in _error_line(capsys)


def test_missing_volume_from_a_subprocess(tmp_path):
    write_tf(TF, tmp_path / "tf.json")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "dvao.cli.main",
            "render",
            str(tmp_path / "none.nii"),
            "--tf",
            str(tmp_path / "tf.json"),
            "-o",
            str(tmp_path / "x.png"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "none.nii" in proc.stderr
    assert not (tmp_path / "x.png").exists()


def test_ao_method_lao_renders_with_the_computed_ao(files):
    from dvao.infer import ambient_occlusion
    from dvao.volume.io import load_volume

    tmp, _ = files
    assert main(_args(tmp, "--ao-method", "lao", "--no-shading")) == 0
    with_lao = read_png(tmp / "out.png")
    volume = load_volume(tmp / "vol.nrrd")
    ao = ambient_occlusion(volume, TF, "lao").ao
    want = render(
        volume.data,
        volume.spacing,
        TF,
        ao=ao,
        camera=Camera(azimuth=40, elevation=15, zoom=0.8),
        settings=RenderSettings(width=24, height=20, shading=False),
    )
    np.testing.assert_array_equal(np.round(with_lao * 255).astype(np.uint8), to_uint8(want))
    assert main(_args(tmp, "--no-shading")) == 0
    assert (with_lao <= read_png(tmp / "out.png") + 1 / 255).all()  # AO only darkens
