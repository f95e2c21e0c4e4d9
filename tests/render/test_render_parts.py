"""The renderer's parts against independent implementations."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import ndimage

from dvao.render.compositing import composite, correct_opacity
from dvao.render.raymarch import ray_box
from dvao.render.settings import RenderSettings
from dvao.render.textures import classify_samples, prepare_textures, sample_volume, world_box
from dvao.tf import TransferFunction, lookup

TF = TransferFunction(
    [[0, 0], [0.3, 0.2], [0.7, 0.9], [1, 0.5]],
    [[0, 0.1, 0.2, 0.3], [0.5, 1, 0, 0.5], [1, 0.2, 0.9, 0.4]],
)


@pytest.mark.parametrize("spacing", [(1, 1, 1), (2.5, 1.4, 1.4), (3, 0.84, 0.84)])
def test_grid_sample_is_trilinear_at_voxel_centre_indices(rng, spacing):
    vol = rng.random((5, 7, 9)).astype(np.float32)
    tex = prepare_textures(torch.from_numpy(vol), spacing, TF, None, RenderSettings(shading=True))
    box = np.array(world_box(vol.shape, spacing))
    s = np.array(spacing) / min(spacing)  # (sz, sy, sx)
    points = rng.random((500, 3)) * box  # world (x, y, z) inside the box, edges included
    points[:3] = [[0, 0, 0], box, 0.5 * np.array([s[2], s[1], s[0]])]  # corners, voxel 0 centre
    got = sample_volume(tex, torch.from_numpy(points.astype(np.float32)))
    idx = np.stack([points[:, 2] / s[0], points[:, 1] / s[1], points[:, 0] / s[2]]) - 0.5
    want = ndimage.map_coordinates(vol.astype(np.float64), idx, order=1, mode="nearest")
    np.testing.assert_allclose(got["intensity"].numpy(), want, atol=1e-5)
    assert got["intensity"][2] == pytest.approx(vol[0, 0, 0], abs=1e-6)
    # The gradient channels are central differences per world unit, read the same way.
    gz, gy, gx = np.gradient(vol.astype(np.float64), *s)
    for axis, g in enumerate((gx, gy, gz)):
        want_g = ndimage.map_coordinates(g, idx, order=1, mode="nearest")
        np.testing.assert_allclose(got["gradient"][axis].numpy(), want_g, atol=1e-4)


def test_occlusion_on_a_coarser_grid_covers_the_same_box(rng):
    vol = rng.random((8, 8, 8)).astype(np.float32)
    ao = rng.random((3, 4, 5)).astype(np.float32)
    tex = prepare_textures(
        torch.from_numpy(vol), (2, 1, 1), TF, torch.from_numpy(ao), RenderSettings(shading=False)
    )
    box = np.array(world_box(vol.shape, (2, 1, 1)))  # (8, 8, 16)
    points = rng.random((300, 3)) * box
    got = sample_volume(tex, torch.from_numpy(points.astype(np.float32)))["occlusion"].numpy()
    cell = box / np.array([5, 4, 3])
    idx = np.stack([points[:, 2] / cell[2], points[:, 1] / cell[1], points[:, 0] / cell[0]]) - 0.5
    want = ndimage.map_coordinates(1.0 - ao.astype(np.float64), idx, order=1, mode="nearest")
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_classification_reads_the_tf_tables_linearly(rng):
    v = np.concatenate([rng.random(1000), [0.0, 1.0, -0.2, 1.3]]).astype(np.float32)
    lut = torch.from_numpy(np.concatenate([TF.color_table(), TF.lookup_table()[:, None]], 1).T)
    rgba = classify_samples(lut, torch.from_numpy(v)).numpy().T
    np.testing.assert_allclose(rgba[:, 3], lookup(TF.lookup_table(), v), atol=1e-6)
    np.testing.assert_allclose(rgba[:, 3], TF.opacity(np.clip(v, 0, 1)), atol=1e-3)
    np.testing.assert_allclose(rgba[:, :3], TF.color(np.clip(v, 0, 1)), atol=1e-3)


def test_opacity_correction_composes_over_steps():
    a = torch.tensor([0.0, 0.1, 0.5, 0.99, 1.0], dtype=torch.float64)
    half = correct_opacity(a, 0.5)
    # Two half steps absorb what one full step does.
    np.testing.assert_allclose((1 - (1 - half) ** 2).numpy(), a.numpy(), atol=1e-12)
    assert correct_opacity(a, 1.0) is a


def _sequential(color, alpha, trans0, early_stop):
    out = np.zeros((len(alpha), 3))
    trans = trans0.copy()
    for r in range(len(alpha)):
        for k in range(alpha.shape[1]):
            if trans[r] <= 1 - early_stop:
                break
            out[r] += trans[r] * alpha[r, k] * color[r, k]
            trans[r] *= 1 - alpha[r, k]
    return out, trans


@pytest.mark.parametrize("early_stop", [1.0, 0.99, 0.7])
def test_composite_equals_the_sequential_loop(rng, early_stop):
    color = rng.random((50, 12, 3))
    alpha = rng.random((50, 12)) ** 3
    trans0 = rng.random(50) * 0.8 + 0.2
    added, trans = composite(
        torch.from_numpy(color), torch.from_numpy(alpha), torch.from_numpy(trans0), early_stop
    )
    want_c, want_t = _sequential(color, alpha, trans0, early_stop)
    np.testing.assert_allclose(added.numpy(), want_c, atol=1e-12)
    np.testing.assert_allclose(trans.numpy(), want_t, atol=1e-12)


def test_ray_box_entry_and_exit():
    box = (4.0, 2.0, 3.0)
    o = torch.tensor([[-1.0, 1.0, 1.5], [2.0, 1.0, 1.5], [-1.0, 5.0, 1.5], [0.0, 0.0, 10.0]])
    d = torch.tensor([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    t_in, t_out = ray_box(o, d, box)
    np.testing.assert_allclose(t_in.numpy()[[0, 1, 3]], [1.0, 0.0, 7.0])  # inside: entry 0
    np.testing.assert_allclose(t_out.numpy()[[0, 1, 3]], [5.0, 1.0, 10.0])
    assert t_out[2] <= t_in[2]  # passes beside the box


def _blob_scene(rng):
    vol = np.zeros((20, 24, 28), np.float32)
    vol[3:8, 15:21, 4:9] = rng.random((5, 6, 5))
    vol[12, 5, 20] = 1.0  # a lone voxel: only interpolation reaches the TF's support
    tf = TransferFunction(
        [[0, 0], [0.2, 0], [0.3, 0.8], [0.4, 0]], [[0, 1, 0.5, 0], [1, 0, 0.5, 1]]
    )
    return vol, tf


def test_visible_box_is_conservative(rng):
    vol, tf = _blob_scene(rng)
    tex = prepare_textures(torch.from_numpy(vol), (1.5, 1, 1), tf, None, RenderSettings())
    (x0, y0, z0), (x1, y1, z1) = tex.visible
    box = np.array(tex.box)
    assert (x1 - x0) * (y1 - y0) * (z1 - z0) < 0.7 * box.prod()  # something is skipped
    points = rng.random((200_000, 3)) * box
    outside = ~((points >= [x0, y0, z0]) & (points <= [x1, y1, z1])).all(axis=1)
    values = sample_volume(tex, torch.from_numpy(points[outside].astype(np.float32)))["intensity"]
    alpha = classify_samples(tex.lut[3:], values)[0]
    assert outside.sum() > 10_000 and float(alpha.max()) == 0.0
    # The lone voxel (1.0) and its empty neighbours are transparent, but samples between them
    # (intensity 0.3) are not: the box reaches it.
    assert tf.opacity(1.0) == 0 and tf.opacity(0.3) > 0
    assert x0 <= 20.5 <= x1 and y0 <= 5.5 <= y1 and z0 <= 12.5 * 1.5 <= z1
    empty = TransferFunction([[0, 0], [1, 0]])
    assert (
        prepare_textures(torch.from_numpy(vol), (1, 1, 1), empty, None, RenderSettings()).visible
        is None
    )


@pytest.mark.parametrize("shading", [True, False])
def test_empty_space_skipping_changes_no_pixel(rng, shading):
    from dvao.render import Camera, generate_rays
    from dvao.render.raymarch import march

    vol, tf = _blob_scene(rng)
    st = RenderSettings(width=40, height=32, shading=shading, block_steps=8)
    tex = prepare_textures(torch.from_numpy(vol), (1.5, 1, 1), tf, None, st)
    o, d = generate_rays(Camera(azimuth=20, elevation=30, zoom=0.6), tex.box, 40, 32)
    skipped = march(tex, o, d, st)
    tex.visible = ((0.0, 0.0, 0.0), tex.box)
    full = march(tex, o, d, st)
    assert float(full[1].min()) < 0.5  # the blob is in view
    for a, b in zip(skipped, full):
        np.testing.assert_allclose(a.numpy(), b.numpy(), atol=1e-6)
