"""The typed configuration of a DVAO network (paper Sect. 3.2–3.4)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from dvao.errors import DvaoError

RESAMPLING = ("trilinear", "nearest")
BLOCK_ORDERS = ("paper", "authors")
FIRST_NORMS = ("instance", "mean")
LEVELS = ("none", "adain")
"""The first normalisation of the first encoder block: the paper's instance norm, or a variant
that only removes the mean (docs/reproduction.md, "Why the level comes last")."""


@dataclass(frozen=True)
class Strategy:
    """How one injection strategy brings the TF into the network (:mod:`dvao.nn.injection` builds
    it from this)."""

    mechanism: str
    """``preclassified``: the encoder reads the opacity volume; ``global-concat``: the opacity joins
    every skip; ``latent-concat``: the TF descriptor joins the 1³ latent; ``adain``: the descriptor
    modulates the decoder's normalisations."""
    extractor: str | None = None
    """What the TF descriptor is computed from: ``texture`` (the lookup table) or ``points`` (the
    TF's points); None for a strategy without a descriptor."""


STRATEGIES: dict[str, Strategy] = {
    "preclassified": Strategy("preclassified"),
    "global-concat": Strategy("global-concat"),
    "latent-concat-texture": Strategy("latent-concat", "texture"),
    "latent-concat-points": Strategy("latent-concat", "points"),
    "adain-texture": Strategy("adain", "texture"),
    "adain-points": Strategy("adain", "points"),
}
"""The six injection strategies of the paper's Fig. 6, by name."""

INJECTIONS = tuple(STRATEGIES)
"""Their names."""


@dataclass
class ModelConfig:
    """Everything that fixes a DVAO network's architecture (and so its weights' shapes)."""

    injection: str = "preclassified"
    """How the transfer function enters the network: a name of :data:`STRATEGIES`."""
    filters: int = 16
    """F: filters of the first ConvBlock; doubled at each halving of resolution (paper 8/16/24)."""
    max_filters: int = 512
    """Cap on the filters of any ConvBlock (paper 512); it decides most of the model's size."""
    size: int = 128
    """N: the network's input grid is N³ voxels; N a power of two ≥ 2 (paper 128, authors' code 64)."""
    downsample: str = "trilinear"
    """Resampling between levels, down and up: "trilinear" (paper) or "nearest" (authors' code)."""
    block_order: str = "paper"
    """ConvBlock layer order: "paper" = conv → IN → Mish, "authors" = Mish → IN → conv."""
    descriptor_size: int = 64
    """Length of the TF descriptor produced by the TF extractors (paper 64)."""
    tf_texels: int = 4096
    """Resolution of the TF texture read by the 1D-CNN extractor (paper 4096)."""
    first_norm: str = "instance"
    """The first normalisation after the first convolution: "instance" (paper; divides out each
    channel's scale, so the network cannot see a global factor on the opacity) or "mean" (a
    variant: subtracts the mean only, so that factor reaches the first nonlinearity)."""
    level: str = "none"
    """Whether the decoder is told the input's overall level: "none" (paper) or "adain" (a
    variant: the mean of the encoder's input volume and its logarithm, which every instance
    norm divides out, condition the AdaIN of every decoder block, beside the TF descriptor of the
    strategies that have one)."""

    def __post_init__(self) -> None:
        if self.injection not in INJECTIONS:
            raise DvaoError(
                f"unknown injection {self.injection!r}; choose one of {', '.join(INJECTIONS)}"
            )
        for name in ("filters", "max_filters", "size", "descriptor_size", "tf_texels"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise DvaoError(f"model config: {name} must be a positive integer, got {value!r}")
        if self.size < 2 or self.size & (self.size - 1):
            raise DvaoError(f"model config: size must be a power of two ≥ 2, got {self.size}")
        if self.size > 1024:
            raise DvaoError(f"model config: size {self.size} is absurdly large (at most 1024)")
        if self.max_filters < self.filters:
            raise DvaoError(
                f"model config: max_filters ({self.max_filters}) is below filters ({self.filters})"
            )
        if self.downsample not in RESAMPLING:
            raise DvaoError(
                f"model config: downsample must be one of {RESAMPLING}, got {self.downsample!r}"
            )
        if self.block_order not in BLOCK_ORDERS:
            raise DvaoError(
                f"model config: block_order must be one of {BLOCK_ORDERS}, got {self.block_order!r}"
            )
        if self.first_norm not in FIRST_NORMS:
            raise DvaoError(
                f"model config: first_norm must be one of {FIRST_NORMS}, got {self.first_norm!r}"
            )
        if self.level not in LEVELS:
            raise DvaoError(f"model config: level must be one of {LEVELS}, got {self.level!r}")
        if self.tf_texels % 8 or self.tf_texels < 128:
            raise DvaoError(
                f"model config: tf_texels must be a multiple of 8 and ≥ 128, got {self.tf_texels}"
            )

    @property
    def levels(self) -> int:
        """Number of resolutions: N, N/2, …, 1 (log2 N + 1)."""
        return self.size.bit_length()

    def level_filters(self) -> list[int]:
        """Filters of the encoder ConvBlock at each level, finest (N³) first, 1³ last."""
        return [min(self.filters * 2**level, self.max_filters) for level in range(self.levels)]

    def describe(self) -> str:
        """One line: ``DVAO preclassified, F=16, cap 512, 128³ input``, and the variants it uses
        beyond the paper's network (``first_norm``, ``level``)."""
        text = (
            f"DVAO {self.injection}, F={self.filters}, cap {self.max_filters}, {self.size}³ input"
        )
        variants = [f"first norm {self.first_norm}"] if self.first_norm != "instance" else []
        variants += [f"level {self.level}"] if self.level != "none" else []
        return text + (f"; variant: {', '.join(variants)}" if variants else "")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ModelConfig:
        """Build from :meth:`to_dict` output; unknown keys are an error (a typo or a newer file)."""
        if not isinstance(d, dict):
            raise DvaoError(f"model config must be a mapping, got {type(d).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise DvaoError(f"model config: unknown field(s) {', '.join(unknown)}")
        return cls(**d)
