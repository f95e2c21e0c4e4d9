import numpy as np
import pytest
import torch

from dvao.data.dataset import AODataset, collate
from dvao.errors import DvaoError
from dvao.metrics import ao_metrics
from dvao.models.folder import load_model
from dvao.nn import ModelConfig
from dvao.train.config import TrainConfig
from dvao.train.evaluate import LAO_METHODS, evaluate, format_table
from dvao.train.paper import train


@pytest.fixture
def trained(synthetic_data, tmp_path):
    run = tmp_path / "run"
    train(
        ModelConfig(filters=4, max_filters=8, size=16),
        TrainConfig(data=str(synthetic_data), steps=4, val_every=2, threads=1),
        run,
        progress=False,
    )
    return run


def test_evaluate_scores_the_recorded_validation_items(synthetic_data, trained):
    result = evaluate(trained, synthetic_data, lao=(), precision="float32")
    assert result["items_from"] == "the model's recorded validation split"
    assert result["items"] == 2 and len({r["name"][:4] for r in result["per_item"]}) == 1
    model, _, _ = load_model(trained)
    data = AODataset(synthetic_data, [r["name"] for r in result["per_item"]])
    for i, row in enumerate(result["per_item"]):
        b = collate([data[i]])
        with torch.no_grad():
            pred = model(opacity=b["opacity"])
        want = ao_metrics(pred[0, 0].numpy(), b["ao"][0, 0].numpy())
        for k in ("ssim2d", "ssim3d", "mse"):
            assert row["model"][k] == pytest.approx(want[k], rel=1e-6, abs=1e-9)
    assert result["summary"]["model"]["mse"] == pytest.approx(
        np.mean([r["model"]["mse"] for r in result["per_item"]])
    )
    assert "SSIM-2D" in format_table(result)
    assert evaluate(trained, synthetic_data, split="all", lao=(), precision="float32")["items"] == 6


def test_lao_baselines_are_scored_on_the_same_items(synthetic_data, trained):
    result = evaluate(trained, synthetic_data, lao=("lao-16", "lao-32"), precision="float32")
    for row in result["per_item"]:
        for m in ("lao-16", "lao-32"):
            assert -1 <= row[m]["ssim2d"] <= 1 and row[m]["mse"] >= 0
    assert set(result["summary"]) == {"model", "lao-16", "lao-32"}


def test_boundary_lao_is_the_ground_truth_with_fewer_rays(synthetic_data, trained):
    from dvao.ao import AOSettings, monte_carlo_ao

    result = evaluate(trained, synthetic_data, lao=LAO_METHODS, precision="float32")
    assert set(result["summary"]) == {"model", *LAO_METHODS}
    names = [r["name"] for r in result["per_item"]]
    data = AODataset(synthetic_data, names, cache=False)
    for i, row in enumerate(result["per_item"]):
        b, meta = collate([data[i]]), data.meta(i)
        gt = meta["gt"]
        st = AOSettings(**gt["settings"]).replace(rays=16)
        ao = monte_carlo_ao(
            b["intensity"][0, 0].numpy(),
            b["tf_texture"][0].numpy(),
            tuple(meta["spacing"]),
            st,
            unit=gt["unit_mm"],
            diagonal=gt["diagonal_mm"],
        )
        want = ao_metrics(ao, b["ao"][0, 0].numpy())
        assert row["lao-boundary-16"]["mse"] == pytest.approx(want["mse"], rel=1e-6, abs=1e-12)
        # spread light is never darker than the light at the ray's end
        assert row["lao-16"]["mse"] != row["lao-boundary-16"]["mse"]
    with pytest.raises(DvaoError):
        evaluate(trained, synthetic_data, lao=("lao-16/sideways",), precision="float32")
