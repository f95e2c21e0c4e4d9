"""Each strategy can fit one sample: the loss falls by ≥ 90 % (16³, F = 4)."""

from __future__ import annotations

import pytest
import torch
from nn_inputs import inputs_for, sample_inputs

from dvao.metrics import loss_by_name
from dvao.nn import ModelConfig, build_model

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def overfit(injection: str, steps: int) -> tuple[float, float]:
    torch.manual_seed(0)
    model = build_model(ModelConfig(injection=injection, filters=4, max_filters=16, size=16))
    x = sample_inputs(16, seed=3)
    # a target with structure: smooth in space and depending on the opacity
    target = (1.0 - 0.8 * torch.nn.functional.avg_pool3d(x["opacity"], 5, 1, 2)).clamp(0, 1)
    loss_fn = loss_by_name("dssim2d+mse")
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    first = last = None
    for _ in range(steps):
        opt.zero_grad()
        loss = loss_fn(model(**inputs_for(model, x)), target)
        loss.backward()
        opt.step()
        last = loss.item()
        first = last if first is None else first
    return first, last


def test_overfit_preclassified():
    first, last = overfit("preclassified", 150)
    assert last < 0.1 * first


@pytest.mark.slow
@pytest.mark.parametrize(
    "injection",
    [
        "global-concat",
        "latent-concat-texture",
        "latent-concat-points",
        "adain-texture",
        "adain-points",
    ],
)
def test_overfit_each_strategy(injection):
    first, last = overfit(injection, 300)
    assert last < 0.1 * first
