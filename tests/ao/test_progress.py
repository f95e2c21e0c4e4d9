"""An AO function's ``progress`` may be a callable ``progress(done, total)``: it hears the
kernel's own chunks, from 0 to the total, and does not change the result."""

from __future__ import annotations

import numpy as np
import pytest

from dvao.ao import GROUND_TRUTH, LAO_PRESETS, local_ambient_occlusion, monte_carlo_ao


@pytest.fixture(scope="module")
def volume():
    rng = np.random.default_rng(4)
    return rng.random((20, 70, 18), np.float32)  # enough rows for several chunks


LUT = np.linspace(0.0, 0.6, 256, dtype=np.float32)


@pytest.mark.parametrize(
    ("fn", "settings", "device"),
    [
        (monte_carlo_ao, GROUND_TRUTH.replace(rays=16), "cpu"),
        (local_ambient_occlusion, LAO_PRESETS["lao-16"], "cpu"),
        (monte_carlo_ao, GROUND_TRUTH.replace(rays=16), "torch-cpu"),
    ],
)
def test_a_progress_callable_hears_every_chunk_and_changes_nothing(volume, fn, settings, device):
    calls = []
    got = fn(
        volume,
        LUT,
        (1.0, 1.0, 1.0),
        settings,
        device=device,
        progress=lambda d, t: calls.append((d, t)),
    )
    want = fn(volume, LUT, (1.0, 1.0, 1.0), settings, device=device)
    np.testing.assert_array_equal(got, want)
    assert calls[0][0] == 0 and len(calls) >= 2
    totals = {t for _, t in calls}
    assert len(totals) == 1 and calls[-1][0] == totals.pop()  # one total, reached at the end
    done = [d for d, _ in calls]
    assert done == sorted(done)
