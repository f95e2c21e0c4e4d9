"""The AO denoiser: a small fully convolutional 3D U-Net that corrects few-ray Monte Carlo AO.

Where the paper's DVAO network (:mod:`dvao.nn.unet`) invents AO from the classified volume alone,
this network is told an estimate: its inputs are the opacity volume ``α = lut(intensity)`` and
a Monte Carlo AO with a few rays (``hint_rays``, e.g. 8), and its output is that estimate plus a
learned correction, ``AO = clamp(hint + Δ(α, hint), 0, 1)`` (a denoiser in the spirit of the
paper's ref. [4]). Two consequences:

- **Scale.** The hint is computed on the volume's own grid with its own reach (10 % of the
  diagonal), so the network never has to guess the AO's scale from a resized crop.
- **Locality and any grid.** The network is fully convolutional (no level below ``1/2^levels``
  of the grid, no normalisation over the whole volume, no global pooling), so one model runs on
  any shape; inputs are padded to a multiple of :meth:`AODenoiser.multiple` and cropped back.

The hint may also be marched on a grid 2 or 4 times coarser and read back trilinearly
(``hint_coarsen``, :mod:`dvao.ao.coarse`): 16 or 256 times fewer samples, and only the coarse
grid held.

Cost is kept low for CPUs: the full-resolution volume is folded into ``r³`` channels at ``1/r`` of
the resolution (pixel unshuffle; ``r = 2``), so every convolution runs at half resolution or
coarser, and unfolded again at the end. The last convolution is initialised to zero, so an
untrained network returns the hint.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from dvao.errors import DvaoError
from dvao.nn.blocks import Conv3d, ConvTranspose3d

KIND = "denoiser"
"""The ``kind`` of a model folder holding an :class:`AODenoiser`."""


def hint_key(rays: int, step: float = 0.5, coarsen: int = 1) -> str:
    """The item array of a hint: ``hint_8`` (step 0.5, the ground truth's), ``hint_16_step1``,
    ``hint_32_step1_c2`` (marched on the grid twice as coarse, :mod:`dvao.ao.coarse`).

    >>> hint_key(8), hint_key(16, 1.0), hint_key(32, 0.75), hint_key(32, 1.0, 2)
    ('hint_8', 'hint_16_step1', 'hint_32_step0p75', 'hint_32_step1_c2')
    """
    key = f"hint_{int(rays)}"
    if float(step) != 0.5:
        key += f"_step{float(step):g}".replace(".", "p")
    return key + (f"_c{int(coarsen)}" if coarsen != 1 else "")


@dataclass(frozen=True)
class DenoiserConfig:
    """Architecture of an :class:`AODenoiser` (stored in the model folder's ``config.json``)."""

    hint_rays: int = 8
    """Rays of the Monte Carlo estimate the network corrects (Fibonacci set, ground-truth rules)."""
    hint_step: float = 0.5
    """Ray-marching step of that estimate (AO units; the ground truth's is 0.5). A step of 1 with
    twice the rays costs what 0.5 costs and is the better estimate: its error is a smooth bias,
    which the network corrects, where fewer rays leave noise (``docs/research/hint_step_study.py``)."""
    hint_coarsen: int = 1
    """The hint is marched on a grid this many times coarser along each axis (1, 2 or 4) and read
    back trilinearly (:mod:`dvao.ao.coarse`): ``f⁴`` times fewer samples; ``hint_step`` is then
    in coarse voxels."""
    filters: tuple[int, ...] = (8, 16, 32, 64)
    """Channels per level; level 0 runs at ``1/unshuffle`` of the grid, each next level at half."""
    unshuffle: int = 1
    """Fold factor ``r`` of the pixel unshuffle (1 = no folding: level 0 at full resolution)."""
    activation: str = "gelu"
    """``gelu``, ``mish`` or ``relu``."""
    arch: str = "fast"
    """``fast``: strided 2³ convolutions down, transposed 2³ convolutions up, skips added (not
    concatenated), one 3³ convolution per level on the way down and up but at level 0 — the
    memory-bound resampling, concatenation and activation passes at full resolution cost more
    than the convolutions on a CPU (profiled), so they are what this layout removes. ``unet``:
    average pooling, trilinear upsampling and concatenated skips (the probe's layout)."""
    light_top: bool = False
    """Level 0 (the finest) gets one 3³ convolution in the encoder and a 1×1×1 convolution in
    the decoder: most of a full-resolution network's cost sits in those two layers."""
    norm: bool = False
    """GroupNorm (groups of 8 channels) after each convolution; its statistics are per input, so
    a model trained on patches sees other statistics on a whole volume."""

    def __post_init__(self) -> None:
        if not isinstance(self.hint_rays, int) or not 1 <= self.hint_rays <= 4096:
            raise DvaoError(f"hint_rays must be a whole number in 1…4096, got {self.hint_rays!r}")
        if isinstance(self.hint_step, bool) or not (
            isinstance(self.hint_step, (int, float)) and 0.05 <= self.hint_step <= 8
        ):
            raise DvaoError(f"hint_step must be a number in 0.05…8, got {self.hint_step!r}")
        object.__setattr__(self, "hint_step", float(self.hint_step))
        if isinstance(self.hint_coarsen, bool) or self.hint_coarsen not in (1, 2, 4):
            raise DvaoError(f"hint_coarsen must be 1, 2 or 4, got {self.hint_coarsen!r}")
        filters = tuple(self.filters)
        if not 1 <= len(filters) <= 6 or not all(
            isinstance(f, int) and 1 <= f <= 512 for f in filters
        ):
            raise DvaoError(f"filters must be 1–6 whole numbers in 1…512, got {self.filters!r}")
        object.__setattr__(self, "filters", filters)
        if self.unshuffle not in (1, 2, 4):
            raise DvaoError(f"unshuffle must be 1, 2 or 4, got {self.unshuffle!r}")
        if self.arch not in ("fast", "unet"):
            raise DvaoError(f"arch must be 'fast' or 'unet', got {self.arch!r}")
        if self.activation not in _ACTIVATIONS:
            raise DvaoError(
                f"unknown activation {self.activation!r}; one of {', '.join(_ACTIVATIONS)}"
            )

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["filters"] = list(self.filters)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> DenoiserConfig:
        if not isinstance(d, dict):
            raise DvaoError(f"a denoiser config must be a JSON object, got {type(d).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        extra = set(d) - names
        if extra:
            raise DvaoError(f"unknown denoiser config keys: {sorted(extra)}")
        d = dict(d)
        if "filters" in d:
            if not isinstance(d["filters"], list | tuple):
                raise DvaoError(f"filters must be a list of whole numbers, got {d['filters']!r}")
            d["filters"] = tuple(d["filters"])
        return cls(**d)


INPUT_GAIN = 4.0
"""Scale of the occlusion input ``1 − hint`` (typical values 0…0.25 → 0…1)."""

_ACTIVATIONS = {"gelu": nn.GELU, "mish": nn.Mish, "relu": nn.ReLU}


def unshuffle3d(x: torch.Tensor, r: int) -> torch.Tensor:
    """``[B, C, D, H, W]`` → ``[B, C·r³, D/r, H/r, W/r]`` (each r³ block becomes channels)."""
    b, c, d, h, w = x.shape
    x = x.reshape(b, c, d // r, r, h // r, r, w // r, r).permute(0, 1, 3, 5, 7, 2, 4, 6)
    return x.reshape(b, c * r**3, d // r, h // r, w // r)


def shuffle3d(x: torch.Tensor, r: int) -> torch.Tensor:
    """Inverse of :func:`unshuffle3d`."""
    b, c, d, h, w = x.shape
    co = c // r**3
    x = x.reshape(b, co, r, r, r, d, h, w).permute(0, 1, 5, 2, 6, 3, 7, 4)
    return x.reshape(b, co, d * r, h * r, w * r)


def pointwise(conv: nn.Conv3d, x: torch.Tensor) -> torch.Tensor:
    """A 1×1×1 convolution; on a channels-last input as a matrix product over its channels (the
    same weights; 7× faster than the convolution on a CPU with 8 channels in and 1 out)."""
    if x.shape[1] > 1 and x.is_contiguous(memory_format=torch.channels_last_3d):
        w = conv.weight.flatten(1)
        return F.linear(x.permute(0, 2, 3, 4, 1), w, conv.bias).permute(0, 4, 1, 2, 3)
    return conv(x)


def _conv_act(c: int, act: type[nn.Module]) -> list[nn.Module]:
    return [Conv3d(c, c, 3, padding=1), act()]


def _block(
    cin: int, cout: int, act: type[nn.Module], convs: int = 2, norm: bool = False
) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(convs):
        layers.append(Conv3d(cin if i == 0 else cout, cout, 3, padding=1))
        if norm:
            layers.append(nn.GroupNorm(max(1, cout // 8), cout))
        layers.append(act())
    return nn.Sequential(*layers)


class AODenoiser(nn.Module):
    """``forward(opacity, hint) -> ao``, tensors ``[B, 1, Z, Y, X]`` (any Z, Y, X ≥ 1)."""

    inputs = ("opacity", "hint")

    def __init__(self, config: DenoiserConfig = DenoiserConfig()) -> None:
        super().__init__()
        self.config = config
        f, r = config.filters, config.unshuffle
        act = _ACTIVATIONS[config.activation]
        if config.arch == "fast":
            self._build_fast(config, act)
            return
        light = config.light_top
        self.encoders = nn.ModuleList(
            [
                _block(
                    2 * r**3 if i == 0 else f[i - 1],
                    f[i],
                    act,
                    convs=1 if (light and i == 0) else 2,
                    norm=config.norm,
                )
                for i in range(len(f))
            ]
        )
        decoders: list[nn.Module] = []
        for i in range(len(f) - 1):
            if light and i == 0:
                decoders.append(nn.Sequential(Conv3d(f[1] + f[0], f[0], 1), act()))
            else:
                decoders.append(_block(f[i + 1] + f[i], f[i], act, convs=1, norm=config.norm))
        self.decoders = nn.ModuleList(decoders)
        self.head = Conv3d(f[0], r**3, 1)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def _build_fast(self, config: DenoiserConfig, act) -> None:
        f, r = config.filters, config.unshuffle
        self.stem = nn.Sequential(Conv3d(2 * r**3, f[0], 3, padding=1), act())
        self.downs = nn.ModuleList(
            [
                nn.Sequential(
                    Conv3d(f[i - 1], f[i], 2, stride=2),
                    act(),
                    *[m for _ in range(2 if i == len(f) - 1 else 1) for m in _conv_act(f[i], act)],
                )
                for i in range(1, len(f))
            ]
        )
        self.ups = nn.ModuleList(
            [ConvTranspose3d(f[i + 1], f[i], 2, stride=2) for i in range(len(f) - 1)]
        )
        self.refine = nn.ModuleList(
            [
                nn.Sequential(*_conv_act(f[i], act)) if (i or not config.light_top) else act()
                for i in range(len(f) - 1)
            ]
        )
        self.head = Conv3d(f[0], r**3, 1)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def _forward_fast(self, x: torch.Tensor) -> torch.Tensor:
        skips = [self.stem(x)]
        for down in self.downs:
            skips.append(down(skips[-1]))
        y = skips[-1]
        for i in reversed(range(len(self.ups))):
            y = self.refine[i](self.ups[i](y) + skips[i])
        return pointwise(self.head, y)

    def input_support(self, lo: int, hi: int) -> tuple[int, int]:
        """The voxels ``[lo', hi')`` along one axis that the outputs ``[lo, hi)`` can depend on.

        Exact for the ``fast`` layout: each 3³ convolution widens an interval by one cell of its
        level, a strided 2³ convolution maps cells ``[a, b)`` of level ``L + 1`` to
        ``[2a, 2b)`` of level ``L``, a transposed one maps cells ``[a, b)`` of level ``L`` to
        ``[⌊a/2⌋, ⌈b/2⌉)`` of level ``L + 1``, and folding (``unshuffle = r``) makes a level-0
        cell ``r`` voxels. ``tests/learned/test_bricks.py`` checks it against the support of the
        network's gradient.
        """
        c = self.config
        if c.arch != "fast":
            raise DvaoError("the input support is known for the 'fast' layout only")
        levels, r = len(c.filters), c.unshuffle

        def hull(a: tuple[int, int], b: tuple[int, int]) -> tuple[int, int]:
            return min(a[0], b[0]), max(a[1], b[1])

        def skip(level: int, cells: tuple[int, int]) -> tuple[int, int]:
            """Level-0 cells that ``skips[level]`` on ``cells`` reads."""
            if level == 0:
                return cells[0] - 1, cells[1] + 1  # the stem's 3³ convolution
            k = 2 if level == levels - 1 else 1  # 3³ convolutions after the strided one
            a, b = cells[0] - k, cells[1] + k
            return skip(level - 1, (2 * a, 2 * b))

        def decoded(level: int, cells: tuple[int, int]) -> tuple[int, int]:
            """Level-0 cells that the decoder's output at ``level`` on ``cells`` reads."""
            if level == levels - 1:
                return skip(level, cells)
            widen = 1 if (level or not c.light_top) else 0  # refine's 3³ convolution
            a, b = cells[0] - widen, cells[1] + widen
            coarse = (a // 2, -(-b // 2))
            return hull(skip(level, (a, b)), decoded(level + 1, coarse))

        a, b = decoded(0, (lo // r, -(-hi // r)))
        return a * r, b * r

    @property
    def receptive_radius(self) -> int:
        """Voxels along an axis beyond which an input cannot change one output voxel (the
        largest over the voxel's place in its block of :attr:`multiple`)."""
        m = self.multiple
        return max(
            max(p - lo, hi - p - 1)
            for p in range(m, 2 * m)
            for lo, hi in [self.input_support(p, p + 1)]
        )

    @property
    def brick_halo(self) -> tuple[int, int]:
        """``(low, high)``: voxels that a core starting and ending on a multiple of
        :attr:`multiple` reads beyond itself along each axis (what a brick's halo must hold)."""
        m = self.multiple
        lo, hi = self.input_support(4 * m, 8 * m)
        return 4 * m - lo, hi - 8 * m

    @property
    def multiple(self) -> int:
        """Inputs are padded to a multiple of this along every axis."""
        return self.config.unshuffle * 2 ** (len(self.config.filters) - 1)

    def forward(self, opacity: torch.Tensor, hint: torch.Tensor) -> torch.Tensor:
        if opacity.shape != hint.shape or opacity.ndim != 5 or opacity.shape[1] != 1:
            raise DvaoError(
                f"opacity and hint must both be [B, 1, Z, Y, X], got {list(opacity.shape)} and "
                f"{list(hint.shape)}"
            )
        shape = opacity.shape[2:]
        m = self.multiple
        pad = [p for n in reversed(shape) for p in (0, (-n) % m)]
        # Occlusion 1 − hint is ≈ 0 over most of a volume; fed as is, the hint's constant part
        # (≈ 1) swamps its variations in every feature of an unnormalised network.
        x = torch.cat([opacity, (1.0 - hint) * INPUT_GAIN], 1)
        if any(pad):
            x = F.pad(x, pad, mode="replicate")
        r = self.config.unshuffle
        x = unshuffle3d(x, r) if r > 1 else x
        if self.config.arch == "fast":
            delta = self._forward_fast(x)
            delta = shuffle3d(delta, r) if r > 1 else delta
            delta = delta[:, :, : shape[0], : shape[1], : shape[2]]
            return (hint + delta.to(hint.dtype)).clamp(0.0, 1.0)
        skips = []
        for i, enc in enumerate(self.encoders):
            if i:
                x = F.avg_pool3d(x, 2)
            x = enc(x)
            skips.append(x)
        for i in reversed(range(len(self.decoders))):
            up = F.interpolate(x, scale_factor=2, mode="trilinear", align_corners=False)
            x = self.decoders[i](torch.cat([up, skips[i]], 1))
        delta = pointwise(self.head, x)
        delta = shuffle3d(delta, r) if r > 1 else delta
        delta = delta[:, :, : shape[0], : shape[1], : shape[2]]
        return (hint + delta.to(hint.dtype)).clamp(0.0, 1.0)


def correction_ratio(ao, hint, rays: int, opacity) -> float:
    """How far the network moved its hint, in units of the hint's own noise: the mean of
    ``|AO − hint|`` over the mean Monte Carlo standard error of the hint,
    ``sqrt(hint · (1 − hint) / rays)`` (a bound for an average of ``rays`` values in [0, 1];
    at least half a ray's step), both over the TF's box (the voxels the TF makes visible, :func:`dvao.tf.opacity_bounding_box`).

    A diagnostic, not a confidence: on the pinned validation set it does not rank the items the
    network gets wrong (docs/learned-ao.md §6.2, ``docs/research/denoiser_confidence.py``, which
    computes it from the learned AO and ``mc-16@1``, the denoiser's hint bit for bit). NaN for a
    transparent TF (nothing to correct). NumPy arrays in, a float out."""
    import numpy as np

    from dvao.tf import opacity_bounding_box

    box = opacity_bounding_box(np.asarray(opacity))
    if box is None:
        return float("nan")
    sl = tuple(slice(lo, hi) for lo, hi in box)
    a = np.asarray(ao[sl], np.float64)
    h = np.asarray(hint[sl], np.float64)
    # plus a floor of half a ray's step, 1 / (2 · rays), where the hint is 0 or 1
    noise = np.sqrt((np.clip(h * (1.0 - h), 0.0, None) + 0.25 / rays) / rays).mean()
    return float(np.abs(a - h).mean() / noise)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
