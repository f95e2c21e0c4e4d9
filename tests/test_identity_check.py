"""scripts/identity_check.py: the helpers that need no second tree (comparison, ratios)."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[1] / "scripts" / "identity_check.py"
_spec = importlib.util.spec_from_file_location("identity_check", _PATH)
rc = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("identity_check", rc)  # dataclasses look their module up there
_spec.loader.exec_module(rc)


def test_identical_arrays_have_equal_digests():
    a = np.arange(24, dtype=np.float32).reshape(2, 3, 4)
    r = rc.compare_arrays(a, a.copy())
    assert r["identical"] and r["old_sha256"] == r["new_sha256"]
    assert r["max_abs_diff"] == 0.0 and r["differing"] == 0


def test_one_ulp_is_a_difference():
    a = np.linspace(0, 1, 27, dtype=np.float32).reshape(3, 3, 3)
    b = a.copy()
    b[1, 1, 1] = np.nextafter(b[1, 1, 1], np.float32(2))
    r = rc.compare_arrays(a, b)
    assert not r["identical"] and r["old_sha256"] != r["new_sha256"]
    assert r["differing"] == 1 and 0 < r["max_abs_diff"] < 1e-6


def test_dtype_or_shape_change_is_a_difference():
    a = np.zeros((2, 2), np.float32)
    assert not rc.compare_arrays(a, a.astype(np.float64))["identical"]
    r = rc.compare_arrays(a, a.reshape(4))
    assert not r["identical"] and r["max_abs_diff"] is None


def test_ratios_median_min_max_and_tolerance():
    ratios = rc.pair_ratios([1.0, 2.0, 4.0], [1.05, 2.4, 3.6])
    assert ratios == pytest.approx([1.05, 1.2, 0.9])
    s = rc.summarize_ratios(ratios)
    assert s["median_ratio"] == pytest.approx(1.05)
    assert (s["min_ratio"], s["max_ratio"]) == pytest.approx((0.9, 1.2))
    assert s["pass"] and s["pairs"] == 3
    assert not rc.summarize_ratios([1.2, 1.15, 1.3])["pass"]
    assert not rc.summarize_ratios([0.85])["pass"]
    with pytest.raises(ValueError):
        rc.pair_ratios([1.0], [])


def test_random_volume_is_seeded_float32_in_unit_range():
    a, b = rc.random_volume(16), rc.random_volume(16)
    assert a.dtype == np.float32 and a.shape == (16, 16, 16)
    assert np.array_equal(a, b) and a.min() == 0.0 and a.max() == 1.0
    assert not np.array_equal(a, rc.random_volume(16, seed=1))


def test_json_outputs_compare_without_their_timings(tmp_path):
    a, b, c = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "c.json"
    a.write_text('{"records": [{"ssim2d": 0.9, "seconds": 1.0}], "machine": {"cpu": "x"}}')
    b.write_text('{"machine": {"cpu": "y"}, "records": [{"seconds": 2.5, "ssim2d": 0.9}]}')
    c.write_text('{"records": [{"ssim2d": 0.90000001, "seconds": 1.0}]}')
    assert rc.compare_arrays(rc.load_output(a), rc.load_output(b))["identical"]
    assert not rc.compare_arrays(rc.load_output(a), rc.load_output(c))["identical"]
    assert rc.strip_timing({"warm_seconds": [1], "n": {"median_seconds": 2, "mse": 3}}) == {
        "n": {"mse": 3}
    }


def test_every_case_writes_into_the_work_folder(tmp_path):
    cases = rc.identity_cases(tmp_path / "inputs", tmp_path)
    names = [c.name for c in cases]
    assert len(names) == len(set(names))
    assert {"bone/ao-dvao-denoiser", "bone/predict-paper-bf16", "random48/bench-quality"} <= set(
        names
    )
    for case in cases:
        out = tmp_path / "new" / (case.name + case.suffix)
        args = case.args_for(out)
        flag = "--json" if case.suffix == ".json" else "-o"
        assert args[args.index(flag) + 1] == str(out)
