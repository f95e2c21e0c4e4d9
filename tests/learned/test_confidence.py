"""The learned AO's confidence signal (:meth:`dvao.infer.denoiser.Denoiser.confidence`): the
network again on a hint of the Fibonacci set turned by a random rotation, and how much of the
two hints' difference reaches its output."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from dvao.ao import GROUND_TRUTH, monte_carlo_ao
from dvao.cli.main import main
from dvao.errors import DvaoError
from dvao.infer import ambient_occlusion
from dvao.infer.denoiser import CONFIDENCE_SEED, DISAGREEMENT_THRESHOLD, Denoiser
from dvao.models import save_denoiser
from dvao.nn.denoiser import AODenoiser, DenoiserConfig
from dvao.samples import SAMPLE_TF, SAMPLE_VOLUME
from dvao.tf import TransferFunction, read_tf, write_tf
from dvao.volume import Volume, load_volume, normalize, write_volume
from dvao.volume.grid import resample_to_grid

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TF = TransferFunction([(0.0, 0.0), (0.5, 0.0), (0.7, 0.8), (1.0, 0.8)], [])


def _volume() -> Volume:
    rng = np.random.default_rng(3)
    return normalize(Volume(rng.random((20, 22, 18), np.float32)))


@pytest.fixture(scope="module")
def untrained(tmp_path_factory):
    """A denoiser whose output is its hint (an untrained network's last convolution is 0)."""
    torch.manual_seed(0)
    model = AODenoiser(DenoiserConfig(hint_rays=8, hint_step=1.0, filters=(4, 8)))
    return save_denoiser(tmp_path_factory.mktemp("m") / "untrained", model, {})


def test_a_network_that_passes_its_hint_through_disagrees_fully(untrained):
    """Output = hint, so the outputs differ exactly as the hints do: disagreement 1."""
    v = _volume()
    net = Denoiser(untrained, precision="float32")
    hint = np.empty(v.shape, np.float32)
    ao = net(v, TF, hint=hint)
    plain = monte_carlo_ao(
        v.data, TF.lookup_table(), v.spacing, GROUND_TRUTH.replace(rays=8, step=1.0)
    )
    assert np.array_equal(hint, plain) and np.array_equal(ao, plain)
    c = net.confidence(v, TF, ao, hint)
    assert c["disagreement"] == pytest.approx(1.0, abs=1e-9)
    assert not c["trusted"] and c["threshold"] == DISAGREEMENT_THRESHOLD


def test_the_second_hint_is_the_turned_set(untrained):
    v = _volume()
    net = Denoiser(untrained, precision="float32")
    hint2 = np.empty(v.shape, np.float32)
    net(v, TF, hint=hint2, hint_seed=CONFIDENCE_SEED)
    turned = GROUND_TRUTH.replace(rays=8, step=1.0, directions="rotated", seed=CONFIDENCE_SEED)
    want = monte_carlo_ao(v.data, TF.lookup_table(), v.spacing, turned)
    assert np.array_equal(hint2, want)
    plain = monte_carlo_ao(
        v.data, TF.lookup_table(), v.spacing, turned.replace(directions="fibonacci")
    )
    assert np.abs(hint2 - plain).max() > 0.05  # an independent estimate, not the same one


def test_the_shipped_model_trusts_its_own_training_sample_and_keeps_its_ao():
    """The bone sample (in the denoiser's training split) with its TF, at 48 voxels: the network
    removes most of the hints' noise there, and asking for the signal leaves the AO as it was."""
    v = resample_to_grid(load_volume(SAMPLE_VOLUME), 48)
    tf = read_tf(SAMPLE_TF)
    plain = ambient_occlusion(v, tf, "dvao", precision="float32")
    r = ambient_occlusion(v, tf, "dvao", precision="float32", confidence=True)
    assert np.array_equal(r.ao, plain.ao)
    c = r.record["confidence"]
    assert 0.0 < c["disagreement"] < DISAGREEMENT_THRESHOLD and c["trusted"]
    assert c["seconds"] > 0


def test_an_untrusted_learned_ao_falls_back(untrained):
    v = _volume()
    r = ambient_occlusion(v, TF, f"dvao:{untrained}", confidence=True, fallback="mc-16")
    assert np.array_equal(r.ao, ambient_occlusion(v, TF, "mc-16").ao)
    assert r.record["method"] == "mc-16" and "not trusted" in r.record["fallback"]
    assert r.record["confidence"]["disagreement"] == pytest.approx(1.0, abs=1e-9)
    # without a fallback the learned AO stays, flagged
    kept = ambient_occlusion(v, TF, f"dvao:{untrained}", confidence=True)
    assert kept.record["method"].startswith("dvao") and not kept.record["confidence"]["trusted"]


def test_confidence_is_refused_where_it_does_not_apply(tmp_path):
    v = _volume()
    with pytest.raises(DvaoError, match="not learned"):
        ambient_occlusion(v, TF, "mc-16", confidence=True)
    coarse = save_denoiser(tmp_path / "c", AODenoiser(DenoiserConfig(hint_coarsen=2)), {})
    with pytest.raises(DvaoError, match="coarser"):
        ambient_occlusion(v, TF, f"dvao:{coarse}", confidence=True)


def test_the_command_line_records_it(untrained, tmp_path, capsys):
    src = tmp_path / "v.npy"
    write_volume(_volume(), src)
    tf = tmp_path / "tf.json"
    write_tf(TF, tf)
    out = tmp_path / "ao.npy"
    argv = ["ao", str(src), "--tf", str(tf), "--method", f"dvao:{untrained}", "-o", str(out)]
    assert main([*argv, "--confidence", "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["confidence"]["disagreement"] == pytest.approx(1.0, abs=1e-9)
    assert main([*argv[:-2], "-o", str(tmp_path / "ao.zarr"), "--confidence"]) == 2
    assert "--confidence runs in memory" in capsys.readouterr().err


def test_auto_takes_monte_carlo_on_the_demo_item(tmp_path, capsys):
    """The packaged demo item (cement, a validation volume the shipped model is known to get
    wrong: docs/learned-ao.md §6.2.2, disagreement 0.41) is flagged, and auto falls back."""
    from dvao.samples import DEMO_TF, DEMO_VOLUME

    out = tmp_path / "ao.npy"
    argv = ["ao", str(DEMO_VOLUME), "--tf", str(DEMO_TF), "--method", "auto", "-o", str(out)]
    assert main([*argv, "--confidence", "--json", "--no-progress"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["method"] == "mc-64" and "not trusted" in record["fallback"]
    assert record["confidence"]["disagreement"] > DISAGREEMENT_THRESHOLD
    assert np.load(out).shape == (128, 128, 128)
