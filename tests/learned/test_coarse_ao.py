"""The AO on a coarser grid (``coarsen``): the denoiser or Monte Carlo on the grid F times
coarser, read back on the volume's own. Bricks give the one-piece values, the rays keep the
volume's units (so the level is the native AO's), and what cannot run that way is refused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dvao.ao import GROUND_TRUTH, monte_carlo_ao
from dvao.ao.coarse import block_mean, upsample
from dvao.cli.main import main
from dvao.errors import DvaoError
from dvao.infer import ambient_occlusion
from dvao.infer.denoiser import _denoiser
from dvao.tf import TEXELS, TransferFunction, lookup
from dvao.volume import Volume, normalize, read_volume, write_volume

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TF = TransferFunction([(0.0, 0.0), (0.45, 0.0), (0.6, 0.5), (1.0, 0.8)], [])


def _volume(shape=(96, 80, 72)) -> Volume:
    """Smooth shells and a ball: structure at several scales, nothing one voxel thin."""
    z, y, x = np.mgrid[: shape[0], : shape[1], : shape[2]].astype(np.float32)
    r = np.sqrt((z - shape[0] / 2) ** 2 + (y - shape[1] / 2) ** 2 + (x - shape[2] / 2) ** 2)
    data = np.cos(r / 4.0) * np.exp(-r / 40.0) + 0.3 * np.sin(x / 9.0) * np.cos(z / 11.0)
    return normalize(Volume(data, spacing=(1.0, 1.1, 0.9)))


def test_the_learned_ao_in_bricks_equals_one_piece():
    v = _volume((192, 96, 96))  # a 96 × 48 × 48 network grid
    one = ambient_occlusion(v, TF, "dvao", coarsen=2).ao
    bricked = ambient_occlusion(v, TF, "dvao", coarsen=2, brick=56)
    assert bricked.record["coarsen"] == 2 and bricked.ao.shape == v.shape
    assert np.abs(bricked.ao - one).max() <= 1e-3


def test_the_learned_ao_is_the_network_on_the_averaged_grid_read_back():
    """What ``coarsen`` means, written out: the network on the block means' opacity with the
    hint marched 2× coarser in the volume's units, its AO read back trilinearly."""
    from dvao.ao.coarse import march_coarse

    v = _volume()
    net = _denoiser("default", "cpu", "float32")
    lut = TF.lookup_table(TEXELS)
    settings = GROUND_TRUTH.replace(rays=net.hint_rays, step=net.hint_step)
    hint = march_coarse(lambda a, b: v.data[a:b], v.shape, lut, v.spacing, settings, 2)
    small = net.network(lookup(lut, block_mean(v.data, 2)), hint)
    expected = upsample(small, 2, v.shape)
    got = ambient_occlusion(v, TF, "dvao", coarsen=2).ao
    assert np.abs(got - expected).max() <= 1e-5


def test_monte_carlo_on_the_coarser_grid_keeps_the_native_level():
    """Rays in the volume's units: MC-128 marched 2× coarser has the native MC-128's level (mean
    AO over the visible voxels within 0.01; measured 0.002), where treating the averaged grid as
    a scan of its own, in its own units, is brighter by more than 0.05 (measured 0.11)."""
    v = _volume()
    lut = TF.lookup_table(TEXELS)
    native = monte_carlo_ao(v.data, lut, v.spacing, GROUND_TRUTH.replace(rays=128))
    coarse = ambient_occlusion(v, TF, "mc-128", coarsen=2)
    assert coarse.record["coarsen"] == 2 and coarse.ao.shape == v.shape
    seen = lookup(lut, v.data) > 0
    own = monte_carlo_ao(
        block_mean(v.data, 2),
        lut,
        tuple(s * 2 for s in v.spacing),
        GROUND_TRUTH.replace(rays=128),
    )
    assert abs(float((coarse.ao - native)[seen].mean())) < 0.01
    assert float((upsample(own, 2, v.shape) - native)[seen].mean()) > 0.05


@pytest.mark.parametrize(
    ("method", "kwargs", "message"),
    [
        ("lao", {}, "own grid only"),
        ("mc-16+filter", {}, "own grid only"),
        ("dvao", {"confidence": True}, "own grid"),
        ("dvao:denoiser-large", {"coarsen": 4}, "coarsen by 2 at most"),
        ("dvao", {"coarsen": 3}, "coarsening must be one of"),
    ],
)
def test_what_cannot_run_on_a_coarser_grid_is_refused(method, kwargs, message):
    v = _volume((24, 24, 24))
    with pytest.raises(DvaoError, match=message):
        ambient_occlusion(v, TF, method, **({"coarsen": 2} | kwargs))


def test_cli_coarsen_writes_the_volumes_grid_also_into_zarr(tmp_path, capsys):
    v = _volume((40, 36, 32))
    src, out = tmp_path / "v.npy", tmp_path / "ao.npy"
    write_volume(v, src)
    base = ["ao", str(src), "--tf", "ramp", "--method", "dvao", "--coarsen", "2", "--json"]
    assert main([*base, "-o", str(out), "--no-progress"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["coarsen"] == 2 and np.load(out).shape == v.shape
    assert main([*base, "-o", str(tmp_path / "ao.zarr"), "--no-progress"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["coarsen"] == 2 and record["format"] == "OME-Zarr 0.4"
    ao = read_volume(tmp_path / "ao.zarr")
    assert ao.shape == v.shape
    np.testing.assert_allclose(ao.data, np.load(out), rtol=0, atol=1e-6)


@pytest.mark.parametrize(
    ("shape", "factor"), [((45, 37, 29), 2), ((64, 64, 64), 4), ((33, 70, 17), 2)]
)
def test_the_fast_read_back_gives_numpys_bits(shape, factor, monkeypatch):
    """The numba read-back (large boxes) against the NumPy passes (small boxes), forced both
    ways on the same boxes: the same float32 values to the bit."""
    from dvao.ao import coarse

    c = np.random.default_rng(0).random(coarse.coarse_shape(shape, factor), dtype=np.float32)
    for box in (None, (slice(3, 20), slice(0, 30), slice(5, 17))):
        monkeypatch.setattr(coarse, "FAST_UPSAMPLE", 1)
        fast = upsample(c, factor, shape, box)
        monkeypatch.setattr(coarse, "FAST_UPSAMPLE", 1 << 62)
        np.testing.assert_array_equal(fast, upsample(c, factor, shape, box))


def test_progress_on_a_coarser_grid_counts_the_read_back():
    """The meter's total holds the hint, the bricks and the read-back: its last steps are the
    read-back's parts, one by one, and it reaches the total only with the last of them."""
    from dvao.ao.coarse import READBACK_SLICES
    from dvao.infer.denoiser import READBACK_NS

    v = _volume((96, 40, 32))
    heard = []
    ambient_occlusion(v, TF, "dvao", coarsen=2, progress=lambda d, t: heard.append((d, t)))
    (total,) = {t for _, t in heard}
    done = [d for d, _ in heard]
    assert done == sorted(done) and done[-1] == total
    part = max(1, round(READBACK_SLICES * 40 * 32 * READBACK_NS * 1e-6))
    parts = -(-96 // READBACK_SLICES)
    steps = sorted(set(done))
    assert steps[-parts - 1 :] == [total - k * part for k in range(parts, -1, -1)]
