"""A denoiser whose hint is marched on a coarser grid (``hint_coarsen``): its hint is the
training items' hint, bricks and the out-of-core path give the one-piece values, and no
full-resolution hint is stored."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dvao.ao import GROUND_TRUTH
from dvao.ao.coarse import monte_carlo_ao_coarse
from dvao.data.denoise import HINTS, compute_hints
from dvao.errors import DvaoError
from dvao.infer import ambient_occlusion, parse_method
from dvao.models import load_denoiser, save_denoiser
from dvao.nn.denoiser import AODenoiser, DenoiserConfig, hint_key
from dvao.outofcore import ambient_occlusion_to_zarr, resume_folder
from dvao.tf import TransferFunction
from dvao.volume import Volume, normalize, read_volume, write_volume
from dvao.volume.zarr_store import open_chunked

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TF = TransferFunction([(0.0, 0.0), (0.55, 0.0), (0.75, 0.6), (1.0, 0.9)], [])
COARSE = DenoiserConfig(hint_rays=16, hint_step=1.0, hint_coarsen=2)


def _volume() -> Volume:
    z, y, x = np.mgrid[:150, :64, :60].astype(np.float32)
    data = np.sin(z / 7.0) * np.cos(y / 5.0) * np.sin(x / 6.0) + 0.002 * z
    return normalize(Volume(data, spacing=(1.2, 1.0, 1.0)))


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """The shipped denoiser's weights reading a coarse hint, and an untrained one (output =
    hint)."""
    root = tmp_path_factory.mktemp("models")
    shipped, _ = load_denoiser("src/dvao/models/denoiser")
    trained = AODenoiser(COARSE)
    trained.load_state_dict(shipped.state_dict())
    torch.manual_seed(0)
    return {
        "trained": save_denoiser(root / "trained", trained, {}),
        "untrained": save_denoiser(root / "untrained", AODenoiser(COARSE), {}),
    }


def test_the_hint_at_inference_is_the_training_items_hint(models):
    volume = _volume()
    lut = TF.lookup_table()
    settings = GROUND_TRUTH.replace(rays=16, step=1.0)
    want = monte_carlo_ao_coarse(volume.data, lut, volume.spacing, settings, 2)
    # an untrained denoiser returns its hint (its last convolution is zero)
    got = ambient_occlusion(volume, TF, f"dvao:{models['untrained']}").ao
    assert np.array_equal(got, want)
    assert (16, 1.0, 2) in HINTS and (32, 1.0, 4) in HINTS
    items = compute_hints(volume, lut, [(16, 1.0, 2), (32, 1.0, 4)])
    assert list(items) == [hint_key(16, 1.0, 2), hint_key(32, 1.0, 4)]
    assert list(items) == ["hint_16_step1_c2", "hint_32_step1_c4"]
    assert np.array_equal(items["hint_16_step1_c2"], want)
    four = monte_carlo_ao_coarse(volume.data, lut, volume.spacing, settings.replace(rays=32), 4)
    assert np.array_equal(items["hint_32_step1_c4"], four)


def test_bricks_give_the_one_piece_result(models):
    volume = _volume()
    method = f"dvao:{models['trained']}"
    one = ambient_occlusion(volume, TF, method, brick=256)
    three = ambient_occlusion(volume, TF, method, brick=80).ao
    assert one.ao.min() < 0.9  # the TF occludes
    assert one.record["model_config"]["hint_coarsen"] == 2
    assert np.abs(three - one.ao).max() <= 1e-3


def test_out_of_core_gives_the_in_memory_bricks_and_stores_no_fine_hint(
    models, tmp_path, monkeypatch
):
    from dvao.infer import Denoiser

    volume = _volume()
    scan = tmp_path / "scan.zarr"
    write_volume(Volume((volume.data * 1000).astype(np.int16), spacing=volume.spacing), scan)
    source = open_chunked(scan)
    low, high = source.value_range()
    source.meta["normalization"] = {"rule": "minmax", "low": low, "high": high}
    method = f"dvao:{models['trained']}"
    memory = ambient_occlusion(normalize(read_volume(scan)), TF, method, brick=80).ao
    hints, run = [], Denoiser.run

    def recording(self, read, shape, spacing, tf, out, hint, **kw):
        hints.append(hint)
        return run(self, read, shape, spacing, tf, out, hint, **kw)

    monkeypatch.setattr(Denoiser, "run", recording)
    out = tmp_path / "ao.zarr"
    ambient_occlusion_to_zarr(source, TF, parse_method(method), out, brick=80, slab=24)
    np.testing.assert_allclose(read_volume(out).data, memory, rtol=0, atol=1e-6)
    assert hints == [None]  # the coarse grid is held in memory, no full-resolution hint array
    assert not resume_folder(out).exists()


def test_a_bad_coarsening_is_refused():
    with pytest.raises(DvaoError, match="hint_coarsen"):
        DenoiserConfig(hint_coarsen=3)
    assert DenoiserConfig.from_dict({"hint_rays": 16}).hint_coarsen == 1  # older model folders


def test_model_info_names_the_coarse_hint(capsys):
    from dvao.cli.main import main

    assert main(["model", "info", "denoiser-c2"]) == 0
    assert "MC-32@1 hint on a 2× coarser grid" in capsys.readouterr().out
    assert main(["model", "info", "default"]) == 0
    out = capsys.readouterr().out
    assert "MC-16@1 hint + fast network" in out and "resolution" not in out
    assert main(["model", "info", "denoiser-large"]) == 0
    assert (
        "2× coarser grid + fast network [16, 32, 64] at 1/2 resolution" in capsys.readouterr().out
    )
