"""TF extractors: the point extractor is a set function; the texture extractor's shapes."""

from __future__ import annotations

import pytest
import torch

from dvao.nn.extractors import PointExtractor, TextureExtractor

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_point_extractor_permutation_and_padding_invariant():
    torch.manual_seed(0)
    ext = PointExtractor(64)
    pts = torch.rand(3, 7, 2)
    mask = torch.ones(3, 7, dtype=torch.bool)
    mask[1, 5:] = False
    d = ext(pts, mask)
    assert d.shape == (3, 64)
    perm = torch.randperm(7)
    # permuting the points (mask with them) changes nothing
    torch.testing.assert_close(ext(pts[:, perm], mask[:, perm]), d)
    # padded points are ignored, whatever their values
    junk = pts.clone()
    junk[1, 5:] = 100.0
    torch.testing.assert_close(ext(junk, mask), d)
    # ... and equal the unpadded set on its own
    torch.testing.assert_close(ext(pts[1:2, :5], mask[1:2, :5]), d[1:2])
    # but moving a real point does change the descriptor
    moved = pts.clone()
    moved[0, 0] += 0.3
    assert float((ext(moved, mask) - d).detach().abs().max()) > 1e-6


def test_texture_extractor_shapes():
    torch.manual_seed(0)
    ext = TextureExtractor(64)
    x = torch.rand(2, 4096)
    feats = x[:, None]
    for conv in ext.convs:
        feats = conv(feats)
    assert feats.shape == (2, 32, 512)  # Fig. 3b: "the 32 × 512 feature"
    d = ext(x)
    assert d.shape == (2, 64)
    assert float((d[0] - d[1]).abs().max()) > 1e-6
