"""SSIM-2D/3D and MSE against scikit-image, an independent implementation."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from skimage.metrics import structural_similarity

from dvao.errors import DvaoError
from dvao.metrics import ao_metrics, mse, ssim2d, ssim3d

SKIMAGE = dict(gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1.0)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def pair(shape, seed=0, noise=0.15):
    rng = np.random.default_rng(seed)
    t = rng.random(shape)
    p = np.clip(t + noise * rng.standard_normal(shape), 0, 1)
    return p, t


def ref2d(p, t):
    return float(np.mean([structural_similarity(p[z], t[z], **SKIMAGE) for z in range(p.shape[0])]))


@pytest.mark.parametrize("shape", [(11, 11, 11), (13, 20, 17), (16, 16, 16), (4, 12, 30)])
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_ssim2d_matches_skimage_per_slice(shape, dtype):
    p, t = pair(shape)
    got = ssim2d(
        torch.from_numpy(p).to(dtype)[None, None], torch.from_numpy(t).to(dtype)[None, None]
    )
    assert float(got) == pytest.approx(ref2d(p, t), abs=1e-4 if dtype == torch.float32 else 1e-10)


@pytest.mark.parametrize("shape", [(11, 11, 11), (13, 20, 17), (24, 16, 12)])
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_ssim3d_matches_skimage(shape, dtype):
    p, t = pair(shape, seed=1)
    got = ssim3d(
        torch.from_numpy(p).to(dtype)[None, None], torch.from_numpy(t).to(dtype)[None, None]
    )
    ref = structural_similarity(p, t, **SKIMAGE)
    assert float(got) == pytest.approx(ref, abs=1e-4 if dtype == torch.float32 else 1e-10)


def test_smooth_ao_like_volumes():
    # Smooth fields (like AO), strongly correlated: the regime training works in.
    z, y, x = np.meshgrid(*(np.linspace(0, 1, 16),) * 3, indexing="ij")
    t = 0.5 + 0.4 * np.sin(6 * x) * np.cos(4 * y + z)
    p = 0.9 * t + 0.05 + 0.03 * np.cos(9 * z)
    P, T = (torch.from_numpy(a)[None, None] for a in (p, t))
    assert float(ssim2d(P, T)) == pytest.approx(ref2d(p, t), abs=1e-10)
    assert float(ssim3d(P, T)) == pytest.approx(structural_similarity(p, t, **SKIMAGE), abs=1e-10)


def test_batch_reduction_and_identity():
    p0, t0 = pair((12, 12, 12), seed=2)
    p1, t1 = pair((12, 12, 12), seed=3, noise=0.4)
    P = torch.from_numpy(np.stack([p0, p1]))[:, None]
    T = torch.from_numpy(np.stack([t0, t1]))[:, None]
    per = ssim3d(P, T, reduction="none")
    assert per.shape == (2,)
    assert float(per[0]) == pytest.approx(structural_similarity(p0, t0, **SKIMAGE), abs=1e-10)
    assert float(per[1]) == pytest.approx(structural_similarity(p1, t1, **SKIMAGE), abs=1e-10)
    assert float(ssim3d(P, T)) == pytest.approx(float(per.mean()), abs=1e-12)
    assert float(ssim2d(T, T)) == pytest.approx(1.0, abs=1e-12)
    assert float(mse(P, T, reduction="none")[1]) == pytest.approx(np.mean((p1 - t1) ** 2))


def test_differentiable():
    p, t = pair((11, 12, 13), seed=4)
    P = torch.from_numpy(p)[None, None].requires_grad_(True)
    T = torch.from_numpy(t)[None, None]
    for fn in (ssim2d, ssim3d):
        assert torch.autograd.gradcheck(
            lambda a, fn=fn: fn(a, T), (P,), eps=1e-6, atol=1e-6, fast_mode=True
        )


def test_numpy_wrapper_and_errors():
    p, t = pair((12, 13, 14), seed=5)
    m = ao_metrics(p.astype(np.float32), t)
    assert m["ssim3d"] == pytest.approx(
        structural_similarity(p.astype(np.float32).astype(np.float64), t, **SKIMAGE), abs=1e-9
    )
    assert m["ssim2d"] == pytest.approx(ref2d(p.astype(np.float32).astype(np.float64), t), abs=1e-9)
    assert m["mse"] == pytest.approx(np.mean((p.astype(np.float32) - t) ** 2), rel=1e-6)
    with pytest.raises(DvaoError, match="at least 11"):
        ssim2d(torch.rand(1, 1, 16, 10, 16), torch.rand(1, 1, 16, 10, 16))
    with pytest.raises(DvaoError, match="differ in shape"):
        ssim3d(torch.rand(1, 1, 12, 12, 12), torch.rand(1, 1, 12, 12, 13))
    bad = t.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(DvaoError, match="NaN"):
        ao_metrics(p, bad)


@pytest.mark.parametrize("voxels", [1, 700, 5000])
def test_large_volumes_are_scored_in_slabs_with_the_whole_volume_values(voxels):
    """Slabs of one slice, of a few and of many (the 3D windows read 10 slices beyond each slab):
    the whole-volume means, and skimage's 3D SSIM, to rounding."""
    from dvao.metrics.evaluate import _metrics_in_slabs

    p, t = pair((23, 17, 19), seed=4)
    whole = ao_metrics(p, t)
    slabs = _metrics_in_slabs(p, t, voxels=voxels)
    for key in ("ssim2d", "ssim3d", "mse"):
        assert slabs[key] == pytest.approx(whole[key], rel=1e-12, abs=1e-15)
    ref = structural_similarity(p, t, gaussian_weights=True, sigma=1.5, data_range=1.0)
    assert slabs["ssim3d"] == pytest.approx(ref, abs=1e-6)
    with pytest.raises(DvaoError, match="NaN"):
        bad = t.copy()
        bad[20, 3, 3] = np.nan
        _metrics_in_slabs(p, bad, voxels=voxels)


def test_a_large_volume_goes_through_the_slabs(monkeypatch):
    import dvao.metrics.evaluate as ev

    p, t = pair((30, 16, 16), seed=5)
    whole = ao_metrics(p, t)
    monkeypatch.setattr(ev, "CHUNK_VOXELS", 1000)  # 30 × 16 × 16 is now "large"
    calls = []
    real = ev._metrics_in_slabs
    monkeypatch.setattr(ev, "_metrics_in_slabs", lambda a, b: calls.append(1) or real(a, b, 1000))
    assert ev.ao_metrics(p, t) == pytest.approx(whole, rel=1e-12) and calls


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_the_shifted_sum_window_equals_the_convolution(monkeypatch, dtype):
    """The window pass of large volumes (a sum of shifted copies) gives the convolution's values,
    and its gradient."""
    import dvao.metrics.ssim as ssim

    p, t = pair((15, 18, 21), seed=6)
    pt = torch.from_numpy(p).to(dtype)[None, None].requires_grad_()
    tt = torch.from_numpy(t).to(dtype)[None, None]
    tol = 1e-12 if dtype == torch.float64 else 1e-5
    conv = [ssim2d(pt, tt), ssim3d(pt, tt)]
    grads = [torch.autograd.grad(v, pt)[0] for v in conv]
    monkeypatch.setattr(ssim, "SHIFTED_SUM_VOXELS", 0)
    shifted = [ssim2d(pt, tt), ssim3d(pt, tt)]
    for a, b, g in zip(conv, shifted, grads):
        assert float(b.detach()) == pytest.approx(float(a.detach()), abs=tol)
        assert torch.allclose(torch.autograd.grad(b, pt)[0], g, atol=tol)
