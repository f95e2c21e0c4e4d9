"""Ground-truth AO: the fast kernel against the plain oracle, and the spec's analytic checks."""

from __future__ import annotations

import numpy as np
import pytest

from dvao.ao import AOSettings, Cancelled, monte_carlo_ao, plain_monte_carlo_ao, ray_geometry
from dvao.errors import DvaoError

TEXELS = 4096


def random_lut(rng: np.random.Generator, knots: int = 9, top: float = 0.6) -> np.ndarray:
    """A random piecewise-linear opacity table (some zero stretches, some steep ramps)."""
    xs = np.sort(np.concatenate([[0.0, 1.0], rng.random(knots - 2)]))
    ys = rng.random(knots) * top
    ys[rng.random(knots) < 0.3] = 0.0
    return np.interp(np.linspace(0, 1, TEXELS), xs, ys).astype(np.float32)


@pytest.mark.parametrize(
    "spacing", [(1.0, 1.0, 1.0), (2.5, 1.4, 1.4), (3.0, 0.84, 0.84), (0.7, 1.3, 1.0)]
)
def test_fast_kernel_matches_plain_oracle(rng, spacing):
    vol = rng.random((13, 11, 10)).astype(np.float32)
    # Smooth a bit so the TF picks coherent structures, then keep [0, 1].
    vol = (vol + np.roll(vol, 1, 0) + np.roll(vol, 1, 2)) / 3
    lut = random_lut(rng)
    st = AOSettings(rays=128, ray_length_factor=0.6)
    fast = monte_carlo_ao(vol, lut, spacing, st)
    plain = plain_monte_carlo_ao(vol, lut, spacing, st)
    assert fast.dtype == np.float32 and fast.shape == vol.shape
    assert np.abs(fast - plain).max() <= 1e-4
    assert 0.0 < fast.min() < fast.max() < 1.0  # the case is not trivial


def test_fast_matches_oracle_with_overrides_and_random_directions(rng):
    vol = rng.random((9, 12, 8)).astype(np.float32)
    lut = random_lut(rng, top=0.9)
    st = AOSettings(rays=160, step=0.8, offset=0.9, directions="random", seed=7, early_stop=0.95)
    kw = dict(unit=0.6, diagonal=30.0)
    fast = monte_carlo_ao(vol, lut, (1.2, 0.9, 1.5), st, **kw)
    plain = plain_monte_carlo_ao(vol, lut, (1.2, 0.9, 1.5), st, **kw)
    assert np.abs(fast - plain).max() <= 1e-4
    assert ray_geometry(vol.shape, (1.2, 0.9, 1.5), st, **kw).samples == 7  # ceil(0.1 · 50 / 0.8)


def test_rotated_fibonacci_set_is_the_plain_set_turned(rng):
    from dvao.ao import fibonacci_directions, ray_directions

    plain = fibonacci_directions(64)
    turned = ray_directions(AOSettings(rays=64, directions="rotated", seed=5))
    # A rotation keeps every angle between two directions, and each direction's length.
    assert np.allclose(turned @ turned.T, plain @ plain.T, atol=1e-12)
    assert np.allclose(np.linalg.norm(turned, axis=1), 1.0)
    assert np.abs(turned - plain).max() > 0.1  # turned indeed
    again = ray_directions(AOSettings(rays=64, directions="rotated", seed=5))
    other = ray_directions(AOSettings(rays=64, directions="rotated", seed=6))
    assert np.array_equal(turned, again) and np.abs(turned - other).max() > 0.1
    # The fast kernel marches the turned set as the oracle does.
    vol = rng.random((9, 10, 11)).astype(np.float32)
    lut = random_lut(rng, top=0.9)
    st = AOSettings(rays=24, step=0.8, directions="rotated", seed=5)
    fast = monte_carlo_ao(vol, lut, (1.0, 1.1, 0.9), st)
    assert np.abs(fast - plain_monte_carlo_ao(vol, lut, (1.0, 1.1, 0.9), st)).max() <= 1e-4
    with pytest.raises(DvaoError, match="needs an explicit seed"):
        AOSettings(directions="rotated")


def test_oracle_casts_a_direction_set_per_voxel(rng):
    """``direction_sets=(sets, which)``: each voxel's AO is the one its own set gives (the fast
    kernel marching that set for the whole grid), and bad sets or indices are refused."""
    from dvao.ao import ray_directions

    vol = rng.random((8, 9, 10)).astype(np.float32)
    lut = random_lut(rng, top=0.9)
    st = AOSettings(rays=12, step=0.8)
    seeds = (3, 8, 11)
    sets = np.stack([ray_directions(st.replace(directions="rotated", seed=s)) for s in seeds])
    which = rng.integers(0, 3, vol.shape)
    mixed = plain_monte_carlo_ao(vol, lut, (1.0, 1.2, 0.9), st, direction_sets=(sets, which))
    for r, s in enumerate(seeds):
        whole = monte_carlo_ao(vol, lut, (1.0, 1.2, 0.9), st.replace(directions="rotated", seed=s))
        assert np.abs(mixed - whole)[which == r].max() <= 1e-5
        assert np.abs(mixed - whole)[which != r].max() > 1e-3  # the other voxels differ
    one = plain_monte_carlo_ao(vol, lut, (1.0, 1.2, 0.9), st)
    same = plain_monte_carlo_ao(
        vol, lut, (1.0, 1.2, 0.9), st, direction_sets=(ray_directions(st)[None], 0 * which)
    )
    assert np.array_equal(one, same)  # one set for every voxel: the plain oracle, bit for bit
    for bad, match in [
        ((sets[:, :5], which), "direction sets must be"),
        ((sets, which[:, :4]), "which must be integers of shape"),
        ((sets, which + 1), "which must index"),
    ]:
        with pytest.raises(DvaoError, match=match):
            plain_monte_carlo_ao(vol, lut, (1.0, 1.2, 0.9), st, direction_sets=bad)


def test_empty_volume_is_unoccluded(rng):
    vol = rng.random((8, 9, 10)).astype(np.float32)
    ao = monte_carlo_ao(vol, np.zeros(TEXELS, np.float32), (1.0, 2.0, 1.0), AOSettings(rays=64))
    assert np.all(ao == 1.0)


def test_deep_inside_opaque_solid_is_black():
    vol = np.ones((24, 24, 24), np.float32)
    lut = np.linspace(0, 1, TEXELS).astype(np.float32)  # α(1) = 1
    ao = monte_carlo_ao(vol, lut, (1, 1, 1), AOSettings(rays=64, ray_length_factor=0.2))
    # Voxels whose every first sample (1.5 units out) lies inside the box see α = 1 at once.
    assert np.all(ao[3:-3, 3:-3, 3:-3] == 0.0)


def test_beside_a_flat_opaque_half_space_is_half_lit():
    # Opaque slab filling z < 40 of a 64-deep box; look at a voxel just above its face.
    vol = np.zeros((64, 48, 48), np.float32)
    vol[:40] = 1.0
    lut = np.linspace(0, 1, TEXELS).astype(np.float32)
    st = AOSettings(rays=512, ray_length_factor=0.15)
    ao = monte_carlo_ao(vol, lut, (1, 1, 1), st)
    # Voxel 41's centre is 1.5 above the face; the first sample is 1.5 out, so downward rays
    # that reach the solid see α ≈ 1. Half the sphere points down, up rays see nothing.
    a = float(ao[41, 24, 24])
    assert 0.47 <= a <= 0.56
    assert float(ao[60, 24, 24]) == pytest.approx(1.0)


def test_cancel_raises_between_slabs(rng):
    vol = rng.random((6, 6, 6)).astype(np.float32)
    calls = []

    def cancel() -> bool:
        calls.append(1)
        return True

    with pytest.raises(Cancelled):
        monte_carlo_ao(vol, random_lut(rng), (1, 1, 1), AOSettings(rays=8), cancel=cancel)
    assert calls and not issubclass(Cancelled, DvaoError)


@pytest.mark.parametrize(
    "bad",
    [
        lambda v, lut: (v[0], lut),  # 2D
        lambda v, lut: (np.where(v > 0.5, np.nan, v), lut),
        lambda v, lut: (v * 3, lut),  # not normalised
        lambda v, lut: (v, lut[:1]),
        lambda v, lut: (v, lut * 2),
    ],
)
def test_bad_input_is_refused(rng, bad):
    vol = rng.random((5, 5, 5)).astype(np.float32)
    v, lut = bad(vol, random_lut(rng))
    with pytest.raises(DvaoError):
        monte_carlo_ao(v, lut, (1, 1, 1), AOSettings(rays=4))


def test_settings_are_validated_and_recorded():
    with pytest.raises(DvaoError):
        AOSettings(rays=0)
    with pytest.raises(DvaoError):
        AOSettings(directions="random")  # no seed
    with pytest.raises(DvaoError):
        AOSettings(step=-1.0)
    st = AOSettings(rays=32, seed=3, directions="random")
    assert AOSettings.from_dict(st.to_dict()) == st


def test_empty_space_and_stopped_ray_skipping_is_exact(rng):
    # Opaque-ish balls in air: most blocks are transparent (skipped), rays inside balls stop.
    z, y, x = np.mgrid[:20, :18, :40]
    vol = np.zeros((20, 18, 40), np.float32)
    for c in rng.random((5, 3)) * (20, 18, 40):
        r = np.sqrt((z - c[0]) ** 2 + (y - c[1]) ** 2 + (x - c[2]) ** 2)
        vol = np.maximum(vol, np.clip(4.0 - r, 0, 1) * 0.9)
    lut = np.interp(np.linspace(0, 1, TEXELS), [0, 0.2, 0.5, 1], [0, 0, 0.8, 1]).astype(np.float32)
    st = AOSettings(rays=128, ray_length_factor=0.3)
    fast = monte_carlo_ao(vol, lut, (1.0, 1.0, 1.0), st)
    plain = plain_monte_carlo_ao(vol, lut, (1.0, 1.0, 1.0), st)
    assert np.abs(fast - plain).max() <= 1e-4
    assert fast.min() < 0.2 and fast.max() == 1.0


def test_simd_tile_step_equals_portable_lane_loop(rng):
    """The AVX-512 paired-gather tile step and the lane-by-lane fallback agree bit for bit."""
    from numba import njit

    from dvao.ao import _simd

    if not _simd.HAS_AVX512:
        pytest.skip("CPU without AVX-512: only the portable step is compiled for this host")
    rows, width = _simd.ROWS, 48

    def runner(tile_step):
        @njit
        def run(vp, lut, occ, dark, es):
            volume = _simd.TileVolume(vp, lut, 70, 70 * 9)
            state = _simd.TileState(occ, dark, width, es)
            masks = np.zeros(6, np.int64)
            for n in range(6):  # six consecutive samples through the same tile, as the marcher does
                weights = np.float32(0.1 * n), np.float32(0.7), np.float32(0.35)
                sample = _simd.TileSample(
                    60 + 3 * n, *weights, np.float32(1 - n / 6), 19, 30, 0b1011
                )
                masks[n] = tile_step(volume, state, sample, 16)
            return masks

        return run

    run, run_portable = runner(_simd.tile_step_spread), runner(_simd.portable_tile_step_spread)

    vp = rng.random(70 * 9 * 3).astype(np.float32)
    lut = rng.random(4096).astype(np.float32) * 0.6
    occ = rng.random(rows * width).astype(np.float32) * 0.995
    state = [(occ.copy(), np.zeros_like(occ)) for _ in range(2)]
    m1 = run(vp, lut, *state[0], np.float32(0.99))
    m2 = run_portable(vp, lut, *state[1], np.float32(0.99))
    assert np.array_equal(m1, m2)
    assert np.array_equal(state[0][0], state[1][0]) and np.array_equal(state[0][1], state[1][1])
    # Only lanes 19…29 of rows 0, 1 and 3 may change; row 2 is off.
    changed = (state[0][0] != occ).reshape(rows, width)
    assert changed[[0, 1, 3]][:, 19:30].any() and not changed[2].any()
    assert not changed[:, :19].any() and not changed[:, 30:].any()
    assert m1[0] != 0 and (m1[0] >> 32) & 0xFFFF == 0  # row 2's bits stay clear


@pytest.mark.parametrize("shape", [(5, 1, 37), (3, 6, 50), (4, 9, 17)])
def test_fast_kernel_matches_oracle_on_ragged_tiles(rng, shape):
    """Rows not a multiple of the tile height, x not a multiple of 16 lanes, a single row."""
    vol = rng.random(shape).astype(np.float32)
    lut = random_lut(rng, top=0.8)
    st = AOSettings(rays=96, ray_length_factor=0.5)
    for spacing in ((1.0, 1.0, 1.0), (1.7, 0.6, 1.1)):
        fast = monte_carlo_ao(vol, lut, spacing, st)
        plain = plain_monte_carlo_ao(vol, lut, spacing, st)
        assert np.abs(fast - plain).max() <= 1e-4


def test_portable_path_matches_oracle_end_to_end(tmp_path):
    """The whole marcher compiled without AVX-512 (as on such hosts) against the plain oracle."""
    import os
    import subprocess
    import sys

    code = (
        "import numpy as np\n"
        "from dvao.ao import _simd, AOSettings, monte_carlo_ao, local_ambient_occlusion, plain_monte_carlo_ao\n"
        "assert not _simd.HAS_AVX512\n"
        "rng = np.random.default_rng(5)\n"
        "v = rng.random((6, 7, 21)).astype(np.float32)\n"
        "lut = np.interp(np.linspace(0, 1, 4096), [0, .3, .6, 1], [0, .5, 0, .9]).astype(np.float32)\n"
        "st = AOSettings(rays=40, ray_length_factor=0.5)\n"
        "d = np.abs(monte_carlo_ao(v, lut, (1.2, 1, 0.8), st) - plain_monte_carlo_ao(v, lut, (1.2, 1, 0.8), st))\n"
        "assert d.max() <= 1e-4, d.max()\n"
        "a = local_ambient_occlusion(v, lut, (1, 1, 1), st)\n"
        "assert 0 < a.min() and a.max() <= 1\n"
        "print('ok')\n"
    )
    env = dict(os.environ, DVAO_NO_AVX512="1", NUMBA_CACHE_DIR=str(tmp_path))
    res = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip() == "ok"


def test_opaque_cells_and_tile_windows_against_brute_force(rng):
    from dvao.ao.numba_backend import ROWS, opaque_bits, tile_cells

    vp = np.pad(rng.random((5, 7, 9)).astype(np.float32), 1)
    lut = np.zeros(TEXELS, np.float32)
    lut[1800:2300] = 0.5  # only intensities near 0.44 … 0.56 are visible
    bits = opaque_bits(vp, lut)
    # brute force: a cell is opaque if the TF is non-zero anywhere in its min…max (± a texel)
    want = np.zeros_like(bits)
    for idx in np.ndindex(*bits.shape):
        block = vp[idx[0] : idx[0] + 2, idx[1] : idx[1] + 2, idx[2] : idx[2] + 2]
        t0 = max(int(np.floor(block.min() * 4095)) - 1, 0)
        t1 = min(int(np.floor(block.max() * 4095)) + 2, 4095)
        want[idx] = lut[t0 : t1 + 1].max() > 0
    assert np.array_equal(bits, want) and 0 < bits.mean() < 1
    cells = np.concatenate(
        [np.zeros(bits.shape[:2] + (1,), np.int64), np.cumsum(bits, axis=2)], axis=2
    )
    w = tile_cells(bits).reshape(bits.shape[0], bits.shape[1] + 2 * ROWS, bits.shape[2] + 1)
    for jy in range(-ROWS, bits.shape[1]):
        rows = [r for r in range(jy, jy + ROWS) if 0 <= r < bits.shape[1]]
        expect = cells[:, rows].sum(1) if rows else 0
        assert np.array_equal(w[:, jy + ROWS], expect + np.zeros_like(w[:, 0]))


def test_peak_memory_stays_within_the_estimate(rng):
    """Working memory (numpy allocations) of one run stays under the estimate, ~4 volumes at 64³."""
    import tracemalloc

    from dvao.ao.numba_backend import estimate_bytes

    lut = random_lut(rng)
    st = AOSettings(rays=16, ray_length_factor=0.3)
    monte_carlo_ao(rng.random((8, 8, 8)).astype(np.float32), lut, (1, 1, 1), st)  # compile first
    for shape in ((12, 20, 30), (64, 64, 64)):
        vol = rng.random(shape).astype(np.float32)
        tracemalloc.start()
        try:
            monte_carlo_ao(vol, lut, (1, 1, 1), st)
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        samples = ray_geometry(shape, (1, 1, 1), st).samples
        assert peak + vol.nbytes <= estimate_bytes(shape, st.rays, samples)
    assert peak <= 4.5 * vol.nbytes
