"""``train(..., init=MODEL)``: a new run starts from an exported model's weights."""

import pytest

from dvao.errors import DvaoError
from dvao.models.folder import load_model
from dvao.nn import ModelConfig
from dvao.train.config import TrainConfig
from dvao.train.paper import train

TINY = ModelConfig(filters=4, max_filters=8, size=16)


def cfg(data, **kw):
    base = dict(data=str(data), steps=4, val_every=4, checkpoint_every=4, threads=1, val_items=2)
    return TrainConfig(**{**base, **kw})


def max_difference(a, b):
    sa, sb = a.state_dict(), b.state_dict()
    assert sa.keys() == sb.keys()
    return max(float((sa[k].float() - sb[k].float()).abs().max()) for k in sa)


def test_a_run_starts_from_the_given_models_weights(synthetic_data, tmp_path):
    first = tmp_path / "first"
    train(TINY, cfg(synthetic_data), first, progress=False)
    start, _, _ = load_model(first)
    # One step at a vanishing learning rate keeps the weights where they started: a run with
    # --init sits on the first run's weights, a fresh run with another seed does not.
    tiny_lr = dict(steps=1, val_every=1, lr=1e-12, seed=1)
    cont = tmp_path / "cont"
    train(TINY, cfg(synthetic_data, init=str(first), **tiny_lr), cont, progress=False)
    fresh = tmp_path / "fresh"
    train(TINY, cfg(synthetic_data, **tiny_lr), fresh, progress=False)
    assert max_difference(load_model(cont)[0], start) < 1e-6
    assert max_difference(load_model(fresh)[0], start) > 1e-2


def test_init_refuses_another_architecture_and_a_denoiser(synthetic_data, tmp_path):
    first = tmp_path / "first"
    train(TINY, cfg(synthetic_data, steps=1, val_every=1), first, progress=False)
    other = ModelConfig(filters=2, max_filters=8, size=16)
    with pytest.raises(DvaoError, match="differs from the run's"):
        train(other, cfg(synthetic_data, init=str(first)), tmp_path / "b", progress=False)
    with pytest.raises(
        DvaoError, match="an AO-denoiser model; dvao train --init .* needs a model of the paper"
    ):
        train(TINY, cfg(synthetic_data, init="denoiser"), tmp_path / "c", progress=False)
    with pytest.raises(DvaoError, match="no such model"):
        train(
            TINY, cfg(synthetic_data, init=str(tmp_path / "nope")), tmp_path / "d", progress=False
        )
    assert not any((tmp_path / name).exists() for name in "bcd")  # refused before any write


def test_head_bias_mean_starts_at_the_training_splits_mean_ao(synthetic_data, tmp_path):
    import json
    import math

    import numpy as np

    from dvao.data.item import read_item

    run = tmp_path / "mean"
    tiny_lr = dict(steps=1, val_every=1, lr=1e-12)
    train(TINY, cfg(synthetic_data, head_bias="mean", **tiny_lr), run, progress=False)
    names = json.loads((run / "config.json").read_text())["split"]["train"]
    level = np.mean([read_item(synthetic_data / f"{n}.safetensors").ao.mean() for n in names])
    bias = load_model(run)[0].head.bias.item()
    assert bias == pytest.approx(math.log(level / (1 - level)), abs=1e-5)
    plain = tmp_path / "plain"
    train(TINY, cfg(synthetic_data, **tiny_lr), plain, progress=False)
    assert abs(load_model(plain)[0].head.bias.item() - bias) > 1e-3
    with pytest.raises(DvaoError, match="head_bias and init"):
        cfg(synthetic_data, head_bias="mean", init=str(run))
    with pytest.raises(DvaoError, match="head_bias must be one of"):
        cfg(synthetic_data, head_bias="zero")
