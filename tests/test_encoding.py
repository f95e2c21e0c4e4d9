"""Text files are UTF-8 whatever the process locale: reading a legacy .vtk through VTK's C
library can switch LC_CTYPE to C mid-run, and a JSON with a "³" must still load."""

from __future__ import annotations

import locale

import pytest
import torch

from dvao.models import load_denoiser, save_denoiser
from dvao.nn.denoiser import AODenoiser, DenoiserConfig


@pytest.fixture
def c_locale():
    saved = locale.setlocale(locale.LC_CTYPE)
    locale.setlocale(locale.LC_CTYPE, "C")
    assert locale.getpreferredencoding(False).lower() not in ("utf-8", "utf8")
    yield
    locale.setlocale(locale.LC_CTYPE, saved)


def test_a_model_folder_with_non_ascii_text_loads_under_the_c_locale(tmp_path, c_locale):
    torch.manual_seed(0)
    folder = save_denoiser(
        tmp_path / "m", AODenoiser(DenoiserConfig(filters=(4, 8))), {"note": "128³, AO ≥ 0.9"}
    )
    model, doc = load_denoiser(folder)
    assert doc["note"] == "128³, AO ≥ 0.9"
