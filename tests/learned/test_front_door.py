"""The one front door for AO methods (dvao.infer.ambient_occlusion): names, equivalences, auto."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dvao.ao import GROUND_TRUTH, LAO_PRESETS, local_ambient_occlusion, monte_carlo_ao
from dvao.ao.filter import fitted_parameters, guided_filter
from dvao.errors import DvaoError
from dvao.infer import ambient_occlusion, choose_method, parse_method
from dvao.tf import TransferFunction, lookup
from dvao.volume import Volume, normalize

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def scan():
    rng = np.random.default_rng(3)
    z, y, x = np.mgrid[:20, :24, :18].astype(np.float32)
    data = np.exp(-((z - 10) ** 2 + (y - 12) ** 2 + (x - 9) ** 2) / 30) + 0.1 * rng.random(z.shape)
    v = normalize(Volume(data.astype(np.float32), spacing=(1.5, 1.0, 1.0)))
    tf = TransferFunction([(0.0, 0.0), (0.3, 0.0), (0.6, 0.8), (1.0, 0.9)], [])
    return v, tf


@pytest.mark.parametrize(
    ("name", "canonical", "family", "rays"),
    [
        ("mc", "mc-512", "mc", 512),
        ("mc-8", "mc-8", "mc", 8),
        ("lao", "lao-32", "lao", 32),
        ("lao-16", "lao-16", "lao", 16),
        ("lao-boundary", "mc-32", "mc", 32),
        ("lao-boundary-16", "mc-16", "mc", 16),
        ("mc-4+filter", "mc-4+filter", "mc", 4),
        ("mc-64@1", "mc-64@1", "mc", 64),
        ("mc-8@0.5", "mc-8", "mc", 8),
        ("mc-16@1+filter", "mc-16@1+filter", "mc", 16),
        ("lao-32@2", "lao-32@2", "lao", 32),
        ("dvao", "dvao", "dvao", None),
        ("dvao:paper", "dvao:paper", "dvao", None),
    ],
)
def test_method_names(name, canonical, family, rays):
    m = parse_method(name)
    assert (m.name, m.family, m.rays) == (canonical, family, rays)


@pytest.mark.parametrize(
    "name",
    [
        "mc-0",
        "mc--3",
        "mc-x",
        "lao-4+filter",
        "foo",
        "mc-99999999",
        "",
        "lao-boundary-",
        "mc-8@",
        "mc-8@0",
        "mc-8@-1",
        "mc-8@nan",
        "mc-8@inf",
        "mc-8@x",
        "dvao@1",
    ],
)
def test_bad_method_names_are_refused(name):
    with pytest.raises(DvaoError):
        parse_method(name)


def test_rays_override_and_refusal():
    assert parse_method("mc", rays=24).name == "mc-24"
    for bad in (0, -2):
        with pytest.raises(DvaoError, match="positive"):
            parse_method("mc", rays=bad)
    with pytest.raises(DvaoError, match="learned"):
        parse_method("dvao", rays=8)


def test_monte_carlo_lao_and_alias_equal_the_kernels(scan):
    v, tf = scan
    lut = tf.lookup_table()
    mc8 = monte_carlo_ao(v.data, lut, v.spacing, GROUND_TRUTH.replace(rays=8))
    np.testing.assert_array_equal(ambient_occlusion(v, tf, "mc-8").ao, mc8)
    mc32 = monte_carlo_ao(v.data, lut, v.spacing, GROUND_TRUTH.replace(rays=32))
    np.testing.assert_array_equal(ambient_occlusion(v, tf, "lao-boundary").ao, mc32)
    lao = local_ambient_occlusion(v.data, lut, v.spacing, LAO_PRESETS["lao-16"])
    np.testing.assert_array_equal(ambient_occlusion(v, tf, "lao-16").ao, lao)


def test_a_step_in_the_name_is_the_kernel_at_that_step(scan):
    v, tf = scan
    lut = tf.lookup_table()
    want = monte_carlo_ao(v.data, lut, v.spacing, GROUND_TRUTH.replace(rays=16, step=1.0))
    r = ambient_occlusion(v, tf, "mc-16@1")
    np.testing.assert_array_equal(r.ao, want)
    assert r.record["method"] == "mc-16@1" and r.record["settings"]["step"] == 1.0
    np.testing.assert_array_equal(ambient_occlusion(v, tf, "mc-16", step=1.0).ao, want)
    with pytest.raises(DvaoError, match="contradicts"):
        ambient_occlusion(v, tf, "mc-16@1", step=2.0)


def test_filtered_method_is_the_guided_filter_of_the_estimate(scan):
    v, tf = scan
    lut = tf.lookup_table()
    r = ambient_occlusion(v, tf, "mc-4+filter")
    radius, eps = fitted_parameters(4)
    mc4 = monte_carlo_ao(v.data, lut, v.spacing, GROUND_TRUTH.replace(rays=4))
    want = guided_filter(mc4, lookup(lut, v.data), radius, eps)
    np.testing.assert_array_equal(r.ao, want)
    assert r.record["filter"] == {
        "kind": "guided",
        "radius": radius,
        "eps": eps,
        "guide": "opacity",
    }


def test_record_fields(scan):
    v, tf = scan
    r = ambient_occlusion(v, tf, "mc-8")
    for key in ("method", "rays", "device", "shape", "grid", "seconds", "settings"):
        assert key in r.record
    assert r.record["grid"] == 24 and r.record["shape"] == [20, 24, 18]
    assert r.record["seconds"] > 0


def _front(tmp_path, rows):
    path = tmp_path / "front.json"
    path.write_text(json.dumps({"grids": rows}))
    return path


def test_auto_takes_the_fastest_method_above_the_bar_at_the_nearest_grid(tmp_path):
    front = _front(
        tmp_path,
        {
            "64": {
                "mc-8": {"ssim2d": 0.85, "seconds": 0.01},
                "mc-16": {"ssim2d": 0.91, "seconds": 0.02},
                "mc-64": {"ssim2d": 0.97, "seconds": 0.08},
            },
            "128": {
                "mc-16": {"ssim2d": 0.88, "seconds": 0.1},
                "mc-32": {"ssim2d": 0.93, "seconds": 0.2},
            },
        },
    )
    assert choose_method((50, 70, 60), min_ssim=0.90, front=front)[0] == "mc-16"
    assert choose_method((100, 120, 110), min_ssim=0.90, front=front)[0] == "mc-32"
    method, why = choose_method((100, 120, 110), min_ssim=0.90, front=front)
    assert "grid 128" in why and "0.93" in why
    assert choose_method((50, 70, 60), front=front)[0] == "mc-64"  # the default bar, 0.95
    assert choose_method((10, 10, 10), min_ssim=0.99, front=front)[0] == "mc"


def test_auto_breaks_a_near_tie_in_time_by_quality(tmp_path):
    front = _front(
        tmp_path,
        {
            "64": {
                "mc-64": {"ssim2d": 0.96, "seconds": 0.100},
                "mc-128": {"ssim2d": 0.98, "seconds": 0.105},  # within 10 %: tied, better
                "mc-256": {"ssim2d": 0.99, "seconds": 0.200},  # not tied
            }
        },
    )
    assert choose_method((64, 64, 64), front=front)[0] == "mc-128"


def test_auto_without_a_benchmark_is_one_clear_error(tmp_path):
    with pytest.raises(DvaoError, match="no usable committed benchmark"):
        choose_method((8, 8, 8), front=tmp_path / "missing.json")


def test_the_front_doors_doctests():
    import doctest

    import dvao.infer
    import dvao.nn.denoiser

    for module in (dvao.infer, dvao.nn.denoiser):
        failed, attempted = doctest.testmod(module)
        assert attempted >= 1 and failed == 0, module.__name__


def test_a_benchmark_of_a_few_methods_merges_into_the_front_method_by_method(tmp_path):
    from dvao.bench.quality import write_front

    front = _front(
        tmp_path,
        {
            "64": {
                "mc-8": {"ssim2d": 0.85, "seconds": 0.01},
                "mc-64": {"ssim2d": 0.97, "seconds": 0.08},
            }
        },
    )
    summary = {"64": {"mc-64": {"ssim2d": 0.96, "mse": 1e-4, "seconds": 0.07}}, "native": {}}
    write_front(
        front, summary, {"cpu": "x"}, "bench quality --methods mc-64", "2026-12-16T01:40:00Z"
    )
    doc = json.loads(front.read_text())
    assert doc["grids"]["64"]["mc-8"] == {"ssim2d": 0.85, "seconds": 0.01}  # kept
    assert doc["grids"]["64"]["mc-64"]["seconds"] == 0.07  # replaced
    assert doc["grids"]["64"]["mc-64"]["measured"] == "2026-12-16T01:40:00Z"
    assert doc["commands"] == ["bench quality --methods mc-64"]
    assert choose_method((64, 64, 64), front=front)[0] == "mc-64"


def test_the_front_door_refuses_hours_of_work_unless_allowed_and_warns_before_minutes():
    """The Python API has the CLI's work guard (one check, dvao.infer)."""
    from dvao.infer import MAX_WORK, check_work, settings_for

    rng = np.random.default_rng(0)
    far = normalize(Volume(rng.random((128, 128, 128), np.float32), spacing=(50.0, 1.0, 1.0)))
    tf = TransferFunction([(0.0, 0.0), (0.5, 0.5), (1.0, 0.9)], [])
    with pytest.raises(DvaoError, match="allow slow work"):
        ambient_occlusion(far, tf, "mc-4096")
    work, _ = check_work(
        far.shape, far.spacing, settings_for(parse_method("mc-4096")), allow_slow=True
    )
    assert work > MAX_WORK
    long = normalize(Volume(rng.random((128, 128, 128), np.float32), spacing=(30.0, 1.0, 1.0)))
    _, warning = check_work(long.shape, long.spacing, settings_for(parse_method("mc")))
    assert warning is not None and "the work of the 128³ ground truth" in warning


def test_a_step_as_long_as_the_rays_is_refused(scan):
    v, tf = scan
    with pytest.raises(DvaoError, match="as long as the rays"):
        ambient_occlusion(v, tf, "mc-4@1e9")
    with pytest.raises(DvaoError, match="as long as the rays"):
        ambient_occlusion(v, tf, "lao-8", step=1e9)
