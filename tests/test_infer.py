"""Prediction: the pipeline around the network (crop, resize, place back, encoder cache)."""

import numpy as np
import pytest
import torch

from dvao.errors import DvaoError
from dvao.infer import Predictor
from dvao.models.folder import save_model_dir
from dvao.nn import ModelConfig, build_model
from dvao.tf import TransferFunction
from dvao.tf.crop import crop_to_tf
from dvao.volume import Volume, normalize, resize_trilinear


def sphere_volume(n=24):
    z, y, x = np.mgrid[:n, :n, :n]
    r = np.sqrt((x - n / 2) ** 2 + (y - n / 2 + 2) ** 2 + (z - n / 2 - 1) ** 2)
    return normalize(Volume(np.clip(1.0 - r / (n / 3), 0, 1), spacing=(2.0, 1.0, 1.0)))


TF = TransferFunction([[0.0, 0.0], [0.3, 0.0], [0.5, 0.9], [1.0, 0.9]])


@pytest.fixture(scope="module")
def model_dirs(tmp_path_factory):
    dirs = {}
    for injection in ("preclassified", "latent-concat-texture", "global-concat"):
        torch.manual_seed(0)
        config = ModelConfig(injection=injection, filters=4, max_filters=16, size=16)
        d = tmp_path_factory.mktemp(injection)
        save_model_dir(d, build_model(config), config)
        dirs[injection] = d
    return dirs


def test_prediction_is_the_network_on_the_crop_placed_back(model_dirs):
    vol = sphere_volume()
    p = Predictor(model_dirs["preclassified"], precision="float32")
    pred = p.predict(vol, TF)
    tfc = crop_to_tf(vol.data, TF, 16)
    assert pred.box == tfc.box and pred.box != ((0, 24), (0, 24), (0, 24))
    with torch.no_grad():
        net = p.model(opacity=torch.from_numpy(tfc.opacity)[None, None])[0, 0].numpy()
    (z0, z1), (y0, y1), (x0, x1) = tfc.box
    inside = resize_trilinear(net, (z1 - z0, y1 - y0, x1 - x0))
    np.testing.assert_allclose(pred.ao[z0:z1, y0:y1, x0:x1], inside, atol=1e-6)
    outside = np.ones(vol.shape, bool)
    outside[z0:z1, y0:y1, x0:x1] = False
    assert np.all(pred.ao[outside] == 1.0)
    assert pred.ao.dtype == np.float32 and pred.ao.shape == vol.shape


def test_transparent_tf_gives_ao_one(model_dirs):
    tf = TransferFunction([[0.0, 0.0], [1.0, 0.0]])
    pred = Predictor(model_dirs["preclassified"]).predict(sphere_volume(), tf)
    assert pred.box is None and np.all(pred.ao == 1.0)


@pytest.mark.parametrize("injection", ["latent-concat-texture", "global-concat"])
def test_encoder_cache_reused_only_while_the_crop_is_unchanged(model_dirs, injection):
    vol = sphere_volume()
    p = Predictor(model_dirs[injection], precision="float32")
    first = p.predict(vol, TF)
    # Same box, other opacities: the cached encoding must give what a fresh predictor gives.
    tf2 = TransferFunction([[0.0, 0.0], [0.3, 0.0], [0.5, 0.2], [1.0, 0.6]])
    second = p.predict(vol, tf2)
    assert not first.encoder_cached and second.encoder_cached
    fresh = Predictor(model_dirs[injection], precision="float32").predict(vol, tf2)
    np.testing.assert_allclose(second.ao, fresh.ao, atol=1e-6)
    # Another box: the encoder runs again.
    tf3 = TransferFunction([[0.0, 0.0], [0.7, 0.0], [0.9, 1.0], [1.0, 1.0]])
    assert not p.predict(vol, tf3).encoder_cached


def test_bad_model_and_device_are_one_line_errors(tmp_path, model_dirs):
    with pytest.raises(DvaoError, match="no such model"):
        Predictor(tmp_path / "missing")
    if not torch.cuda.is_available():
        with pytest.raises(DvaoError, match="no CUDA"):
            Predictor(model_dirs["preclassified"], device="cuda")
    with pytest.raises(DvaoError, match="not normalised"):
        Predictor(model_dirs["preclassified"]).predict(Volume(np.zeros((4, 4, 4))), TF)


def test_bf16_is_close_to_float32_and_the_default_is_resolved(model_dirs):
    from dvao.nn.precision import resolve_precision

    vol = sphere_volume()
    low = Predictor(model_dirs["preclassified"], precision="bf16").predict(vol, TF)
    full = Predictor(model_dirs["preclassified"], precision="float32").predict(vol, TF)
    assert low.info["precision"] == "bf16" and full.info["precision"] == "float32"
    assert np.abs(low.ao - full.ao).max() < 0.02
    default = Predictor(model_dirs["preclassified"])
    assert default.precision == resolve_precision("auto", "cpu") in ("float32", "bf16")
