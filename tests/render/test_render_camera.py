"""Camera: the orbit frame, and where features of an asymmetric volume land in the image."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dvao.render import Camera, RenderSettings, generate_rays, render
from dvao.render.camera import camera_frame, eye_distance
from dvao.tf import TransferFunction

BOX = (32.0, 32.0, 32.0)
TF = TransferFunction([[0, 0], [0.5, 0], [0.6, 1], [1, 1]])


@pytest.mark.parametrize("az,el", [(0, 0), (90, 0), (33, -71), (-150, 89.9), (10, 90)])
def test_frame_is_orthonormal_and_right_handed(az, el):
    w, right, up = (np.array(v) for v in camera_frame(Camera(azimuth=az, elevation=el)))
    frame = np.stack([right, up, w])
    np.testing.assert_allclose(frame @ frame.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.cross(right, up), w, atol=1e-12)  # forward = −w into the screen


def test_named_views():
    w, right, up = camera_frame(Camera(azimuth=0, elevation=0))
    np.testing.assert_allclose([w, right, up], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    w, right, up = camera_frame(Camera(azimuth=90, elevation=0))
    np.testing.assert_allclose([w, right, up], [[1, 0, 0], [0, 1, 0], [0, 0, 1]], atol=1e-12)
    w, right, up = camera_frame(Camera(azimuth=0, elevation=90))
    np.testing.assert_allclose([w, right, up], [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-12)


def test_centre_ray_hits_the_box_centre_and_zoom_one_frames_the_sphere():
    cam = Camera(azimuth=40, elevation=25, fov=40)
    o, d = generate_rays(cam, BOX, 1, 1, dtype=torch.float64)
    t = np.dot(np.array(BOX) / 2 - o[0].numpy(), d[0].numpy())
    np.testing.assert_allclose(o[0].numpy() + t * d[0].numpy(), np.array(BOX) / 2, atol=1e-9)
    # The bounding sphere (radius r) is tangent to the top edge of the view at zoom 1.
    r = 0.5 * math.sqrt(3 * 32.0**2)
    assert math.asin(r / eye_distance(cam, BOX)) == pytest.approx(math.radians(20))


def _blob_volume(centre_xyz, n=32, radius=3.0):
    z, y, x = np.mgrid[0:n, 0:n, 0:n] + 0.5
    cx, cy, cz = centre_xyz
    return (np.sqrt((x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2) < radius).astype(np.float32)


def _project(point, cam: Camera, width, height):
    """Pixel (col, row) of a world point, from the documented camera model."""
    w, right, up = (np.array(v) for v in camera_frame(cam))
    eye = np.array(BOX) / 2 + eye_distance(cam, BOX) * w
    rel = np.asarray(point) - eye
    depth = rel @ -w
    if cam.projection == "perspective":
        tan = math.tan(math.radians(cam.fov) / 2)
        u, v = rel @ right / (depth * tan), rel @ up / (depth * tan)
    else:
        r = 0.5 * np.linalg.norm(BOX)
        u, v = rel @ right / (cam.zoom * r), rel @ up / (cam.zoom * r)
    col = ((u * height / width) + 1) * width / 2 - 0.5
    row = (1 - v) * height / 2 - 0.5
    return col, row


def _centroid(alpha):
    rows, cols = np.mgrid[0 : alpha.shape[0], 0 : alpha.shape[1]]
    return (alpha * cols).sum() / alpha.sum(), (alpha * rows).sum() / alpha.sum()


@pytest.mark.parametrize(
    "cam",
    [
        Camera(azimuth=0, elevation=0, zoom=0.6),
        Camera(azimuth=90, elevation=0, zoom=0.6),
        Camera(azimuth=0, elevation=90, zoom=0.6),
        Camera(azimuth=-35, elevation=40, zoom=0.6, fov=50),
        Camera(azimuth=90, elevation=0, zoom=0.6, projection="orthographic"),
    ],
    ids=["az0", "az90", "top", "oblique", "ortho-az90"],
)
def test_asymmetric_blob_lands_where_projected(cam):
    centre = (24.0, 10.0, 22.0)  # +x, −y, +z of the box centre (16, 16, 16)
    st = RenderSettings(width=48, height=40, shading=False, step=0.25)
    _, alpha = render(
        _blob_volume(centre), (1, 1, 1), TF, camera=cam, settings=st, return_alpha=True
    )
    col, row = _centroid(alpha)
    want_col, want_row = _project(centre, cam, 48, 40)
    assert abs(col - want_col) < 0.5 and abs(row - want_row) < 0.5


def test_named_views_put_the_blob_on_the_expected_side():
    st = RenderSettings(width=32, height=32, shading=False)
    vol = _blob_volume((26.0, 16.0, 16.0))  # on the +x side
    _, a0 = render(
        vol, (1, 1, 1), TF, camera=Camera(azimuth=0, zoom=0.6), settings=st, return_alpha=True
    )
    _, a90 = render(
        vol, (1, 1, 1), TF, camera=Camera(azimuth=90, zoom=0.6), settings=st, return_alpha=True
    )
    assert _centroid(a0)[0] > 20  # azimuth 0 looks along +y: +x is on the right
    assert abs(_centroid(a90)[0] - 15.5) < 0.5  # azimuth 90 looks along −x: blob in the middle
    top = _blob_volume((16.0, 26.0, 16.0))  # on the +y side
    _, at = render(
        top, (1, 1, 1), TF, camera=Camera(elevation=90, zoom=0.6), settings=st, return_alpha=True
    )
    assert _centroid(at)[1] < 11  # seen from above, +y is up in the image


def test_anisotropic_spacing_stretches_the_box():
    # 16 slices of 2 mm look like a cube of 32 world units from the front.
    vol = np.ones((16, 32, 32), np.float32)
    st = RenderSettings(width=40, height=40, shading=False)
    cam = Camera(azimuth=0, elevation=0, zoom=0.6, projection="orthographic")
    _, alpha = render(vol, (2.0, 1.0, 1.0), TF, camera=cam, settings=st, return_alpha=True)
    covered = alpha > 0.5
    rows, cols = np.nonzero(covered)
    assert (rows.max() - rows.min()) == (cols.max() - cols.min())
