"""The precision vocabulary (dvao.nn.precision): names, the rule of ``auto``, the one context."""

from __future__ import annotations

import pytest
import torch

from dvao.errors import DvaoError
from dvao.nn.precision import (
    PRECISIONS,
    autocast,
    bf16_is_reproducible,
    parse_precision,
    reproducibility_warning,
    resolve_precision,
)
from dvao.train.config import TrainConfig


@pytest.fixture
def cpu(monkeypatch):
    """Pretend to be a CPU with (``amx=True``) or without AMX, with ``ONEDNN_MAX_CPU_ISA``."""

    def make(amx: bool, isa: str | None = None):
        monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: amx)
        if isa is None:
            monkeypatch.delenv("ONEDNN_MAX_CPU_ISA", raising=False)
        else:
            monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", isa)

    return make


def test_names_and_the_legacy_word():
    assert PRECISIONS == ("auto", "float32", "bf16", "fp16")
    assert [parse_precision(p) for p in PRECISIONS] == list(PRECISIONS)
    assert parse_precision("off") == "float32"


@pytest.mark.parametrize("bad", ["fp32", "BF16", "bfloat16", "", "fp8", None, 16])
def test_other_names_are_one_line_errors(bad):
    with pytest.raises(DvaoError, match="unknown precision") as e:
        parse_precision(bad)
    assert "\n" not in str(e.value) and "auto, float32, bf16, fp16" in str(e.value)


@pytest.mark.parametrize(
    ("amx", "isa", "auto"),
    [
        (True, None, "bf16"),
        (True, "ALL", "bf16"),
        (True, "DEFAULT", "bf16"),
        (True, "AVX512_CORE_AMX", "bf16"),
        (True, "avx512_core_amx_fp16", "bf16"),
        (True, "AVX10_1_512_AMX", "bf16"),
        (True, "AVX512_CORE_BF16", "float32"),
        (True, "AVX512_CORE", "float32"),
        (True, "AVX2", "float32"),
        (False, None, "float32"),
        (False, "ALL", "float32"),
        (False, "AVX512_CORE_AMX", "float32"),
    ],
)
def test_auto_on_the_cpu_is_bf16_only_where_onednn_can_use_amx(cpu, amx, isa, auto):
    cpu(amx, isa)
    assert resolve_precision("auto", "cpu") == auto
    assert resolve_precision("auto", torch.device("cpu")) == auto
    assert bf16_is_reproducible("cpu") is (auto == "bf16")
    # named precisions are taken as they are
    assert resolve_precision("bf16", "cpu") == "bf16"
    assert resolve_precision("float32", "cpu") == resolve_precision("off", "cpu") == "float32"


@pytest.mark.parametrize("amx", [True, False])
def test_fp16_on_the_cpu_is_refused(cpu, amx):
    cpu(amx)
    with pytest.raises(DvaoError, match="fp16 needs CUDA"):
        resolve_precision("fp16", "cpu")


@pytest.mark.parametrize(("supported", "auto"), [(True, "bf16"), (False, "float32")])
def test_auto_on_cuda_follows_bf16_support(monkeypatch, supported, auto):
    monkeypatch.setattr(torch.cuda, "is_bf16_supported", lambda *a, **k: supported)
    assert resolve_precision("auto", "cuda") == resolve_precision("auto", "cuda:1") == auto
    assert resolve_precision("fp16", "cuda") == "fp16"


def test_the_warning_is_for_named_bf16_on_a_cpu_without_amx(cpu):
    cpu(False)
    line = reproducibility_warning("bf16", "cpu")
    assert line and "\n" not in line and "not bit-reproducible" in line
    assert reproducibility_warning("auto", "cpu") is None
    assert reproducibility_warning("float32", "cpu") is None
    cpu(True)
    assert reproducibility_warning("bf16", "cpu") is None
    cpu(True, "AVX512_CORE_BF16")
    assert reproducibility_warning("bf16", "cpu") is not None


def test_one_autocast_context(cpu):
    a, b = torch.rand(8, 8), torch.rand(8, 8)
    with autocast("cpu", "bf16"):
        assert (a @ b).dtype == torch.bfloat16
        with autocast("cpu", "float32"):  # a float32 region stays float32 inside autocast
            assert (a @ b).dtype == torch.float32
        with autocast("cpu", "off"):
            assert (a @ b).dtype == torch.float32
    cpu(False)
    with autocast("cpu", "auto"):
        assert (a @ b).dtype == torch.float32
    cpu(True)
    with autocast("cpu", "auto"):
        assert (a @ b).dtype == torch.bfloat16
    with pytest.raises(DvaoError, match="fp16 needs CUDA"):
        autocast("cpu", "fp16")


def test_train_config_reads_the_former_amp_key():
    assert TrainConfig().precision == "auto"
    assert TrainConfig.from_dict({"amp": "off"}).precision == "float32"
    assert TrainConfig.from_dict({"amp": "bf16"}).precision == "bf16"
    assert TrainConfig.from_dict({"precision": "bf16"}).to_dict()["precision"] == "bf16"
    assert "amp" not in TrainConfig().to_dict()
    with pytest.raises(DvaoError, match="not both"):
        TrainConfig.from_dict({"amp": "bf16", "precision": "bf16"})
    with pytest.raises(DvaoError, match="unknown precision"):
        TrainConfig.from_dict({"amp": "fp8"})


def test_the_cli_start_does_not_load_torch():
    import subprocess
    import sys

    code = (
        "import sys, dvao.nn.precision, dvao.infer, dvao.train.config, dvao.cli.main; "
        "assert 'torch' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
