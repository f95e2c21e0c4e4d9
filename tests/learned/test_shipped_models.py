"""The shipped learned models keep their quality: a regression here must fail, not skip.

On the packaged test volume (qim3d's trabecular bone micro-CT with its packaged TF; a volume of
the training split, so this is a regression probe, not a score — scores are the quality
benchmark's) at a 48-voxel grid, each shipped denoiser must beat the Monte Carlo estimate it
starts from by a wide margin and stay above a fixed SSIM-2D floor, against the 512-ray ground
truth on the same grid, in the default precision (auto: bf16 on a CPU with AMX, float32
elsewhere). Measured when the models were shipped: default 0.988 (its MC-16@1 hint 0.931),
denoiser-mc8 0.982 (its MC-8 hint 0.885), denoiser-c2 0.972 and denoiser-large 0.974 (their
coarse MC-32@1 hint 0.938; models for large grids, whose 24³ hint at this grid is their hardest
case); the floors leave room for thread counts and bf16
rounding but sit far above the hints. The paper's network (no hint) scores 0.924 there, above
8-ray Monte Carlo (0.885) and LAO-16 (0.767); its floor keeps it above both.
"""

from __future__ import annotations

import pytest

from dvao.ao import GROUND_TRUTH, monte_carlo_ao
from dvao.infer import ambient_occlusion
from dvao.metrics.evaluate import ao_metrics
from dvao.samples import SAMPLE_TF, SAMPLE_VOLUME
from dvao.tf.formats import read_tf
from dvao.volume import load_volume
from dvao.volume.grid import resample_to_grid

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def demo():
    v = resample_to_grid(load_volume(SAMPLE_VOLUME), 48)
    tf = read_tf(SAMPLE_TF)
    gt = monte_carlo_ao(v.data, tf.lookup_table(), v.spacing, GROUND_TRUTH)
    return v, tf, gt


@pytest.mark.isa
@pytest.mark.parametrize(
    ("model", "hint", "floor"),
    [
        ("default", "mc-16@1", 0.97),
        ("denoiser-mc8", "mc-8", 0.96),
    ],
)
def test_a_shipped_denoiser_beats_its_hint(demo, model, hint, floor):
    v, tf, gt = demo
    learned = ao_metrics(ambient_occlusion(v, tf, f"dvao:{model}").ao, gt)
    start = ao_metrics(ambient_occlusion(v, tf, hint).ao, gt)
    assert learned["ssim2d"] >= floor, learned
    assert learned["ssim2d"] >= start["ssim2d"] + 0.05, (learned, start)
    assert learned["mse"] < start["mse"], (learned, start)


@pytest.mark.isa
@pytest.mark.parametrize(("model", "unshuffle"), [("denoiser-c2", 1), ("denoiser-large", 2)])
def test_the_coarse_hint_denoisers_beat_their_hint(demo, model, unshuffle):
    from dvao.ao.coarse import monte_carlo_ao_coarse

    v, tf, gt = demo
    out = ambient_occlusion(v, tf, f"dvao:{model}")
    assert out.record["model_config"]["hint_coarsen"] == 2 and out.record["rays"] == 32
    assert out.record["model_config"]["unshuffle"] == unshuffle
    learned = ao_metrics(out.ao, gt)
    hint = GROUND_TRUTH.replace(rays=32, step=1.0)
    start = ao_metrics(monte_carlo_ao_coarse(v.data, tf.lookup_table(), v.spacing, hint, 2), gt)
    assert learned["ssim2d"] >= 0.95, learned
    assert learned["ssim2d"] >= start["ssim2d"] + 0.02, (learned, start)
    assert learned["mse"] < 0.6 * start["mse"], (learned, start)


def test_the_default_model_is_the_mc16_step1_denoiser():
    v = resample_to_grid(load_volume(SAMPLE_VOLUME), 24)
    rec = ambient_occlusion(v, read_tf(SAMPLE_TF), "dvao").record
    assert rec["kind"] == "denoiser" and rec["rays"] == 16
    assert rec["model_config"]["hint_step"] == 1.0


@pytest.mark.isa
def test_the_paper_network_stays_above_few_ray_baselines(demo):
    v, tf, gt = demo
    learned = ao_metrics(ambient_occlusion(v, tf, "dvao:paper").ao, gt)
    mc8 = ao_metrics(ambient_occlusion(v, tf, "mc-8").ao, gt)
    assert learned["ssim2d"] >= 0.90, learned
    assert learned["ssim2d"] >= mc8["ssim2d"] + 0.02, (learned, mc8)
