"""The front door's Monte Carlo and LAO methods: each name means one computation."""

from __future__ import annotations

import numpy as np
import pytest

from dvao.ao import AOSettings, Cancelled, local_ambient_occlusion, monte_carlo_ao
from dvao.errors import DvaoError
from dvao.infer import ambient_occlusion, march_method, parse_method
from dvao.tf.transfer_function import TransferFunction
from dvao.volume.volume import Volume, normalize

TF = TransferFunction([[0.0, 0.0], [0.4, 0.0], [0.7, 0.8], [1.0, 0.8]])


@pytest.fixture
def volume(rng):
    return normalize(Volume(rng.random((8, 9, 10)) * 300 - 100, spacing=(2.0, 1.0, 1.0)))


def test_each_name_is_its_kernel_on_the_lookup_table(volume):
    lut, st = TF.lookup_table(), AOSettings(rays=32)
    mc = monte_carlo_ao(volume.data, lut, volume.spacing, st)
    spread = local_ambient_occlusion(volume.data, lut, volume.spacing, st, light="spread")
    boundary = local_ambient_occlusion(volume.data, lut, volume.spacing, st, light="boundary")
    assert np.array_equal(ambient_occlusion(volume, TF, "mc-32").ao, mc)
    assert np.array_equal(ambient_occlusion(volume, TF, "lao-32").ao, spread)
    # LAO with the light at the ray's end is the ground truth's model with fewer rays: mc-32
    assert parse_method("lao-boundary").name == "mc-32"
    assert np.array_equal(ambient_occlusion(volume, TF, "lao-boundary-32").ao, boundary)
    assert np.array_equal(boundary, mc)
    assert not np.array_equal(spread, mc)


def test_an_item_s_rules_keep_their_step_and_take_the_method_s_rays(volume):
    lut = TF.lookup_table()
    base = AOSettings(rays=512, step=1.0)
    got = march_method(parse_method("mc-8"), volume.data, lut, volume.spacing, base)
    want = monte_carlo_ao(volume.data, lut, volume.spacing, AOSettings(rays=8, step=1.0))
    assert np.array_equal(got, want)
    with pytest.raises(DvaoError, match="learned"):
        march_method(parse_method("dvao"), volume.data, lut, volume.spacing)


def test_unknown_method_is_refused(volume):
    with pytest.raises(DvaoError, match="unknown AO method"):
        ambient_occlusion(volume, TF, "nope")


@pytest.mark.parametrize("name", ["mc-8", "lao-8", "lao-boundary-8"])
def test_every_method_can_be_cancelled_midway(rng, name):
    vol = normalize(Volume(rng.random((40, 16, 16))))
    tf = TransferFunction([[0, 0], [1, 0.5]])
    calls = []

    def cancel() -> bool:
        calls.append(1)
        return len(calls) > 2  # let a couple of slabs run first

    import dvao.ao.numba_backend as mc

    old = mc.SLAB_SAMPLES
    mc.SLAB_SAMPLES = 16 * 16 * 8 * 3  # one z-slice per slab for this small case
    try:
        with pytest.raises(Cancelled):
            ambient_occlusion(vol, tf, name, cancel=cancel)
    finally:
        mc.SLAB_SAMPLES = old
    assert len(calls) == 3


def test_one_loader_for_both_kinds():
    from dvao.models import DENOISER, PAPER, load, model_kind, require_kind, shipped_model_dir
    from dvao.nn.denoiser import AODenoiser

    den, paper = load("default"), load("paper")
    assert den.kind == DENOISER and isinstance(den.network, AODenoiser)
    assert den.config == den.network.config and den.doc["kind"] == DENOISER
    assert paper.kind == PAPER and paper.config.injection == paper.network.injection.name
    assert model_kind(shipped_model_dir("paper")) == PAPER
    assert require_kind("paper", PAPER, "x") == shipped_model_dir("paper")
    with pytest.raises(DvaoError, match="a model of the paper's network; training needs an AO"):
        require_kind("paper", DENOISER, "training")
    with pytest.raises(DvaoError, match="an AO-denoiser model; the predictor needs a model of"):
        load("default", kind=PAPER, use="the predictor")
