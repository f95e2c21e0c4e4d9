"""The six transfer-function injection strategies (paper Sect. 3.4, Fig. 6) behind one interface.

A strategy decides three things about the common U-Net (:mod:`dvao.nn.unet`):

* which volume the encoder reads (:attr:`Injection.encoder_input`: the intensity volume, or the
  opacity volume for *preclassified*);
* what it adds to the encoder's output before decoding (:meth:`Injection.inject`): opacity
  channels on every skip and the latent (*global concatenation*), the TF descriptor on the 1³
  latent (*latent concatenation*), or nothing;
* whether the decoder's normalisation layers are AdaIN layers fed with the TF descriptor
  (:attr:`Injection.descriptor_size`).

Everything a strategy adds happens after the encoder, so for every strategy but *preclassified* a
TF change re-runs only the TF extractor and the decoder (:meth:`dvao.nn.unet.DVAONet.decode`).

Inputs, by name: ``intensity`` and ``opacity`` ``[B, 1, N, N, N]``; ``tf_texture`` ``[B, R]``;
``tf_points`` ``[B, P, 2]`` with ``tf_points_mask`` ``[B, P]`` (True = a real point).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from dvao.nn.blocks import downsample
from dvao.nn.config import STRATEGIES, ModelConfig
from dvao.nn.extractors import PointExtractor, TextureExtractor


@dataclass
class Encoding:
    """What the encoder produced for one input volume: cache it to change only the TF.

    Attributes:
        skips: encoder ConvBlock outputs at levels N³, (N/2)³, …, 2³ (finest first).
        latent: the 1³ ConvBlock output ``[B, C, 1, 1, 1]``.
        level: ``[B, 2]``, the input volume's mean and its logarithm (the ``level="adain"``
            variant of :class:`~dvao.nn.config.ModelConfig`), else None.
    """

    skips: list[torch.Tensor]
    latent: torch.Tensor
    level: torch.Tensor | None = None


class Injection(nn.Module):
    """Base class: the interface every strategy implements."""

    name: str = ""
    inputs: tuple[str, ...] = ()
    """Every input that a full forward pass needs."""
    encoder_input: str = "intensity"
    """The volume the encoder reads: "intensity" or "opacity"."""
    skip_channels: int = 0
    """Channels added to every skip connection and to the latent."""
    latent_channels: int = 0
    """Channels added to the latent only."""
    descriptor_size: int | None = None
    """TF descriptor length fed to the decoder's AdaIN layers, or None for plain IN."""

    @property
    def decode_inputs(self) -> tuple[str, ...]:
        """The inputs :meth:`inject` (and so :meth:`DVAONet.decode`) needs."""
        return tuple(n for n in self.inputs if n != self.encoder_input)

    def inject(
        self, encoding: Encoding, **tf: torch.Tensor
    ) -> tuple[Encoding, torch.Tensor | None]:
        """Return the encoding the decoder reads and the AdaIN descriptor (or None)."""
        return encoding, None


class Preclassified(Injection):
    """Fig. 6a, green: the encoder reads the opacity volume ``τ(x)`` instead of the intensity."""

    name = "preclassified"
    inputs = ("opacity",)
    encoder_input = "opacity"


class GlobalConcat(Injection):
    """Fig. 6a, blue: the opacity volume, downsampled to every level, joins every skip.

    The encoder reads the intensity; the opacity pyramid (made with the network's own
    downsampling, trilinear by default as in the paper) is concatenated with each encoder
    ConvBlock's output, including the 1³ latent, so it reaches the decoder at every scale through
    the skip connections. The encoder itself does not see the opacity, which keeps it TF-free.
    """

    name = "global-concat"
    inputs = ("intensity", "opacity")
    skip_channels = 1

    def __init__(self, mode: str) -> None:
        super().__init__()
        self.mode = mode

    def inject(
        self, encoding: Encoding, **tf: torch.Tensor
    ) -> tuple[Encoding, torch.Tensor | None]:
        level = tf["opacity"]
        skips = []
        for skip in encoding.skips:
            skips.append(torch.cat([skip, level.to(skip.dtype)], dim=1))
            level = downsample(level, self.mode)
        latent = torch.cat([encoding.latent, level.to(encoding.latent.dtype)], dim=1)
        return Encoding(skips, latent), None


def _extractor(kind: str, config: ModelConfig) -> nn.Module:
    if kind == "texture":
        return TextureExtractor(config.descriptor_size)
    return PointExtractor(config.descriptor_size)


def _tf_inputs(kind: str) -> tuple[str, ...]:
    return ("tf_texture",) if kind == "texture" else ("tf_points", "tf_points_mask")


def _descriptor(extractor: nn.Module, kind: str, tf: dict[str, torch.Tensor]) -> torch.Tensor:
    if kind == "texture":
        return extractor(tf["tf_texture"])
    return extractor(tf["tf_points"], tf["tf_points_mask"])


class LatentConcat(Injection):
    """Fig. 6b, green: the TF descriptor is concatenated with the 1³ latent vector."""

    def __init__(self, kind: str, config: ModelConfig) -> None:
        super().__init__()
        self.kind = kind
        self.name = f"latent-concat-{kind}"
        self.inputs = ("intensity",) + _tf_inputs(kind)
        self.latent_channels = config.descriptor_size
        self.extractor = _extractor(kind, config)

    def inject(
        self, encoding: Encoding, **tf: torch.Tensor
    ) -> tuple[Encoding, torch.Tensor | None]:
        d = _descriptor(self.extractor, self.kind, tf)
        latent = encoding.latent
        latent = torch.cat([latent, d.to(latent.dtype)[:, :, None, None, None]], dim=1)
        return Encoding(encoding.skips, latent), None


class AdaIN(Injection):
    """Fig. 6b, blue: every decoder normalisation is AdaIN, modulated by the TF descriptor."""

    def __init__(self, kind: str, config: ModelConfig) -> None:
        super().__init__()
        self.kind = kind
        self.name = f"adain-{kind}"
        self.inputs = ("intensity",) + _tf_inputs(kind)
        self.descriptor_size = config.descriptor_size
        self.extractor = _extractor(kind, config)

    def inject(
        self, encoding: Encoding, **tf: torch.Tensor
    ) -> tuple[Encoding, torch.Tensor | None]:
        return encoding, _descriptor(self.extractor, self.kind, tf)


def build_injection(config: ModelConfig) -> Injection:
    """The strategy named by ``config.injection`` (:data:`dvao.nn.config.STRATEGIES`)."""
    strategy = STRATEGIES[config.injection]
    if strategy.mechanism == "preclassified":
        return Preclassified()
    if strategy.mechanism == "global-concat":
        return GlobalConcat(config.downsample)
    if strategy.mechanism == "latent-concat":
        return LatentConcat(strategy.extractor, config)
    return AdaIN(strategy.extractor, config)
