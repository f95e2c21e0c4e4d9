"""Learned AO in bricks with a halo: the halo the denoiser needs is exactly its reach, and the
bricked result is the one-piece result."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dvao.errors import DvaoError
from dvao.infer import ambient_occlusion, check_brick
from dvao.nn.denoiser import AODenoiser, DenoiserConfig, shuffle3d, unshuffle3d
from dvao.tf import TransferFunction
from dvao.volume import Volume, normalize
from dvao.volume.bricks import apply_in_bricks, brick_core_for, bricks

pytestmark = pytest.mark.usefixtures("one_torch_thread")

CONFIGS = [
    DenoiserConfig(hint_rays=16),  # the shipped layout
    DenoiserConfig(filters=(8, 16, 32), light_top=True),
    DenoiserConfig(filters=(4, 8, 16), unshuffle=2),
]


def _random_net(config: DenoiserConfig) -> AODenoiser:
    torch.manual_seed(0)
    net = AODenoiser(config).eval()
    for p in net.parameters():
        torch.nn.init.normal_(p, std=0.1)  # every weight non-zero: the gradient shows the reach
    return net


def _gradient_support(net: AODenoiser, lo: int, hi: int, n: int = 112) -> tuple[int, int]:
    """The input voxels along z with a non-zero gradient of the correction at outputs [lo, hi)."""
    r = net.config.unshuffle
    x = torch.rand(1, 2, n, 24, 24, requires_grad=True)
    y = unshuffle3d(x, r) if r > 1 else x
    delta = net._forward_fast(y)
    delta = shuffle3d(delta, r) if r > 1 else delta
    delta[0, 0, lo:hi, 12, 12].sum().backward()
    rows = torch.nonzero(x.grad.abs().sum((0, 1, 3, 4)) > 0).flatten()
    return int(rows.min()), int(rows.max()) + 1


@pytest.mark.parametrize("config", CONFIGS, ids=["shipped", "light-top", "unshuffle"])
def test_the_reach_is_the_support_of_the_gradient(config):
    net = _random_net(config)
    m = net.multiple
    for p in range(6 * m, 7 * m):  # every place of a voxel in its block
        assert net.input_support(p, p + 1) == _gradient_support(net, p, p + 1)
    assert net.input_support(4 * m, 8 * m) == _gradient_support(net, 4 * m, 8 * m)
    low, high = net.brick_halo
    assert (4 * m - low, 8 * m + high) == _gradient_support(net, 4 * m, 8 * m)


def _bricked(net, opacity, hint, core, halo):
    def run(b):
        with torch.inference_mode():
            t = [
                torch.from_numpy(np.ascontiguousarray(a[b.outer_slices]))[None, None]
                for a in (opacity, hint)
            ]
            return net(*t)[0, 0].numpy()

    out = np.full(opacity.shape, np.nan, np.float32)
    return apply_in_bricks(run, bricks(opacity.shape, core, halo, net.multiple), out)


def test_bricks_equal_one_piece_and_a_halo_one_voxel_short_does_not():
    net = _random_net(CONFIGS[0])
    rng = np.random.default_rng(0)
    shape = (85, 21, 19)  # no axis a multiple of the block: the padded far end is covered too
    opacity = rng.random(shape, np.float32)
    hint = (0.5 + 0.5 * rng.random(shape)).astype(np.float32)
    with torch.inference_mode():
        whole = net(torch.from_numpy(opacity)[None, None], torch.from_numpy(hint)[None, None])
    whole = whole[0, 0].numpy()
    halo = max(net.brick_halo)
    core = (16, 24, 8)  # bricks along z and x
    exact = _bricked(net, opacity, hint, core, halo)
    assert np.abs(exact - whole).max() <= 1e-6
    short = _bricked(net, opacity, hint, core, halo - 1)
    assert np.abs(short - whole).max() > 1e-3


def test_brick_layouts_cover_the_volume_once_within_the_budget():
    for shape, budget in [
        ((512, 512, 512), 256**3),
        ((800, 512, 512), 256**3),
        ((160, 64, 64), 80**3),
    ]:
        core = brick_core_for(shape, 31, budget, 8)
        parts = bricks(shape, core, 31, 8)
        hits = np.zeros(shape, np.uint8) if math.prod(shape) < 2**24 else None
        assert all(math.prod(b.outer_shape) <= budget for b in parts)
        assert sum(math.prod(hi - lo for lo, hi in b.core) for b in parts) == math.prod(shape)
        for b in parts:
            assert all(o0 % 8 == 0 and c0 % 8 == 0 for (c0, _), (o0, _) in zip(b.core, b.outer))
            if hits is not None:
                hits[b.core_slices] += 1
        if hits is not None:
            assert (hits == 1).all()
    assert brick_core_for((46, 512, 512), 31, 256**3, 8) == (46, 512, 512)
    with pytest.raises(DvaoError, match="no brick"):
        brick_core_for((512, 512, 512), 31, 40**3, 8)


def test_the_front_door_in_bricks_equals_one_piece():
    z, y, x = np.mgrid[:160, :64, :64].astype(np.float32)
    data = np.sin(z / 7.0) * np.cos(y / 5.0) * np.sin(x / 6.0) + 0.002 * z
    volume = normalize(Volume(data, spacing=(1.0, 1.0, 1.0)))
    tf = TransferFunction([(0.0, 0.0), (0.55, 0.0), (0.75, 0.6), (1.0, 0.9)], [])
    one = ambient_occlusion(volume, tf, "dvao", brick=256).ao
    heard = []
    three = ambient_occlusion(
        volume, tf, "dvao", brick=80, progress=lambda d, t: heard.append((d, t))
    ).ao
    assert one.min() < 0.9  # the TF occludes: the network's correction is at work
    assert np.abs(three - one).max() <= 1e-3
    (total,) = {t for _, t in heard}  # the learned AO reports its work: the hint, three bricks
    assert heard[-1] == (total, total) and len({d for d, _ in heard}) >= 3 * 5


@pytest.mark.parametrize("brick", [0, 8, 5000, 64.0, True])
def test_a_bad_brick_edge_is_refused(brick):
    with pytest.raises(DvaoError, match="brick edge"):
        check_brick(brick)


def test_progress_moves_through_the_network_not_only_between_parts():
    """Progress is reported in estimated work, the hint's slabs and each stage of the network on
    each brick, so it rises through the network's pass (the viewer's bar does not wait at 97 %)
    and ends at its total."""
    z, y, x = np.mgrid[:64, :64, :64].astype(np.float32)
    volume = normalize(Volume(np.sin(z / 7.0) * np.cos(y / 5.0) * np.sin(x / 6.0)))
    tf = TransferFunction([(0.0, 0.0), (0.55, 0.0), (0.75, 0.6), (1.0, 0.9)], [])
    heard = []
    ambient_occlusion(volume, tf, "dvao", progress=lambda d, t: heard.append((d, t)))
    done = [d for d, _ in heard]
    (total,) = {t for _, t in heard}
    assert done == sorted(done) and done[-1] == total
    after_hint = sorted(set(done))[2:]  # 0, the hint's slab, then the network's stages
    assert len(after_hint) >= 5, heard
