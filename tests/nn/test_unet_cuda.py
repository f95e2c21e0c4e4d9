"""The network on CUDA: fp16 / bf16 autocast close to float32, cached decode, channels-last."""

from __future__ import annotations

import pytest
import torch
from nn_inputs import inputs_for, sample_inputs

from dvao.nn import ModelConfig, build_model
from dvao.nn.inference import prepare_inputs, prepare_model
from dvao.nn.precision import autocast

pytestmark = [
    pytest.mark.gpu,
    pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU"),
]


@pytest.mark.parametrize("dtype", ["fp16", "bf16"])
@pytest.mark.parametrize("injection", ["preclassified", "global-concat", "adain-texture"])
def test_cuda_mixed_precision_close_to_float32(injection, dtype):
    torch.manual_seed(0)
    model = build_model(ModelConfig(injection=injection, filters=8, max_filters=64, size=32))
    x = inputs_for(model, sample_inputs(32, batch=2))
    with torch.inference_mode():
        ref = prepare_model(model, "cuda")(**prepare_inputs(x, "cuda"))
        fast = prepare_model(model, "cuda", dtype)
        xin = prepare_inputs(x, "cuda", dtype)
        source = fast.injection.encoder_input
        with autocast("cuda", dtype):
            low = fast(**xin)
            enc = fast.encode(**{source: xin[source]})
            again = fast.decode(enc, **{k: xin[k] for k in fast.decode_inputs})
    assert low.device.type == "cuda" and low.dtype == torch.float32
    diff = (low - ref).abs()
    assert float(diff.max()) < 0.03 and float(diff.mean()) < 0.01
    torch.testing.assert_close(again, low, atol=2e-3, rtol=0)
