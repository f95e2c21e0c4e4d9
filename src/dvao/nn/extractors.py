"""TF extractors: learned fixed-length descriptors of a transfer function (paper Sect. 3.3, Fig. 3).

* :class:`PointExtractor` (Fig. 3a) reads the TF's opacity point set ``S`` — an unordered set of
  ``(intensity, opacity)`` pairs of varying size, passed as a padded batch with a mask.
* :class:`TextureExtractor` (Fig. 3b) reads the discretised TF texture ``T`` (4096 texels).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from dvao.nn.blocks import InstanceNorm


class PointExtractor(nn.Module):
    """PointNet-like extractor: three shared per-point MLPs (to 64 features), then max pooling.

    Each point is mapped by the same layers (``Linear → Mish``, three times: 2 → 64 → 64 →
    ``descriptor_size``), and the set is reduced by a max over its valid points, so the
    descriptor does not depend on the points' order or on the padding.
    """

    def __init__(self, descriptor_size: int = 64, hidden: int = 64) -> None:
        super().__init__()
        self.mlp = nn.Sequential(
            nn.Linear(2, hidden),
            nn.Mish(),
            nn.Linear(hidden, hidden),
            nn.Mish(),
            nn.Linear(hidden, descriptor_size),
            nn.Mish(),
        )

    def forward(self, points: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``points [B, P, 2]``, ``mask [B, P]`` (True = a real point) → descriptor ``[B, D]``."""
        features = self.mlp(points.float())
        features = features.masked_fill(~mask.bool()[..., None], float("-inf"))
        return features.amax(dim=1)


class TextureExtractor(nn.Module):
    """1D-CNN extractor on the TF texture (Fig. 3b).

    Three blocks of ``Conv1d(kernel 5, stride 2) → IN → Mish`` with 16, 32, 32 channels take the
    4096 texels to a 32 × 512 feature, adaptive average pooling takes it to 32 × 16, and an MLP
    (512 → 64 → ``descriptor_size``) gives the descriptor. The kernel size is not stated in the
    paper; 5 with padding 2 halves the length exactly. The layer order follows the main
    network's ConvBlock (conv → IN → Mish).
    """

    def __init__(
        self, descriptor_size: int = 64, channels: tuple[int, ...] = (16, 32, 32), pooled: int = 16
    ) -> None:
        super().__init__()
        convs, norms, c_in = [], [], 1
        for c in channels:
            convs.append(nn.Conv1d(c_in, c, kernel_size=5, stride=2, padding=2))
            norms.append(InstanceNorm(c))
            c_in = c
        self.convs, self.norms = nn.ModuleList(convs), nn.ModuleList(norms)
        self.pooled = pooled
        self.mlp = nn.Sequential(
            nn.Linear(c_in * pooled, 64), nn.Mish(), nn.Linear(64, descriptor_size)
        )

    def forward(self, texture: torch.Tensor) -> torch.Tensor:
        """``texture [B, R]`` (opacity per texel) → descriptor ``[B, D]``."""
        x = texture.float()[:, None, :]
        for conv, norm in zip(self.convs, self.norms):
            x = F.mish(norm(conv(x)))
        x = F.adaptive_avg_pool1d(x, self.pooled)
        return self.mlp(x.flatten(1))
