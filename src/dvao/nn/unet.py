"""The DVAO network (paper Sect. 3.2, Fig. 2): a 3D U-Net from N³ down to 1³ and back.

Read top to bottom like Fig. 2:

1. Encoder. ConvBlock at N³ with F filters; halve the resolution (trilinear, or nearest as in the
   authors' code); ConvBlock with twice the filters (capped at ``max_filters``); … down to 1³.
   The 1³ ConvBlock uses 1×1×1 convolutions and no normalisation (see
   :class:`dvao.nn.blocks.ConvBlock`). Its output is the latent vector; the outputs at N³ … 2³
   are the skips. Together: an :class:`~dvao.nn.injection.Encoding`.
2. Injection. The strategy (:mod:`dvao.nn.injection`) adds TF information to the encoding
   and may give the decoder a TF descriptor for its AdaIN layers.
3. Decoder. From the latent: double the resolution, concatenate the skip of that level, ConvBlock
   with that level's filters; … up to N³. (There is no decoder block at 1³: the latent, with
   whatever the strategy added to it, goes straight to the 2³ block.)
4. Head. 1×1×1 convolution to one channel and a sigmoid: ambient occlusion in (0, 1), 1 = unoccluded.

A variant (``level="adain"``, not the paper's): every instance norm divides out the input's
overall scale, so the paper's network cannot see how opaque the material is, only where it is
(``docs/reproduction.md``). The variant gives the input volume's mean and its logarithm to the
AdaIN of every decoder block.

Mixed precision: run the model under :func:`torch.autocast` (bf16 on CPU, fp16/bf16 on CUDA);
instance norms compute in float32 regardless, and the output is float32.
"""

from __future__ import annotations

import torch
from torch import nn

from dvao.errors import DvaoError
from dvao.nn.blocks import Conv3d, ConvBlock, downsample, upsample
from dvao.nn.config import ModelConfig
from dvao.nn.injection import Encoding, Injection, build_injection

VOLUME_INPUTS = ("intensity", "opacity")
LEVEL_FEATURES = 2
"""The ``level="adain"`` variant's features: the input's mean and its logarithm."""
LEVEL_EPS = 1e-3
"""Added to the mean before its logarithm (an empty volume's level stays finite)."""


def input_level(x: torch.Tensor) -> torch.Tensor:
    """``[B, 2]``: the mean of each input volume ``[B, 1, N, N, N]`` and its logarithm, in float32."""
    m = x.float().mean(dim=tuple(range(1, x.ndim)))
    return torch.stack([m, torch.log(m + LEVEL_EPS)], dim=1)


class DVAONet(nn.Module):
    """The DVAO network for one :class:`ModelConfig`.

    Call it with keyword inputs (``model(opacity=...)``, ``model(intensity=..., tf_texture=...)``);
    :attr:`inputs` names the ones the configured strategy needs.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.injection: Injection = build_injection(config)
        filters = config.level_filters()
        last = len(filters) - 1
        order = config.block_order

        # 1. Encoder: one ConvBlock per level, N³ … 1³.
        self.encoder = nn.ModuleList()
        c_in = 1
        for level, c in enumerate(filters):
            first = config.first_norm if level == 0 else "instance"
            self.encoder.append(
                ConvBlock(c_in, c, order, pointwise=level == last, first_norm=first)
            )
            c_in = c

        # 3. Decoder: one ConvBlock per level, 2³ … N³ (stored finest first, run coarsest first).
        descriptor_size = self.injection.descriptor_size
        if config.level == "adain":
            descriptor_size = (descriptor_size or 0) + LEVEL_FEATURES
        extra = self.injection.skip_channels
        below = filters[last] + extra + self.injection.latent_channels
        decoder = []
        for level in range(last - 1, -1, -1):
            skip = filters[level] + extra
            decoder.append(
                ConvBlock(
                    below + skip,
                    filters[level],
                    order,
                    descriptor_size=descriptor_size,
                )
            )
            below = filters[level]
        self.decoder = nn.ModuleList(reversed(decoder))

        # 4. Head.
        self.head = Conv3d(filters[0], 1, kernel_size=1)

    @property
    def inputs(self) -> tuple[str, ...]:
        """The keyword inputs a full forward pass needs."""
        return self.injection.inputs

    @property
    def decode_inputs(self) -> tuple[str, ...]:
        """The keyword inputs :meth:`decode` needs (those that change with the TF)."""
        return self.injection.decode_inputs

    def forward(self, **inputs: torch.Tensor) -> torch.Tensor:
        """Ambient occlusion ``[B, 1, N, N, N]`` (float32, in (0, 1)) from the strategy's inputs."""
        check_inputs(self.config, inputs, self.inputs)
        source = self.injection.encoder_input
        return self._decode(
            self._encode(inputs[source]), {n: inputs[n] for n in self.decode_inputs}
        )

    def encode(self, **inputs: torch.Tensor) -> Encoding:
        """Run the encoder only (for *preclassified*: ``opacity=``, else ``intensity=``)."""
        source = self.injection.encoder_input
        check_inputs(self.config, inputs, (source,))
        return self._encode(inputs[source])

    def decode(self, encoding: Encoding, **tf: torch.Tensor) -> torch.Tensor:
        """Run injection and decoder on a cached encoding; ``tf`` holds :attr:`decode_inputs`."""
        batch = encoding.latent.shape[0]
        check_inputs(self.config, tf, self.decode_inputs, batch=batch)
        return self._decode(encoding, tf)

    # -- the computation -------------------------------------------------------------------------

    def _encode(self, x: torch.Tensor) -> Encoding:
        overall = input_level(x) if self.config.level == "adain" else None
        skips = []
        for level, block in enumerate(self.encoder):
            if level:
                x = downsample(x, self.config.downsample)
            x = block(x)
            skips.append(x)
        return Encoding(skips[:-1], skips[-1], overall)

    def _decode(self, encoding: Encoding, tf: dict[str, torch.Tensor]) -> torch.Tensor:
        overall = encoding.level
        encoding, descriptor = self.injection.inject(encoding, **tf)
        if overall is not None:
            descriptor = overall if descriptor is None else torch.cat([descriptor, overall], 1)
        x = encoding.latent
        for level in range(len(self.decoder) - 1, -1, -1):
            x = upsample(x, self.config.downsample)
            skip = encoding.skips[level]
            x = self.decoder[level](torch.cat([x, skip.to(x.dtype)], dim=1), descriptor)
        return torch.sigmoid(self.head(x)).float()


def check_inputs(
    config: ModelConfig,
    inputs: dict[str, torch.Tensor],
    needed: tuple[str, ...],
    batch: int | None = None,
) -> None:
    """Check the keyword inputs of a :class:`DVAONet` for ``config`` (once, at its public entry):
    exactly the ``needed`` names, each a finite floating-point tensor of its shape, one batch size
    (``batch``, when given, too)."""
    missing = [n for n in needed if inputs.get(n) is None]
    if missing:
        raise DvaoError(f"the {config.injection} model needs input(s) {', '.join(missing)}")
    unknown = sorted(set(inputs) - set(needed))
    if unknown:
        raise DvaoError(f"the {config.injection} model does not take {', '.join(unknown)}")
    n = config.size
    for name in needed:
        t = inputs[name]
        if not isinstance(t, torch.Tensor):
            raise DvaoError(f"input {name} must be a torch tensor, got {type(t).__name__}")
        if name in VOLUME_INPUTS:
            if t.ndim != 5 or tuple(t.shape[1:]) != (1, n, n, n):
                raise DvaoError(
                    f"input {name} must have shape [B, 1, {n}, {n}, {n}], got {list(t.shape)}"
                )
        elif name == "tf_texture":
            r = config.tf_texels
            if t.ndim != 2 or t.shape[1] != r:
                raise DvaoError(f"input tf_texture must have shape [B, {r}], got {list(t.shape)}")
        elif name == "tf_points":
            if t.ndim != 3 or t.shape[2] != 2:
                raise DvaoError(f"input tf_points must have shape [B, P, 2], got {list(t.shape)}")
        elif name == "tf_points_mask":
            pts = inputs["tf_points"]
            if t.shape != pts.shape[:2]:
                raise DvaoError(
                    f"input tf_points_mask must have shape {list(pts.shape[:2])}, "
                    f"got {list(t.shape)}"
                )
            if not bool(t.bool().any(dim=1).all()):
                raise DvaoError(
                    "every transfer function needs at least one valid point in tf_points_mask"
                )
            continue
        if t.numel() == 0:
            raise DvaoError(f"input {name} is empty")
        if not t.is_floating_point():
            raise DvaoError(f"input {name} must be floating point, got {t.dtype}")
        if not bool(torch.isfinite(t).all()):
            raise DvaoError(f"input {name} contains NaN or infinite values")
    sizes = {inputs[n].shape[0] for n in needed}
    if batch is not None:
        sizes.add(batch)
    if len(sizes) > 1:
        raise DvaoError(f"inputs disagree on the batch size: {sorted(sizes)}")


def build_model(config: ModelConfig) -> DVAONet:
    """A freshly initialised DVAO network for ``config``."""
    return DVAONet(config)


def count_parameters(model: nn.Module) -> int:
    """Number of learnable scalars."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
