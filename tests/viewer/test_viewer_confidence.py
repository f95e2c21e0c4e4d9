"""``dvao view --confidence``: the learned AO of the AO grid reports how far to trust it, the
page's events say so, and the auto mode shows MC-64's AO where the learned AO is not trusted."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dvao.infer import AUTO_FALLBACK, ambient_occlusion
from dvao.models import save_denoiser
from dvao.nn.denoiser import AODenoiser, DenoiserConfig
from dvao.tf import TransferFunction
from dvao.viewer import protocol
from dvao.viewer.session import Session, SessionConfig
from dvao.volume import Volume

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TF = TransferFunction([(0.0, 0.0), (0.3, 0.0), (0.6, 0.8), (1.0, 0.9)], [])


@pytest.fixture(scope="module")
def untrained(tmp_path_factory):
    """A denoiser whose output is its hint: its disagreement is 1, above the threshold."""
    torch.manual_seed(0)
    model = AODenoiser(DenoiserConfig(hint_rays=16, hint_step=1.0, filters=(4, 8)))
    return str(save_denoiser(tmp_path_factory.mktemp("m") / "untrained", model, {}))


def _done(session: Session, mode: str) -> dict:
    job = session.jobs.submit(TF, mode, refine=False)
    assert session.jobs.wait_idle(120)
    done = [e for e in session.jobs.events(0)[0] if e["job"] == job and e["state"] == "done"]
    for e in done:
        protocol.validate("AOEvent", e)
    return done[-1]


def _ball() -> Volume:
    z, y, x = np.mgrid[:24, :28, :26].astype(np.float32)
    data = np.clip(1 - np.sqrt((x - 13) ** 2 + (y - 14) ** 2 + (z - 12) ** 2) / 12, 0, 1)
    return Volume(data, spacing=(1.0, 1.0, 1.0))


def test_an_untrusted_learned_ao_says_so_and_auto_shows_monte_carlo(untrained):
    config = SessionConfig(model=untrained, confidence=True, preview_ao=0)
    session = Session(_ball(), "ball", config)
    try:
        e = _done(session, "dvao")
        c = e["confidence"]
        assert c["disagreement"] == pytest.approx(1.0, abs=1e-9) and not c["trusted"]
        assert c["fallback"] is None and "not trusted" in e["message"]
        assert session.auto_method()[0] == "dvao"  # the benchmark's pick at this grid
        e = _done(session, "auto")
        assert e["confidence"]["fallback"] == AUTO_FALLBACK and "shown" in e["message"]
        want = ambient_occlusion(session.ao_volume, TF, AUTO_FALLBACK).ao
        assert np.array_equal(session.jobs.result(e["seq"]), want)
    finally:
        session.close()


def test_without_the_option_nothing_changes(untrained):
    session = Session(_ball(), "ball", SessionConfig(model=untrained, preview_ao=0))
    try:
        e = _done(session, "dvao")
        assert "confidence" not in e and "trusted" not in e["message"]
        want = ambient_occlusion(session.ao_volume, TF, f"dvao:{untrained}").ao
        assert np.array_equal(session.jobs.result(e["seq"]), want)
    finally:
        session.close()
