"""Golden images of tiny scenes (regression), and PNG output.

Regenerate the goldens after an intended change with ``DVAO_UPDATE_GOLDEN=1 pytest
tests/render/test_render_golden.py`` and look at them. On a mismatch the rendered image is written
to ``test-artifacts/render/``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from dvao.errors import DvaoError
from dvao.render import Camera, RenderSettings, read_png, render, save_png, to_uint8
from dvao.tf import TransferFunction

GOLDEN = Path(__file__).parent / "golden"
ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts" / "render"


def _sphere(n=16):
    """A soft-edged sphere with a denser core, intensity in [0, 1]."""
    z, y, x = (np.mgrid[0:n, 0:n, 0:n] + 0.5) / n - 0.5
    r = np.sqrt(x**2 + y**2 + z**2)
    return np.clip(1.2 - 2.4 * r, 0, 1).astype(np.float32)


def _ao(n=8):
    """AO darkening towards −z, on a coarser grid."""
    z = (np.arange(n) + 0.5) / n
    return np.broadcast_to((0.3 + 0.7 * z)[:, None, None], (n, n, n)).astype(np.float32)


TF = TransferFunction(
    [[0, 0], [0.3, 0], [0.45, 0.5], [0.6, 0.05], [0.8, 0.9], [1, 1]],
    [[0, 0.9, 0.4, 0.2], [0.5, 0.9, 0.8, 0.5], [1, 1, 1, 0.9]],
)

SCENES = {
    "sphere_shaded": dict(
        camera=Camera(azimuth=30, elevation=20, zoom=0.7),
        ao=False,
        settings=RenderSettings(width=64, height=64, background=(0.1, 0.1, 0.15)),
    ),
    "sphere_shaded_ao": dict(
        camera=Camera(azimuth=30, elevation=20, zoom=0.7),
        ao=True,
        settings=RenderSettings(width=64, height=64, background=(0.1, 0.1, 0.15)),
    ),
    "sphere_unshaded_ao_ortho": dict(
        camera=Camera(azimuth=-60, elevation=-10, zoom=0.7, projection="orthographic"),
        ao=True,
        settings=RenderSettings(
            width=64,
            height=48,
            shading=False,
            ao_strength=0.8,
            light=(1, 0, 1),
            background=(1, 1, 1),
        ),
    ),
}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_golden_image(name):
    scene = SCENES[name]
    image = render(
        _sphere(),
        (1, 1, 1),
        TF,
        ao=_ao() if scene["ao"] else None,
        camera=scene["camera"],
        settings=scene["settings"],
    )
    path = GOLDEN / f"{name}.png"
    if os.environ.get("DVAO_UPDATE_GOLDEN"):
        save_png(image, path)
    golden = read_png(path)
    diff = np.abs(to_uint8(image).astype(int) - np.round(golden * 255).astype(int))
    if diff.max() > 2 or diff.mean() > 0.05:
        save_png(image, ARTIFACTS / f"{name}.png")
        pytest.fail(
            f"{name}: max diff {diff.max()}/255, mean {diff.mean():.3f}/255; "
            f"rendered image written to {ARTIFACTS / (name + '.png')}"
        )


def test_golden_images_differ_where_ao_is_applied():
    a = read_png(GOLDEN / "sphere_shaded.png")
    b = read_png(GOLDEN / "sphere_shaded_ao.png")
    assert (b <= a + 1 / 255).all() and (a - b).max() > 0.1  # AO only darkens


def test_png_round_trip_is_exact_in_8_bits(tmp_path, rng):
    image = rng.random((5, 7, 3)).astype(np.float32)
    save_png(image, tmp_path / "a.png")
    back = read_png(tmp_path / "a.png")
    assert back.shape == (5, 7, 3)
    np.testing.assert_array_equal(np.round(back * 255).astype(np.uint8), to_uint8(image))
    assert np.abs(back - image).max() <= 0.5 / 255 + 1e-6
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png"]  # no temporary left behind


@pytest.mark.parametrize("bad", [np.zeros((4, 4)), np.zeros((4, 4, 2)), np.full((2, 2, 3), np.nan)])
def test_save_png_refuses_bad_images(tmp_path, bad):
    with pytest.raises(DvaoError):
        save_png(bad, tmp_path / "x.png")
    assert not list(tmp_path.iterdir())


def test_read_png_refuses_garbage(tmp_path):
    (tmp_path / "x.png").write_bytes(b"not a png")
    with pytest.raises(DvaoError):
        read_png(tmp_path / "x.png")


def test_save_png_never_writes_a_png_under_another_name(tmp_path):
    volume = tmp_path / "hydrogen.vti"
    volume.write_bytes(b"<VTKFile a volume/>")
    with pytest.raises(DvaoError, match=r"\.png"):
        save_png(np.zeros((4, 4, 3), np.float32), volume)
    assert volume.read_bytes() == b"<VTKFile a volume/>"
    folder = tmp_path / "shots.png"
    folder.mkdir()
    with pytest.raises(DvaoError, match="folder"):
        save_png(np.zeros((4, 4, 3), np.float32), folder)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hydrogen.vti", "shots.png"]


def test_save_png_on_a_full_disk_keeps_the_old_image(full_disk):
    target = full_disk.path / "image.png"
    save_png(np.zeros((8, 8, 3), np.float32), target)
    before = target.read_bytes()
    full_disk.fill(leave=2_000)
    noise = np.random.default_rng(0).random((200, 200, 3)).astype(np.float32)  # ~120 KB of PNG
    with pytest.raises(DvaoError, match="cannot write"):
        save_png(noise, target)
    assert target.read_bytes() == before
