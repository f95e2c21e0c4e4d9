import json

import torch
from safetensors import safe_open

from dvao.models.folder import load_model, model_info
from dvao.nn import ModelConfig
from dvao.nn.precision import resolve_precision
from dvao.train.config import TrainConfig
from dvao.train.export import add_evaluation, export_model
from dvao.train.paper import train


def test_export_half_precision_with_curves_and_info(synthetic_data, tmp_path):
    run = tmp_path / "run"
    cfg = ModelConfig(filters=4, max_filters=8, size=16)
    train(
        cfg,
        TrainConfig(data=str(synthetic_data), steps=6, val_every=3, threads=1),
        run,
        progress=False,
    )
    out = export_model(run, tmp_path / "model")
    with safe_open(str(out / "model.safetensors"), framework="pt") as f:
        assert all(f.get_tensor(k).dtype == torch.float16 for k in f.keys())
    assert (out / "curves.png").stat().st_size > 1000
    rows = (out / "curves.csv").read_text().splitlines()
    assert len(rows) == 1 + 6 and rows[3].count(",") == 8
    add_evaluation(
        out,
        {
            "summary": {"model": {"ssim2d": 0.5, "ssim3d": 0.4, "mse": 0.01, "ms": 3.0}},
            "items": 2,
            "items_from": "test",
            "threads": 1,
        },
    )
    info = model_info(out)
    assert info["config"] == cfg.to_dict() and info["weights_dtype"] == "float16"
    assert info["training"]["steps"] == 6 and info["validation"]["model"]["ssim2d"] == 0.5
    # the exported model says what arithmetic trained it
    assert info["training"]["precision"] == resolve_precision("auto", "cpu")
    model, config, meta = load_model(out)
    best, _, _ = load_model(run)
    for (k, a), (_, b) in zip(best.state_dict().items(), model.state_dict().items()):
        assert torch.allclose(a, b, rtol=1e-3, atol=1e-4), k
    doc = json.loads((out / "config.json").read_text())
    assert (
        doc["meta"]["run"]["split"]["val"]
        == json.loads((run / "config.json").read_text())["split"]["val"]
    )
