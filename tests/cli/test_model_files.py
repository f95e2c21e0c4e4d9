"""Bad model and checkpoint files are one line and exit 2; NaN weights
and non-finite AO are refused; ``train --resume`` falls back to the older checkpoint it keeps."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_cases import TRAIN, assert_one_line_error, make_dataset

from dvao.errors import DvaoError

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _predict(work, model, out="p.nrrd"):
    return ["predict", work / "vol.nrrd", "--tf", work / "tf.json", "--model", model] + [
        "-o",
        work / out,
        "--precision",
        "float32",
    ]


def _rewrite_config(model_dir, change):
    """Rewrite the model config both in config.json and in the weights file's metadata."""
    from safetensors.torch import load_file, save_file

    file = model_dir / "model.safetensors"
    weights = load_file(str(file))
    doc = json.loads((model_dir / "config.json").read_text())
    cfg = change(doc["model"])
    save_file(weights, str(file), metadata={"dvao_model_config": json.dumps(cfg)})
    doc["model"] = cfg
    (model_dir / "config.json").write_text(json.dumps(doc))


@pytest.mark.parametrize("content", ["{}", "[1]", '{"checkpoint": 3}', "garbage"])
def test_a_run_whose_last_json_is_bad_is_one_line(work, dvao, content):
    run = work / "run"
    run.mkdir()
    (run / "last.json").write_text(content)
    rc, _, err = dvao(*_predict(work, run))
    assert_one_line_error(rc, err, "last.json")
    assert not (work / "p.nrrd").exists()


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (lambda c: [c], "mapping"),
        (lambda c: {**c, "filters": "16"}, "filters"),
        (lambda c: {**c, "size": 12}, "power of two"),
        (lambda c: {**c, "filters": 100_000, "max_filters": 100_000}, "do not fit"),
        (lambda c: {**c, "max_filters": 16}, "do not fit"),
    ],
)
def test_a_bad_model_config_is_one_line_before_any_network_is_built(work, dvao, change, words):
    _rewrite_config(work / "model", change)
    rc, _, err = dvao(*_predict(work, work / "model"))
    assert_one_line_error(rc, err, words)


def test_a_config_json_that_is_not_an_object_is_one_line(work, dvao):
    (work / "model" / "config.json").write_text("[1]")
    rc, _, err = dvao(*_predict(work, work / "model"))
    assert_one_line_error(rc, err, "config.json")


def test_nan_weights_are_refused_on_load(work, dvao):
    from safetensors.torch import load_file, save_file

    file = work / "model" / "model.safetensors"
    from safetensors import safe_open

    with safe_open(str(file), framework="pt") as f:
        meta = f.metadata()
    weights = load_file(str(file))
    name = next(k for k, v in weights.items() if v.is_floating_point() and v.numel() > 1)
    weights[name][0] = float("nan")
    save_file(weights, str(file), metadata=meta)
    rc, _, err = dvao(*_predict(work, work / "model"))
    assert_one_line_error(rc, err, "NaN")
    assert not (work / "p.nrrd").exists()


def test_non_finite_ao_is_never_written(work):
    from dvao.cli._common import write_ao_output
    from dvao.volume.io import load_volume

    volume = load_volume(work / "vol.nrrd")
    ao = np.ones(volume.shape, np.float32)
    ao[3, 4, 5] = np.nan
    with pytest.raises(DvaoError, match="1 NaN or infinite"):
        write_ao_output(volume, ao, work / "a.nrrd", {})
    assert not (work / "a.nrrd").exists() and not (work / "a.nrrd.json").exists()


@pytest.mark.parametrize("damage", ["truncate", "garbage", "state.json"])
def test_resume_falls_back_to_the_older_checkpoint_when_the_last_is_damaged(tmp_path, dvao, damage):
    data = make_dataset(tmp_path / "data")
    run = tmp_path / "run"
    args = ["train", "--data", data, "--out", run, "--checkpoint-every", "1", *TRAIN]
    rc, _, err = dvao(*args, "--steps", "3")
    assert rc == 0, err
    last = run / json.loads((run / "last.json").read_text())["checkpoint"]
    older = sorted((run / "checkpoints").glob("step-*"))[-2]
    state = last / "state.safetensors"
    if damage == "truncate":
        state.write_bytes(state.read_bytes()[: state.stat().st_size // 2])
    elif damage == "garbage":
        state.write_bytes(b"\0garbage" * 100)
    else:
        (last / "state.json").write_text('{"step": 3')
    rc, out, err = dvao(*args, "--steps", "4", "--resume", "--json")
    assert rc == 0, err
    warnings = [line for line in err.splitlines() if line.startswith("dvao: warning:")]
    assert len(warnings) == 1 and older.name in warnings[0], err
    assert json.loads(out)["steps"] == 4


def test_resume_without_any_usable_checkpoint_is_one_line(tmp_path, dvao):
    data = make_dataset(tmp_path / "data")
    run = tmp_path / "run"
    args = ["train", "--data", data, "--out", run, "--checkpoint-every", "1", *TRAIN]
    rc, _, err = dvao(*args, "--steps", "2")
    assert rc == 0, err
    for state in (run / "checkpoints").glob("step-*/state.safetensors"):
        state.write_bytes(b"x")
    rc, _, err = dvao(*args, "--steps", "3", "--resume")
    assert_one_line_error(rc, err, "no usable checkpoint")


@pytest.mark.parametrize("content", ["{not json", "[1, 2]", '{"train": 5}'])
def test_resume_with_a_corrupt_run_config_is_one_line(tmp_path, dvao, content):
    data = make_dataset(tmp_path / "data")
    run = tmp_path / "run"
    args = ["train", "--data", data, "--out", run, "--checkpoint-every", "1", *TRAIN]
    rc, _, err = dvao(*args, "--steps", "2")
    assert rc == 0, err
    (run / "config.json").write_text(content)
    rc, _, err = dvao(*args, "--steps", "3", "--resume")
    assert_one_line_error(rc, err, "config")
