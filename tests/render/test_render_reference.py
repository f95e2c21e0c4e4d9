"""The renderer against a plain one-ray-at-a-time implementation of docs/rendering.md.

The reference below is written from the documentation only: camera formulas, slab test,
sample placement, trilinear reads (scipy, voxel-centre index ``p/s − 0.5``, edge clamping),
TF lookup, opacity correction, two-sided Blinn–Phong with AO on the ambient term, sequential
front-to-back compositing with early termination.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from dvao.render import Camera, RenderSettings, render
from dvao.tf import TransferFunction, lookup


def _smooth_volume(rng, shape):
    v = ndimage.gaussian_filter(rng.random(shape), 1.5)
    return ((v - v.min()) / (v.max() - v.min())).astype(np.float32)


def _tf():
    return TransferFunction(
        [[0.0, 0.0], [0.35, 0.0], [0.5, 0.6], [0.62, 0.1], [0.75, 0.9], [1.0, 0.9]],
        [[0.0, 0.9, 0.2, 0.1], [0.5, 0.2, 0.8, 0.3], [1.0, 0.95, 0.95, 1.0]],
    )


def _trilinear(data, idx):
    """Trilinear read at continuous indices ``idx`` (3, n) in [z, y, x], edge values clamped."""
    return ndimage.map_coordinates(data.astype(np.float64), idx, order=1, mode="nearest")


def reference_render(vol, spacing, tf, ao, cam: Camera, st: RenderSettings):
    spacing = np.asarray(spacing, dtype=np.float64)
    s = spacing / spacing.min()  # (sz, sy, sx)
    Z, Y, X = vol.shape
    B = np.array([X * s[2], Y * s[1], Z * s[0]])
    gz, gy, gx = np.gradient(vol.astype(np.float64), s[0], s[1], s[2])
    lut_a = tf.lookup_table(st.texels)
    lut_c = tf.color_table(st.texels)
    occ = None if ao is None else 1.0 - ao.astype(np.float64)
    a, e = math.radians(cam.azimuth), math.radians(cam.elevation)
    w = np.array([math.sin(a) * math.cos(e), -math.cos(a) * math.cos(e), math.sin(e)])
    right = np.array([math.cos(a), math.sin(a), 0.0])
    up = np.cross(right, -w)
    centre, radius = B / 2, np.linalg.norm(B) / 2
    dist = cam.zoom * radius / math.sin(math.radians(cam.fov) / 2)
    light = None if st.light is None else np.array(st.light) / np.linalg.norm(st.light)
    W, H = st.width, st.height
    image = np.zeros((H, W, 3))
    for row in range(H):
        for col in range(W):
            u = (2 * (col + 0.5) / W - 1) * W / H
            v = 1 - 2 * (row + 0.5) / H
            if cam.projection == "perspective":
                o = centre + dist * w
                d = -w + math.tan(math.radians(cam.fov) / 2) * (u * right + v * up)
                d /= np.linalg.norm(d)
            else:
                o = centre + dist * w + cam.zoom * radius * (u * right + v * up)
                d = -w
            with np.errstate(divide="ignore", invalid="ignore"):
                t0, t1 = (0 - o) / d, (B - o) / d
            t0 = np.where(np.isnan(t0), -np.inf, t0)
            t1 = np.where(np.isnan(t1), np.inf, t1)
            t_near = max(np.minimum(t0, t1).max(), 0.0)
            t_far = np.maximum(t0, t1).min()
            color, trans = np.zeros(3), 1.0
            if t_far > t_near:
                n = max(0, math.ceil((t_far - t_near) / st.step - st.start_offset))
                t = t_near + (np.arange(n) + st.start_offset) * st.step
                p = o[None] + t[:, None] * d[None]  # (n, 3) world x, y, z
                idx = np.stack([p[:, 2] / s[0], p[:, 1] / s[1], p[:, 0] / s[2]]) - 0.5
                val = _trilinear(vol, idx)
                g = np.stack([_trilinear(gx, idx), _trilinear(gy, idx), _trilinear(gz, idx)], 1)
                if occ is not None:
                    cell = B / np.array(occ.shape[::-1])  # AO voxel size, x, y, z
                    aidx = np.stack([p[:, 2] / cell[2], p[:, 1] / cell[1], p[:, 0] / cell[0]]) - 0.5
                    o_s = _trilinear(occ, aidx)
                for k in range(n):
                    if trans <= 1 - st.early_stop:
                        break
                    alpha = float(lookup(lut_a, np.float32(val[k])))
                    rgb = np.array(
                        [lookup(lut_c[:, c], np.float32(val[k])) for c in range(3)],
                        dtype=np.float64,
                    )
                    alpha = 1 - (1 - alpha) ** (st.step / st.reference_step)
                    ao_s = 1.0 if occ is None else 1 - st.ao_strength * o_s[k]
                    if st.shading:
                        view = -d
                        lvec = view if light is None else light
                        gn = np.linalg.norm(g[k])
                        if gn < 1e-6:
                            diff, spec = 1.0, 0.0
                        else:
                            nrm = -g[k] / gn
                            if nrm @ view < 0:
                                nrm = -nrm
                            h = (lvec + view) / np.linalg.norm(lvec + view)
                            diff = max(nrm @ lvec, 0.0)
                            spec = max(nrm @ h, 0.0) ** st.shininess
                        c = rgb * (st.ambient * ao_s + st.diffuse * diff) + st.specular * spec
                    else:
                        c = rgb * ao_s
                    c = np.clip(c, 0, 1)
                    color += trans * alpha * c
                    trans *= 1 - alpha
            image[row, col] = color + trans * np.asarray(st.background)
    return image


CASES = [
    ("perspective-headlight", Camera(azimuth=35, elevation=20, zoom=0.8), {}),
    (
        "orthographic-light",
        Camera(azimuth=-60, elevation=-30, zoom=0.7, projection="orthographic"),
        {"light": (0.3, -1.0, 0.5)},
    ),
    ("inside-box", Camera(azimuth=10, elevation=5, zoom=0.2, fov=60), {}),
    (
        "unshaded-strength",
        Camera(azimuth=200, elevation=45, zoom=0.75),
        {"shading": False, "ao_strength": 0.6, "step": 0.7},
    ),
    (
        "early-stop",
        Camera(azimuth=90, elevation=0, zoom=0.75),
        {"early_stop": 0.6, "start_offset": 0.2},
    ),
]


@pytest.mark.parametrize("name,camera,extra", CASES, ids=[c[0] for c in CASES])
def test_matches_plain_reference(rng, name, camera, extra):
    vol = _smooth_volume(rng, (9, 11, 13))
    spacing = (2.5, 1.4, 1.0)
    ao = _smooth_volume(rng, (5, 6, 4))  # another grid over the same box
    settings = RenderSettings(
        width=14, height=10, background=(0.2, 0.3, 0.4), chunk_rays=37, block_steps=5, **extra
    )
    got = render(vol, spacing, _tf(), ao=ao, camera=camera, settings=settings)
    want = reference_render(vol, spacing, _tf(), ao, camera, settings)
    assert np.abs(got - want).max() < 2e-4
    assert np.ptp(want) > 0.1  # the scene is not trivially empty


def test_matches_reference_with_ao_on_the_intensity_grid(rng):
    vol = _smooth_volume(rng, (8, 10, 12))
    ao = _smooth_volume(rng, (8, 10, 12))
    camera = Camera(azimuth=-20, elevation=60, zoom=0.8)
    settings = RenderSettings(width=12, height=12, ao_strength=0.8)
    got = render(vol, (1, 1, 1), _tf(), ao=ao, camera=camera, settings=settings)
    want = reference_render(vol, (1, 1, 1), _tf(), ao, camera, settings)
    assert np.abs(got - want).max() < 2e-4
