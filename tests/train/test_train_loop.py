import json
import os
import signal
import subprocess
import sys
import time

import pytest
import torch
from safetensors.torch import load_file

from dvao.errors import DvaoError
from dvao.models.folder import load_model, save_model_dir
from dvao.nn import ModelConfig
from dvao.nn.precision import resolve_precision
from dvao.train.config import TrainConfig
from dvao.train.paper import train

TINY = ModelConfig(filters=4, max_filters=8, size=16)


def weights(run):
    last = json.loads((run / "last.json").read_text())
    return load_file(str(run / last["checkpoint"] / "model.safetensors"))


def cfg(data, **kw):
    base = dict(data=str(data), steps=8, val_every=4, checkpoint_every=4, threads=1, val_items=2)
    return TrainConfig(**{**base, **kw})


@pytest.mark.isa
def test_resume_is_bit_identical(synthetic_data, tmp_path):
    straight = tmp_path / "straight"
    summary = train(TINY, cfg(synthetic_data), straight, progress=False)
    # the default, auto, is a concrete precision in the run's record
    doc = json.loads((straight / "config.json").read_text())
    assert doc["train"]["precision"] == "auto"
    assert doc["precision_resolved"] == summary["precision"] == resolve_precision("auto", "cpu")
    split = tmp_path / "split"
    train(TINY, cfg(synthetic_data, steps=4), split, progress=False)
    summary = train(TINY, cfg(synthetic_data, steps=8), split, resume=True, progress=False)
    assert summary["steps"] == 8
    a, b = weights(straight), weights(split)
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    logs = [json.loads(line) for line in (split / "log.jsonl").read_text().splitlines()]
    assert [e["step"] for e in logs if "loss" in e] == list(range(1, 9))


@pytest.mark.isa
def test_resume_after_sigkill_matches_straight_run(synthetic_data, tmp_path):
    run = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-m",
        "dvao.cli.main",
        "train",
        "--data",
        str(synthetic_data),
        "--out",
        str(run),
        "--filters",
        "4",
        "--max-filters",
        "8",
        "--steps",
        "1000",
        "--val-every",
        "4",
        "--checkpoint-every",
        "2",
        "--threads",
        "1",
        "--val-items",
        "2",
        "--no-progress",
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not (run / "last.json").exists():
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.05)
        time.sleep(0.3)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    ckpt_step = json.loads((run / "last.json").read_text())["step"]
    target = ckpt_step + 3
    # Resume in-process with the same settings (only --steps changes) and compare with a straight run.
    resumed = train(
        TINY,
        cfg(synthetic_data, steps=target, checkpoint_every=2),
        run,
        resume=True,
        progress=False,
    )
    straight = tmp_path / "straight"
    train(TINY, cfg(synthetic_data, steps=target, checkpoint_every=2), straight, progress=False)
    assert resumed["steps"] == target
    a, b = weights(straight), weights(run)
    for k in a:
        assert torch.equal(a[k], b[k]), k


def test_training_reduces_loss_and_best_model_loads(synthetic_data, tmp_path):
    run = tmp_path / "run"
    # RAdam's rectification warms up slowly, hence the higher learning rate for this short run.
    summary = train(
        TINY,
        cfg(synthetic_data, steps=200, val_every=50, loss="mse", val_items=None, lr=1e-2),
        run,
        progress=False,
    )
    logs = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    vals = [e["val"]["loss"] for e in logs if "val" in e]
    assert len(vals) == 4 and vals[-1] < 0.5 * vals[0]
    model, config, meta = load_model(run)
    assert config == TINY and meta["step"] == summary["best"]["step"]
    doc = json.loads((run / "config.json").read_text())
    assert set(doc["split"]["train_volumes"]).isdisjoint(doc["split"]["val_volumes"])
    assert len(doc["split"]["val_volumes"]) == 1 and len(doc["split"]["train_volumes"]) == 2


def test_model_folder_round_trip_in_half_precision(tmp_path):
    from dvao.nn import build_model

    torch.manual_seed(1)
    model = build_model(TINY)
    save_model_dir(tmp_path / "m", model, TINY, meta={"note": "x"}, dtype=torch.float16)
    loaded, config, meta = load_model(tmp_path / "m" / "model.safetensors")
    assert config == TINY and meta["note"] == "x"
    for (k, a), (_, b) in zip(model.state_dict().items(), loaded.state_dict().items()):
        assert torch.allclose(a, b, rtol=1e-3, atol=1e-4), k
    x = torch.rand(1, 1, 16, 16, 16)
    model.eval()
    with torch.no_grad():
        assert torch.allclose(model(opacity=x), loaded(opacity=x), atol=2e-3)


def test_refuses_a_second_run_in_the_same_folder_and_changed_settings(synthetic_data, tmp_path):
    run = tmp_path / "run"
    train(TINY, cfg(synthetic_data, steps=2, val_every=2), run, progress=False)
    with pytest.raises(DvaoError, match="--resume"):
        train(TINY, cfg(synthetic_data, steps=2, val_every=2), run, progress=False)
    with pytest.raises(DvaoError, match="lr"):
        train(
            TINY,
            cfg(synthetic_data, steps=4, val_every=2, lr=1e-2),
            run,
            resume=True,
            progress=False,
        )


def test_bad_inputs_are_one_line_errors(tmp_path, synthetic_data):
    with pytest.raises(DvaoError):
        TrainConfig(precision="fp8")
    with pytest.raises(DvaoError, match="no such dataset"):
        train(TINY, cfg(tmp_path / "nowhere"), tmp_path / "r", progress=False)
    with pytest.raises(DvaoError, match="expects 32"):
        train(
            ModelConfig(filters=4, max_filters=8, size=32),
            cfg(synthetic_data),
            tmp_path / "r",
            progress=False,
        )
    (tmp_path / "junk.safetensors").write_bytes(b"not a model")
    with pytest.raises(DvaoError, match="not a readable model"):
        load_model(tmp_path / "junk.safetensors")


def test_a_run_whose_config_says_amp_resumes(synthetic_data, tmp_path):
    run = tmp_path / "old"
    train(TINY, cfg(synthetic_data, steps=2, precision="float32"), run, progress=False)
    doc = json.loads((run / "config.json").read_text())
    # what a run folder written before the precision vocabulary holds
    doc["train"]["amp"] = "off"
    del doc["train"]["precision"], doc["precision_resolved"]
    (run / "config.json").write_text(json.dumps(doc))
    summary = train(
        TINY, cfg(synthetic_data, steps=4, precision="float32"), run, resume=True, progress=False
    )
    assert summary["steps"] == 4
    assert json.loads((run / "config.json").read_text())["precision_resolved"] == "float32"


def test_named_bf16_warns_once_on_a_cpu_without_amx(synthetic_data, tmp_path, monkeypatch, capsys):
    """The warning and the recorded precision, dvao's part. The run's convolutions stay out of
    oneDNN: its bf16 kernels on AVX-512 CPUs without AMX sometimes return NaN from finite inputs
    (docs/precision.md), which would fail this test for a library fault it does not test."""
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: False)
    with torch.backends.mkldnn.flags(enabled=False):
        summary = train(
            TINY, cfg(synthetic_data, steps=2, precision="bf16"), tmp_path / "r", progress=False
        )
    assert capsys.readouterr().err.count("not bit-reproducible") == 1
    assert summary["precision"] == "bf16"
    assert json.loads((tmp_path / "r" / "config.json").read_text())["precision_resolved"] == "bf16"
    train(TINY, cfg(synthetic_data, steps=2, precision="float32"), tmp_path / "f", progress=False)
    assert "not bit-reproducible" not in capsys.readouterr().err


def test_a_resume_where_auto_means_another_precision_is_refused(
    synthetic_data, tmp_path, monkeypatch
):
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: False)
    monkeypatch.delenv("ONEDNN_MAX_CPU_ISA", raising=False)
    run = tmp_path / "r"
    train(TINY, cfg(synthetic_data, steps=2), run, progress=False)  # auto: float32 here
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: True)  # auto: bf16 there
    with pytest.raises(DvaoError, match="trained in float32.*--precision float32"):
        train(TINY, cfg(synthetic_data, steps=4), run, resume=True, progress=False)
    with pytest.raises(DvaoError, match="precision"):
        train(
            TINY, cfg(synthetic_data, steps=4, precision="bf16"), run, resume=True, progress=False
        )
