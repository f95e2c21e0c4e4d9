"""The notebook API (`import dvao`): the README's example runs as written, the doctests hold."""

from __future__ import annotations

import doctest
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def test_the_readme_example_runs_on_the_built_in_sample(tmp_path):
    import dvao.samples

    text = (REPO / "README.md").read_text()
    code = re.search(r"## From Python\n\n```python\n(.*?)```", text, re.S).group(1)
    assert len(code.strip().splitlines()) == 5
    code = code.replace('"scan.nii.gz"', repr(str(dvao.samples.SAMPLE_VOLUME)))
    code = code.replace('"image.png"', repr(str(tmp_path / "image.png")))
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    from dvao.render import read_png

    image = read_png(tmp_path / "image.png")
    assert image.shape[:2] == (512, 512) and image.mean() > 0.01  # it shows the volume


def test_the_api_doctests():
    import dvao.api

    failed, attempted = doctest.testmod(dvao.api)
    assert attempted >= 8 and failed == 0


def test_import_dvao_is_light_and_exposes_the_api():
    code = "import sys, dvao; assert 'torch' not in sys.modules; print(sorted(dvao.API))"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    import dvao

    assert callable(dvao.ambient_occlusion) and callable(dvao.load_volume)
    with pytest.raises(AttributeError):
        dvao.no_such_function  # noqa: B018


def test_read_tf_re_expresses_data_units_on_the_volume():
    import dvao

    v = dvao.load_volume(dvao.samples.SAMPLE_VOLUME, window=(-1024, 1024))
    tf = dvao.read_tf("ct-bone", v)  # 150 HU → 0, 400 HU → 0.35 (dvao.tf.presets)
    for hu, opacity in ((150, 0.0), (400, 0.35)):
        x = (hu + 1024) / 2048
        assert float(np.interp(x, *tf.opacity_points.T)) == pytest.approx(opacity, abs=1e-6)


def test_the_api_takes_what_a_notebook_holds_or_says_what_to_pass():
    """An ndarray volume and a preset name work; anything else is a TypeError
    that names what to pass (it was an AttributeError on 'meta')."""
    import numpy as np
    import pytest

    import dvao

    z, y, x = np.mgrid[:20, :20, :20]
    ball = (400 - (x - 10) ** 2 - (y - 10) ** 2 - (z - 10) ** 2).astype(np.float32)
    r = dvao.ambient_occlusion(ball, "ramp", "mc-4")
    assert r.ao.shape == (20, 20, 20) and r.ao.min() < 1.0
    assert dvao.render_image(ball, "ramp", ao=r.ao, size=(16, 16)).shape == (16, 16, 3)
    assert dvao.random_tf(ball, seed=1).meta["seed"] == 1
    for bad in (None, [1, 2, 3], np.zeros((4, 4))):
        with pytest.raises(TypeError, match="volume"):
            dvao.ambient_occlusion(bad, "ramp", "mc-4")
    with pytest.raises(TypeError, match="tf must be"):
        dvao.ambient_occlusion(ball, 42, "mc-4")
    with pytest.raises(TypeError, match="volume"):
        dvao.render_image(None, "ramp")
