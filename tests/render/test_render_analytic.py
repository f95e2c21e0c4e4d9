"""Known answers: Beer–Lambert through a constant slab, AO identities, determinism."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import ndimage

from dvao.errors import DvaoError
from dvao.render import Camera, RenderSettings, render, render_tensors
from dvao.tf import TransferFunction

COLOR = (1.0, 0.5, 0.25)
BACKGROUND = (0.2, 0.6, 1.0)
HEAD_ON = Camera(azimuth=0, elevation=0, projection="orthographic")  # rays along +y


def _constant_tf(alpha: float) -> TransferFunction:
    return TransferFunction([[0.0, alpha], [1.0, alpha]], [[0.0, *COLOR], [1.0, *COLOR]])


def _slab_pixel(image: np.ndarray) -> np.ndarray:
    h, w, _ = image.shape
    return image[h // 2, w // 2]


@pytest.mark.parametrize("step", [0.5, 0.7, 1.0, 1.3])
@pytest.mark.parametrize("alpha", [0.02, 0.1])
def test_beer_lambert_through_constant_slab(step, alpha):
    # Y = 8 voxels of 2 mm against 1 mm in x and z: the slab is L = 16 world units thick along y.
    vol = np.full((6, 8, 10), 0.5, dtype=np.float32)
    settings = RenderSettings(
        width=9, height=9, step=step, shading=False, early_stop=1.0, background=BACKGROUND
    )
    image = render(vol, (1.0, 2.0, 1.0), _constant_tf(alpha), camera=HEAD_ON, settings=settings)
    n = math.ceil(16.0 / step - 0.5)  # samples at (k + 0.5)·Δ < 16
    trans = (1 - alpha) ** (n * step)  # n samples, each 1 − (1 − α)^(Δ/1)
    want = np.array(COLOR) * (1 - trans) + np.array(BACKGROUND) * trans
    np.testing.assert_allclose(_slab_pixel(image), want, atol=2e-6)
    # Rays beside the box see the background only.
    np.testing.assert_array_equal(image[0, 0], np.float32(BACKGROUND))


def test_early_termination_stops_at_the_threshold():
    vol = np.full((6, 8, 10), 0.5, dtype=np.float32)
    alpha, step = 0.3, 0.5
    settings = RenderSettings(
        width=9, height=9, step=step, shading=False, early_stop=0.9, background=BACKGROUND
    )
    image = render(vol, (1.0, 2.0, 1.0), _constant_tf(alpha), camera=HEAD_ON, settings=settings)
    a = 1 - (1 - alpha) ** step
    m = next(k for k in range(1, 100) if (1 - a) ** k <= 0.1)  # first T ≤ 1 − early_stop
    trans = (1 - a) ** m
    want = np.array(COLOR) * (1 - trans) + np.array(BACKGROUND) * trans
    np.testing.assert_allclose(_slab_pixel(image), want, atol=2e-6)
    assert trans > (1 - alpha) ** 16 * 1.5  # really stopped early


def _scene(rng, shape=(12, 14, 16)):
    v = ndimage.gaussian_filter(rng.random(shape), 1.5)
    vol = ((v - v.min()) / (v.max() - v.min())).astype(np.float32)
    tf = TransferFunction(
        [[0, 0], [0.4, 0], [0.6, 0.7], [1, 0.9]], [[0, 0.9, 0.3, 0.2], [1, 0.9, 0.9, 0.8]]
    )
    return vol, tf


@pytest.mark.parametrize("shading", [True, False])
@pytest.mark.parametrize("ao_shape", [(12, 14, 16), (5, 4, 7)])
def test_ao_one_leaves_image_unchanged(rng, shading, ao_shape):
    vol, tf = _scene(rng)
    cam = Camera(azimuth=30, elevation=25, zoom=0.8)
    st = RenderSettings(width=24, height=20, shading=shading, background=(0.1, 0.2, 0.3))
    plain = render(vol, (1.2, 1, 1), tf, camera=cam, settings=st)
    with_ao = render(
        vol, (1.2, 1, 1), tf, ao=np.ones(ao_shape, np.float32), camera=cam, settings=st
    )
    np.testing.assert_array_equal(with_ao, plain)
    assert np.ptp(plain) > 0.2


def test_ao_strength_zero_leaves_image_unchanged(rng):
    vol, tf = _scene(rng)
    ao = rng.random((6, 7, 8)).astype(np.float32)
    st = RenderSettings(width=16, height=16, ao_strength=0.0)
    cam = Camera(azimuth=-40, elevation=10, zoom=0.8)
    np.testing.assert_array_equal(
        render(vol, (1, 1, 1), tf, ao=ao, camera=cam, settings=st),
        render(vol, (1, 1, 1), tf, camera=cam, settings=st),
    )


def test_ao_zero_full_strength_unshaded_is_black_where_opaque(rng):
    vol, tf = _scene(rng)
    st = RenderSettings(width=24, height=24, shading=False, background=(1.0, 1.0, 1.0))
    image, alpha = render(
        vol,
        (1, 1, 1),
        tf,
        ao=np.zeros((12, 14, 16), np.float32),
        camera=Camera(azimuth=15, elevation=5, zoom=0.8),
        settings=st,
        return_alpha=True,
    )
    # Nothing but the background shows: pixel = (1 − alpha) · white.
    np.testing.assert_allclose(image, np.repeat(1 - alpha[..., None], 3, axis=2), atol=1e-6)
    opaque = alpha >= 0.99
    assert opaque.sum() > 20
    assert image[opaque].max() <= 0.01 + 1e-6


def test_constant_ao_scales_the_unshaded_emission(rng):
    vol, tf = _scene(rng)
    cam = Camera(azimuth=120, elevation=-20, zoom=0.8)
    st = RenderSettings(width=20, height=20, shading=False, ao_strength=0.5)
    plain, alpha = render(vol, (1, 1, 1), tf, camera=cam, settings=st, return_alpha=True)
    dim = render(
        vol, (1, 1, 1), tf, ao=np.full((3, 3, 3), 0.4, np.float32), camera=cam, settings=st
    )
    # Black background: the image is the emission, times AO_s = 1 − 0.5 · (1 − 0.4) = 0.7.
    np.testing.assert_allclose(dim, 0.7 * plain, atol=1e-6)


def test_renders_are_deterministic_and_jitter_is_seeded(rng):
    vol, tf = _scene(rng)
    cam = Camera(azimuth=70, elevation=30, zoom=0.8)
    st = RenderSettings(width=20, height=18)
    a = render(vol, (1, 1, 1), tf, camera=cam, settings=st)
    b = render(vol, (1, 1, 1), tf, camera=cam, settings=st)
    assert a.dtype == np.float32 and a.shape == (18, 20, 3)
    np.testing.assert_array_equal(a, b)
    j1 = render(
        vol, (1, 1, 1), tf, camera=cam, settings=dataclasses.replace(st, jitter=True, seed=3)
    )
    j2 = render(
        vol, (1, 1, 1), tf, camera=cam, settings=dataclasses.replace(st, jitter=True, seed=3)
    )
    j3 = render(
        vol, (1, 1, 1), tf, camera=cam, settings=dataclasses.replace(st, jitter=True, seed=4)
    )
    np.testing.assert_array_equal(j1, j2)
    assert np.abs(j1 - j3).max() > 1e-3
    assert np.abs(j1 - a).mean() < 0.02  # jitter moves samples, not the picture


def test_chunking_does_not_change_the_image(rng):
    vol, tf = _scene(rng)
    cam = Camera(azimuth=-100, elevation=40, zoom=0.8)
    st = RenderSettings(width=17, height=13)
    a = render(vol, (1, 1, 1), tf, camera=cam, settings=st)
    b = render(
        vol,
        (1, 1, 1),
        tf,
        camera=cam,
        settings=dataclasses.replace(st, chunk_rays=7, block_steps=3),
    )
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_dtype_follows_the_input(rng):
    torch = pytest.importorskip("torch")
    vol, tf = _scene(rng)
    cam = Camera(azimuth=10, elevation=10, zoom=0.8)
    st = RenderSettings(width=12, height=12)
    rgb32, _ = render_tensors(torch.from_numpy(vol), (1, 1, 1), tf, camera=cam, settings=st)
    rgb64, _ = render_tensors(
        torch.from_numpy(vol.astype(np.float64)), (1, 1, 1), tf, camera=cam, settings=st
    )
    assert rgb32.dtype == torch.float32 and rgb64.dtype == torch.float64
    assert (rgb32.double() - rgb64).abs().max() < 1e-4


@pytest.mark.parametrize(
    "kwargs",
    [
        {"vol": np.zeros((4, 4))},
        {"vol": np.full((4, 4, 4), np.nan)},
        {"vol": np.zeros((1, 4, 4))},
        {"spacing": (1, 0, 1)},
        {"spacing": (1, 1)},
        {"ao": np.full((4, 4, 4), 1.5)},
        {"ao": np.full((4, 4, 4), np.inf)},
        {"ao": np.ones((4, 4))},
        {"tf": "not a tf"},
    ],
)
def test_bad_input_raises_dvao_error(kwargs):
    args = {
        "vol": np.zeros((4, 4, 4), np.float32),
        "spacing": (1, 1, 1),
        "tf": _constant_tf(0.1),
        "ao": None,
        **kwargs,
    }
    with pytest.raises(DvaoError):
        render(
            args["vol"],
            args["spacing"],
            args["tf"],
            ao=args["ao"],
            settings=RenderSettings(width=4, height=4),
        )


@pytest.mark.parametrize(
    "bad",
    [
        {"width": 0},
        {"height": 2.5},
        {"width": 100_000, "height": 100_000},
        {"step": 0},
        {"step": float("nan")},
        {"ao_strength": 1.5},
        {"early_stop": 0},
        {"background": (0, 0)},
        {"background": (0, 0, 2)},
        {"light": (0, 0, 0)},
        {"specular": -1},
    ],
)
def test_bad_settings_raise(bad):
    with pytest.raises(DvaoError):
        RenderSettings(**bad)


@pytest.mark.parametrize(
    "bad", [{"zoom": 0}, {"fov": 180}, {"azimuth": float("inf")}, {"projection": "fisheye"}]
)
def test_bad_camera_raises(bad):
    with pytest.raises(DvaoError):
        Camera(**bad)


def test_absurd_sample_count_is_refused():
    with pytest.raises(DvaoError, match="samples per ray"):
        render(
            np.zeros((4, 4, 4), np.float32),
            (1, 1, 1),
            _constant_tf(0.1),
            settings=RenderSettings(width=2, height=2, step=1e-5),
        )
