"""Synthetic phantoms: their geometry is what they claim, they repeat by seed, bad sizes refused."""

from __future__ import annotations

import numpy as np
import pytest

from dvao.cli.main import main
from dvao.errors import DvaoError
from dvao.volume import load_volume
from dvao.volume.phantoms import PHANTOMS, material_mask, phantom


def _principal_residual(mask: np.ndarray, keep: int) -> float:
    """Largest distance of the material voxels from the best-fit subspace of ``keep`` principal
    directions through their centroid (a line: 1, a plane: 2)."""
    pts = np.argwhere(mask).astype(np.float64)
    pts -= pts.mean(0)
    _, _, vt = np.linalg.svd(pts, full_matrices=False)
    off = pts - (pts @ vt[:keep].T) @ vt[:keep]
    return float(np.sqrt((off**2).sum(1)).max())


@pytest.mark.parametrize("thickness", [2.0, 3.0, 4.0])
def test_one_rod_lies_within_its_radius_of_a_line(thickness):
    """The fitted axis is within a tenth of a voxel of the true one (least squares on voxels):
    the material's farthest voxel is its radius away, to 0.1 voxel."""
    mask = material_mask("rods", 48, count=1, thickness=thickness, seed=4)
    assert mask.sum() > 48  # a rod crosses the cube
    assert abs(_principal_residual(mask, 1) - thickness / 2) <= 0.1


@pytest.mark.parametrize("thickness", [2.0, 3.0, 4.0])
def test_one_plate_lies_within_half_its_thickness_of_a_plane(thickness):
    mask = material_mask("plates", 48, count=1, thickness=thickness, seed=1)
    assert mask.sum() > 48 * 48 / 2
    assert abs(_principal_residual(mask, 2) - thickness / 2) <= 0.1


def test_foam_has_the_asked_porosity_to_the_voxel():
    mask = material_mask("foam", 40, porosity=0.7, seed=2)
    assert abs(int(mask.sum()) - round(0.3 * 40**3)) == 0


def test_lattice_struts_run_along_the_three_axes():
    mask = material_mask("lattice", 48, thickness=2.0)
    # every strut is a whole line of the cube: a column of material along some axis
    for axis in range(3):
        assert mask.all(axis=axis).any()
    assert 0.02 < mask.mean() < 0.5


@pytest.mark.parametrize("kind", PHANTOMS)
def test_a_phantom_repeats_by_seed_and_is_the_mask_when_neither_blurred_nor_noisy(kind):
    a = phantom(kind, 32, seed=3)
    assert np.array_equal(a.data, phantom(kind, 32, seed=3).data)
    other = material_mask(kind, 32, seed=4)
    assert not np.array_equal(material_mask(kind, 32, seed=3), other)  # the geometry is drawn
    plain = phantom(kind, 32, seed=3, blur=0.0, noise=0.0)
    assert np.array_equal(plain.data, material_mask(kind, 32, seed=3).astype(np.float32))
    assert plain.data.dtype == np.float32 and plain.spacing == (1.0, 1.0, 1.0)


@pytest.mark.parametrize(
    ("kw", "word"),
    [
        ({"kind": "cubes"}, "unknown phantom"),
        ({"size": 8}, "size"),
        ({"size": 4096}, "size"),
        ({"thickness": float("nan")}, "thickness"),
        ({"porosity": 1.0}, "porosity"),
    ],
)
def test_bad_phantom_arguments_are_refused_in_one_line(kw, word):
    args = {"kind": "rods", "size": 32, **kw}
    with pytest.raises(DvaoError, match=word):
        material_mask(args.pop("kind"), args.pop("size"), **args)


def test_the_command_writes_loadable_volumes_once(tmp_path, capsys):
    out = tmp_path / "ph"
    assert main(["denoiser", "phantoms", str(out), "--kinds", "rods", "foam", "--size", "24"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "foam-24-p0.6-s0.npz",
        "foam-24-p0.6-s1.npz",
        "rods-24-t2-s0.npz",
        "rods-24-t2-s1.npz",
    ]
    assert "4 phantoms written" in capsys.readouterr().out
    v = load_volume(out / "rods-24-t2-s0.npz")
    assert v.shape == (24, 24, 24)
    assert main(["denoiser", "phantoms", str(out), "--kinds", "rods", "foam", "--size", "24"]) == 0
    assert "0 phantoms written" in capsys.readouterr().out
    assert main(["denoiser", "phantoms", str(out), "--size", "8"]) != 0
