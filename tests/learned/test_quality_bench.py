"""`dvao bench quality`: scores known to be right, records complete, pinned set, refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dvao.bench.quality import score
from dvao.cli.main import main

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_a_perfect_method_scores_one_and_a_constant_error_its_square(rng):
    gt = rng.random((16, 20, 18)).astype(np.float32) * 0.5 + 0.25
    opacity = np.zeros_like(gt)
    opacity[4:12, 5:15, 3:13] = 0.5
    s = score(gt, gt, opacity)
    assert s["ssim2d"] == pytest.approx(1.0) and s["mse"] == 0.0
    s = score(gt + 0.1, gt, opacity)
    assert s["mse"] == pytest.approx(0.01, rel=1e-5)


def test_ssim3d_of_a_volume_thinner_than_the_window_is_nan_not_an_error(rng):
    gt = rng.random((5, 20, 20)).astype(np.float32)
    s = score(gt, gt, np.ones_like(gt))
    assert np.isnan(s["ssim3d"]) and s["ssim2d"] == pytest.approx(1.0)


@pytest.fixture
def scan(tmp_path):
    z, y, x = np.mgrid[:40, :36, :30].astype(np.float32)
    blob = np.exp(-((z - 20) ** 2 + (y - 18) ** 2 + (x - 15) ** 2) / 60)
    np.save(tmp_path / "blob.npy", (blob + 0.3 * (np.sin(x / 2) > 0)).astype(np.float32))
    return tmp_path / "blob.npy"


def test_grid_32_with_one_random_tf(scan, tmp_path, capsys):
    out = tmp_path / "q.json"
    args = [
        "bench", "quality", str(scan), "--grid", "32", "--tfs", "1", "--repeats", "2",
        "--methods", "mc-4", "mc-64", "mc-4+filter", "lao-16", "dvao", "--json", str(out),
        "--plot", str(tmp_path / "q.png"), "--cache", str(tmp_path / "cache"),
    ]  # fmt: skip
    assert main(args) == 0
    doc = json.loads(out.read_text())
    recs = {r["method"]: r for r in doc["records"]}
    assert set(recs) == {"mc-4", "mc-64", "mc-4+filter", "lao-16", "dvao"}
    # the learned AO's confidence, from its scored run; Monte Carlo has none
    assert recs["dvao"]["disagreement"] >= 0 and isinstance(recs["dvao"]["trusted"], bool)
    assert "disagreement" not in recs["mc-64"]
    for r in recs.values():
        for k in ("volume", "tf", "grid", "method", "ssim2d", "ssim3d", "mse", "ssim2d_whole",
                  "seconds"):  # fmt: skip
            assert k in r
        assert r["grid"] == "32" and max(r["shape"]) == 32
    assert recs["mc-64"]["ssim2d"] > recs["mc-4"]["ssim2d"]  # more rays, closer to 512
    assert recs["mc-64"]["mse"] < recs["mc-4"]["mse"]
    assert doc["machine"] and (tmp_path / "q.png").stat().st_size > 1000
    assert len(list((tmp_path / "cache").glob("gt-*.npy"))) == 1
    assert main(args) == 0  # second run: ground truth from the cache, same scores
    again = {r["method"]: r for r in json.loads(out.read_text())["records"]}
    assert again["mc-4"]["ssim2d"] == recs["mc-4"]["ssim2d"]
    assert "| mc-64 |" in capsys.readouterr().out


@pytest.mark.parametrize(
    "extra", [["--methods", "mc-0"], ["--methods", "foo"], ["--grid", "3"], ["--repeats", "0"]]
)
def test_bad_arguments_are_one_line_and_exit_2(scan, tmp_path, extra, capsys):
    out = tmp_path / "q.json"
    assert main(["bench", "quality", str(scan), "--tfs", "1", "--json", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and not out.exists()


def test_the_pinned_set_on_its_smallest_volume(shared_data, tmp_path):
    out = tmp_path / "q.json"
    args = ["bench", "quality", "--data", str(shared_data), "--only", "hydrogen", "--grid", "32",
            "--max-tfs", "1", "--repeats", "1", "--methods", "mc-8", "--json", str(out)]  # fmt: skip
    assert main(args) == 0
    (rec,) = json.loads(out.read_text())["records"]
    assert rec["volume"] == "hydrogen" and rec["tf"] == "random-0"
    assert 0.0 < rec["ssim2d"] <= 1.0


def test_the_pinned_set_refuses_a_changed_file(shared_data, tmp_path):
    from dvao.data.pinned import VALIDATION_FILE

    doc = json.loads(VALIDATION_FILE.read_text())
    doc["volumes"][0]["sha256"] = "0" * 64
    bad = tmp_path / "set.json"
    bad.write_text(json.dumps(doc))
    assert main(["bench", "quality", "--set", str(bad), "--data", str(shared_data)]) == 2


@pytest.mark.parametrize("flag", ["--json", "--plot", "--front"])
def test_an_output_pointed_at_the_input_volume_is_refused_and_the_volume_kept(scan, flag, capsys):
    before = scan.read_bytes()
    assert main(["bench", "quality", str(scan), "--tfs", "1", "--grid", "32", flag, str(scan)]) == 2
    assert scan.read_bytes() == before
    assert "overwrite the input" in capsys.readouterr().err


def test_a_large_ground_truth_is_marched_in_slabs_into_the_cache_and_read_back(scan, tmp_path):
    """Above the size limit the cached ground truth is a ``.zarr`` store marched slab by slab
    (resumable): the same AO as the one-piece run, bit for bit, and read from the cache after."""
    from dvao.bench.quality import ground_truth
    from dvao.tf import TransferFunction
    from dvao.volume import load_volume

    v = load_volume(scan)
    tf = TransferFunction([(0.0, 0.0), (0.3, 0.0), (0.6, 0.4), (1.0, 0.8)], [])
    whole, _ = ground_truth(v, tf, tmp_path / "small")
    slabs, seconds = ground_truth(v, tf, tmp_path / "large", large=1000)
    assert seconds is not None
    assert sorted(p.suffix for p in (tmp_path / "large").glob("gt-*")) == [".json", ".zarr"]
    np.testing.assert_array_equal(slabs, whole)
    again, seconds = ground_truth(v, tf, tmp_path / "large", large=1000)
    assert seconds is None
    np.testing.assert_array_equal(again, whole)
