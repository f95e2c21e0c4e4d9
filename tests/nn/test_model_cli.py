"""``dvao model summary``: counts agree with the library, errors are one line with status 2."""

from __future__ import annotations

import json

import pytest

from dvao.cli.main import main
from dvao.nn import ModelConfig, build_model, count_parameters

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TINY = ["--filters", "4", "--size", "16", "--max-filters", "16", "--repeats", "1"]


@pytest.mark.parametrize(
    "injection,precision", [("preclassified", "float32"), ("adain-points", "bf16")]
)
def test_summary_json(capsys, injection, precision):
    argv = ["model", "summary", "--injection", injection, "--precision", precision, "--json"]
    assert main(argv + TINY) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["precision"] == precision
    cfg = ModelConfig(injection=injection, filters=4, size=16, max_filters=16)
    assert info["parameters"] == count_parameters(build_model(cfg))
    assert info["parameter_mib_float16"] == pytest.approx(info["parameters"] * 2 / 2**20)
    assert info["level_filters"] == [4, 8, 16, 16, 16]
    assert info["forward_ms"] > 0 and info["forward_min_ms"] <= info["forward_ms"]
    assert info["config"] == cfg.to_dict()


def test_summary_text_without_timing(capsys):
    assert main(["model", "summary", "--no-time", "--size", "128"]) == 0
    out = capsys.readouterr().out
    assert "parameters        : 80,743,937" in out  # F = 16, cap 512, 128³ (the paper's default)
    assert "forward" not in out


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--size", "48"], "power of two"),
        (["--filters", "0"], "positive integer"),
        (["--precision", "fp16"], "fp16 needs CUDA"),
        (["--max-filters", "8", "--filters", "16"], "below filters"),
    ],
)
def test_summary_bad_input(capsys, argv, message):
    assert main(["model", "summary", "--no-time"] + argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("dvao: error:") and message in err and err.count("\n") == 1


def test_model_without_action_prints_help(capsys):
    assert main(["model"]) == 2
    assert "summary" in capsys.readouterr().out
