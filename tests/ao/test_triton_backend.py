"""The fused Triton marcher: run by Triton's CPU interpreter against the plain oracles; on CUDA when present."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from dvao.ao import AOSettings, monte_carlo_ao
from dvao.ao.devices import backend_for, check_device
from dvao.errors import DvaoError

INTERPRETED = """
import numpy as np
from dvao.ao import AOSettings, plain_monte_carlo_ao
from dvao.ao.reference import plain_local_ambient_occlusion
from dvao.ao.triton_backend import triton_march
rng = np.random.default_rng(5)
v = rng.random((3, 4, 9)).astype(np.float32)
lut = np.interp(np.linspace(0, 1, 4096), [0, .3, .6, 1], [0, .5, 0, .9]).astype(np.float32)
st = AOSettings(rays=12, ray_length_factor=0.6)
spacing = (1.2, 1.0, 0.8)
gt = triton_march(v, lut, spacing, st, spread=False, device="cpu", slab_samples=1)
lao = triton_march(v, lut, spacing, st, spread=True, device="cpu")
d1 = np.abs(gt - plain_monte_carlo_ao(v, lut, spacing, st)).max()
d2 = np.abs(lao - plain_local_ambient_occlusion(v, lut, spacing, st, light="spread")).max()
assert gt.shape == v.shape and 0 < gt.min() < gt.max() < 1, (gt.min(), gt.max())
one = AOSettings(rays=1, ray_length_factor=0.6)  # D = 1 reaches the kernel as a constant
d3 = np.abs(triton_march(v, lut, spacing, one, spread=True, device="cpu")
            - plain_local_ambient_occlusion(v, lut, spacing, one, light="spread")).max()
print(f"{d1:.3g} {max(d2, d3):.3g}")
"""


def test_triton_kernel_matches_oracles_in_the_interpreter():
    pytest.importorskip("triton")
    env = dict(os.environ, TRITON_INTERPRET="1")
    res = subprocess.run(
        [sys.executable, "-c", INTERPRETED], env=env, capture_output=True, text=True, timeout=600
    )
    assert res.returncode == 0, res.stderr[-3000:]
    d_gt, d_lao = (float(x) for x in res.stdout.split())
    assert d_gt <= 1e-4 and d_lao <= 1e-4


def test_backend_names(monkeypatch):
    assert backend_for("cpu") == "numba"
    assert backend_for("torch-cpu") == "torch"
    monkeypatch.setenv("DVAO_AO_BACKEND", "torch")
    assert backend_for("cuda") == "torch" and backend_for("cuda:1") == "torch"
    for bad in ("tpu", "cuda:", "cuda:x", "cudax"):
        with pytest.raises(DvaoError):
            backend_for(bad)


def test_one_device_check_for_the_marchers_and_the_networks(monkeypatch):
    import torch

    from dvao.infer import resolve_device

    assert check_device("cpu") == "cpu" and check_device("torch-cpu") == "torch-cpu"
    assert resolve_device("cpu") == "cpu"
    for bad in ("tpu", "cuda:", "cudax"):
        with pytest.raises(DvaoError, match="unknown device"):
            check_device(bad)
        with pytest.raises(DvaoError, match="unknown device"):
            resolve_device(bad)
    with pytest.raises(DvaoError, match="AO marcher"):
        resolve_device("torch-cpu")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    for name in ("cuda", "cuda:0"):
        for check in (check_device, resolve_device):
            with pytest.raises(DvaoError, match="no CUDA GPU"):
                check(name)
        with pytest.raises(DvaoError, match="no CUDA GPU"):
            monte_carlo_ao(
                np.zeros((4, 4, 4), np.float32), np.zeros(8, np.float32), (1, 1, 1), device=name
            )
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    assert check_device("cuda:0") == "cuda:0"
    with pytest.raises(DvaoError, match="sees 1 CUDA GPU"):
        check_device("cuda:1")


@pytest.mark.gpu
@pytest.mark.parametrize("backend", ["triton", "torch"])
def test_cuda_backends_match_cpu_kernel(rng, monkeypatch, backend):
    torch = pytest.importorskip("torch")
    if not torch.cuda.is_available():
        pytest.skip("no CUDA GPU")
    if backend == "triton":
        pytest.importorskip("triton")
    monkeypatch.setenv("DVAO_AO_BACKEND", backend)
    assert backend_for("cuda") == backend
    vol = rng.random((40, 33, 150)).astype(np.float32)  # x spans two programs, one partial
    lut = np.interp(np.linspace(0, 1, 4096), [0, 0.3, 0.6, 1], [0, 0, 0.6, 0.3]).astype(np.float32)
    st = AOSettings(rays=64)
    got = monte_carlo_ao(vol, lut, (2.5, 1.4, 1.4), st, device="cuda")
    want = monte_carlo_ao(vol, lut, (2.5, 1.4, 1.4), st)
    assert np.abs(got - want).max() <= 1e-4
