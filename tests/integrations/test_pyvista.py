"""``dvao.to_pyvista``: the baked volume rendered by VTK (PyVista, off screen) against ``dvao
render`` at the same camera, shading off on both (the baked colours are the picture).

Measured on the built-in sample at 64³ (mc-32 AO, 128 × 128): the two images without AO
correlate at 0.986, the AO's darkening (luminance without AO − with) at 0.89, and the mean
darkening over the volume's footprint is 0.539 in ``dvao render`` and 0.545 in VTK. They differ
where VTK's ray caster differs: it classifies the interpolated RGBA (pre-classification) and
samples its own way (a step of its own, ``AutoAdjustSampleDistances``), where ``dvao render``
classifies the interpolated intensity (post-classification, docs/rendering.md)."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv  # the optional extra dvao[pyvista]; the test extra installs it

import dvao
from dvao.render import Camera, RenderSettings, render
from dvao.render.camera import camera_frame, eye_distance
from dvao.tf import TransferFunction
from dvao.volume import Volume
from dvao.volume.resample import resize_trilinear
from dvao.volume.volume import normalize

W = 128
TF = TransferFunction([(0, 0), (0.35, 0), (0.6, 0.6), (1, 0.9)], [(0, 0.9, 0.7, 0.5), (1, 1, 1, 1)])
CAMERA = Camera(azimuth=30, elevation=20, zoom=1.2, fov=30)


def _luminance(image: np.ndarray) -> np.ndarray:
    return image[..., :3] @ np.array([0.2126, 0.7152, 0.0722])


def _vtk_image(v: Volume, ao) -> np.ndarray:
    """PyVista's off-screen rendering of the baked volume, with dvao's camera in mm."""
    grid = dvao.to_pyvista(v, TF, ao)
    assert grid.point_data["rgba"].shape == (v.data.size, 4)
    plotter = pv.Plotter(off_screen=True, window_size=(W, W))
    try:
        plotter.background_color = "black"
        plotter.add_volume(
            grid, scalars="rgba", clim=(0, 255), shade=False, opacity_unit_distance=min(v.spacing)
        )
        unit = min(v.spacing)
        box = tuple(n * s / unit for n, s in zip(reversed(v.shape), reversed(v.spacing)))
        w, _, up = camera_frame(CAMERA)
        d = eye_distance(CAMERA, box)
        corner = np.array(v.origin) - 0.5 * np.array(tuple(reversed(v.spacing)))  # box (0, B)

        def mm(p):
            return tuple(corner + np.asarray(p) * unit)

        centre = np.array(box) / 2
        plotter.camera.position = mm(centre + d * np.array(w))
        plotter.camera.focal_point = mm(centre)
        plotter.camera.up = up
        plotter.camera.view_angle = CAMERA.fov
        plotter.camera.clipping_range = (0.01 * d * unit, 3 * d * unit)
        return plotter.screenshot(return_img=True).astype(np.float64) / 255
    finally:
        plotter.close()


def test_pyvista_shows_the_ao_where_dvao_render_does():
    sample = dvao.load_volume(dvao.samples.SAMPLE_VOLUME)
    v = normalize(
        Volume(
            resize_trilinear(sample.data, (64, 64, 64)),
            spacing=(2.0, 2.0, 2.0),
            origin=(5.0, -3.0, 7.0),
        )
    )
    ao = dvao.ambient_occlusion(v, TF, "mc-32").ao
    settings = RenderSettings(width=W, height=W, shading=False)
    ref = [
        np.asarray(render(v.data, v.spacing, TF, ao=a, camera=CAMERA, settings=settings))
        for a in (None, ao)
    ]
    got = [_vtk_image(v, a) for a in (None, ao)]
    lum_ref, lum_got = [_luminance(i) for i in ref], [_luminance(i) for i in got]
    # The same view: the pictures without AO agree (geometry, camera, colours, opacity unit).
    assert np.corrcoef(lum_ref[0].ravel(), lum_got[0].ravel())[0, 1] > 0.97
    assert lum_got[0].mean() == pytest.approx(lum_ref[0].mean(), rel=0.1)
    # The AO darkens the same places by about as much.
    footprint = lum_ref[0] > 0.05
    dark_ref = (lum_ref[0] - lum_ref[1])[footprint]
    dark_got = (lum_got[0] - lum_got[1])[footprint]
    assert np.corrcoef(dark_ref, dark_got)[0, 1] > 0.8
    assert dark_got.mean() == pytest.approx(dark_ref.mean(), rel=0.1)
    assert dark_ref.mean() > 0.2  # the AO is strong enough for the check to mean something


def test_the_readme_pyvista_example_runs(tmp_path):
    """The README's PyVista lines after its Python example, off screen, on the built-in sample."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    first = re.search(r"## From Python\n\n```python\n(.*?)```", text, re.S).group(1)
    second = re.search(r"In PyVista .*?```python\n(.*?)```", text, re.S).group(1)
    assert "dvao.to_pyvista" in second and "p.show()" in second
    code = first.replace('"scan.nii.gz"', repr(str(dvao.samples.SAMPLE_VOLUME)))
    code = code.replace('"image.png"', repr(str(tmp_path / "image.png")))
    code = code.replace('"dvao")', '"mc-8")')  # the AO's method does not matter here; fast
    shot = tmp_path / "pyvista.png"
    code += second.replace("pv.Plotter()", "pv.Plotter(off_screen=True, window_size=(96, 96))")
    code = code.replace("p.show()", f"p.screenshot({str(shot)!r})")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    from dvao.render.image import read_png

    image = read_png(shot)
    assert image.shape[:2] == (96, 96) and image[..., :3].std() > 0.02  # it shows the volume
