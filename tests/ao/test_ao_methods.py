"""The method registry and the Volume/TransferFunction front door."""

from __future__ import annotations

import numpy as np
import pytest

from dvao.ao import AO_METHODS, AOSettings, Cancelled, ambient_occlusion, monte_carlo_ao
from dvao.errors import DvaoError
from dvao.tf.transfer_function import TransferFunction
from dvao.volume.volume import Volume, normalize


def test_front_door_equals_the_kernel_on_the_lookup_table(rng):
    vol = normalize(Volume(rng.random((8, 9, 10)) * 300 - 100, spacing=(2.0, 1.0, 1.0)))
    tf = TransferFunction([[0.0, 0.0], [0.4, 0.0], [0.7, 0.8], [1.0, 0.8]])
    st = AOSettings(rays=32)
    got = ambient_occlusion(vol, tf, "mc", st)
    want = monte_carlo_ao(vol.data, tf.lookup_table(), vol.spacing, st)
    assert np.array_equal(got, want)
    for name in AO_METHODS:
        ao = ambient_occlusion(vol, tf, name, st)
        assert ao.shape == vol.shape and ao.dtype == np.float32 and 0 <= ao.min() <= ao.max() <= 1


def test_unknown_method_is_refused(rng):
    vol = Volume(rng.random((4, 4, 4)))
    with pytest.raises(DvaoError, match="unknown AO method"):
        ambient_occlusion(vol, TransferFunction([[0, 0], [1, 1]]), "nope")


@pytest.mark.parametrize("name", sorted(AO_METHODS))
def test_every_method_can_be_cancelled_midway(rng, name):
    vol = Volume(rng.random((40, 16, 16)))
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
            ambient_occlusion(vol, tf, name, AOSettings(rays=8), cancel=cancel)
    finally:
        mc.SLAB_SAMPLES = old
    assert len(calls) == 3
