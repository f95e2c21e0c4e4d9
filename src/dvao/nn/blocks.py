"""Building blocks of the DVAO network: the 3D convolution, normalisation (IN / AdaIN), ConvBlock,
resampling.

Instance normalisation is always computed in float32 (paper Sect. 3.5: half precision everywhere
except instance normalisation, for numerical stability); its output keeps the input's dtype so
that mixed-precision activations stay small.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

EPS = 1e-5

GENERIC_KERNEL_SIZE = 20_480
"""PyTorch's bound on ``N·C·D·H`` of a float32 3D convolution (kernel at most 3 wide, batch of
one) up to which it takes its generic kernel instead of oneDNN."""


def _onednn_inference(x: torch.Tensor) -> bool:
    """Float32 CPU inference outside autocast and tracing, with oneDNN on: where :class:`Conv3d`
    calls oneDNN itself."""
    return (
        x.device.type == "cpu"
        and x.dtype == torch.float32
        and not torch.is_grad_enabled()
        and torch.backends.mkldnn.is_available()
        and torch.backends.mkldnn.enabled
        and not torch.is_autocast_enabled("cpu")
        and not torch.compiler.is_compiling()
        and not torch.jit.is_tracing()
    )


class Conv3d(nn.Conv3d):
    """``nn.Conv3d`` that runs oneDNN's convolution in float32 CPU inference at every size.

    For a batch of one, PyTorch sends a 3D convolution whose ``N·C·D·H`` is at most
    :data:`GENERIC_KERNEL_SIZE` and whose kernel is at most 3 wide to its generic kernel
    (``slow_conv3d``) instead of oneDNN: the coarse levels of a U-Net on a 64³ or 128³ grid, and
    the two-channel input of a 64³ one, where that kernel is 5–23× slower than oneDNN on one
    thread. This class calls oneDNN directly, with the same weights (the default learned AO of a
    64³ grid, hint included: 0.05 s instead of 0.19 s on two cores; BENCHMARKS.md, "Small
    grids"). Training, autocast (bf16 always goes to oneDNN), other devices and export keep
    ``nn.Conv3d``'s own choice.
    """

    def _conv_forward(self, input, weight, bias):
        if self.padding_mode == "zeros" and not isinstance(self.padding, str):
            if _onednn_inference(input):
                return torch.mkldnn_convolution(
                    input, weight, bias, self.padding, self.stride, self.dilation, self.groups
                )
        return super()._conv_forward(input, weight, bias)


class ConvTranspose3d(nn.ConvTranspose3d):
    """``nn.ConvTranspose3d`` whose non-overlapping case (kernel = stride, no padding, one
    group) runs as one matrix product and a depth-to-space copy in float32 CPU inference.

    Each input voxel then writes its own ``k³`` block: ``y[o, k·z + i, …] = b[o] + Σ_c x[c, z, …]
    · w[c, o, i, …]``, a product of the channels-last voxels with the weights as a
    ``C × (O·k³)`` matrix. Only up to :data:`GENERIC_KERNEL_SIZE`, where PyTorch takes its
    generic kernel (``slow_conv_transpose3d``, a quarter of a 64³ denoiser's time); above it
    PyTorch's oneDNN path is about twice as fast as the product and its copy.
    """

    def forward(self, input, output_size=None):
        if (
            output_size is None
            and self.kernel_size == self.stride
            and not any(self.padding)
            and not any(self.output_padding)
            and self.dilation == (1, 1, 1)
            and self.groups == 1
            and input.ndim == 5
            and math.prod(input.shape[:4]) <= GENERIC_KERNEL_SIZE
            and _onednn_inference(input)
        ):
            return _blocks_to_space(input, self.weight, self.bias, self.kernel_size)
        return super().forward(input, output_size)


def _blocks_to_space(x, weight, bias, k) -> torch.Tensor:
    """The non-overlapping transposed convolution of :class:`ConvTranspose3d`; channels-last out."""
    b, c, d, h, w = x.shape
    o = weight.shape[1]
    kd, kh, kw = k
    n = kd * kh * kw
    bias = None if bias is None else bias.repeat_interleave(n)
    y = F.linear(x.permute(0, 2, 3, 4, 1), weight.reshape(c, o * n).t(), bias)
    y = y.view(b, d, h, w, o, kd, kh, kw).permute(0, 1, 5, 2, 6, 3, 7, 4)
    return y.reshape(b, d * kd, h * kh, w * kw, o).permute(0, 4, 1, 2, 3)


def instance_norm(
    x: torch.Tensor, weight: torch.Tensor | None, bias: torch.Tensor | None, eps: float = EPS
) -> torch.Tensor:
    """Normalise each channel of each item over its spatial axes, then scale and shift.

    Args:
        x: ``[B, C, *spatial]``, any float dtype, any memory format.
        weight, bias: scale γ and shift β, ``[C]`` (learned, IN) or ``[B, C]`` (predicted, AdaIN),
            or ``None`` (no affine part).

    Returns:
        ``γ · (x − μ) / sqrt(σ² + eps) + β`` with biased σ², in ``x``'s dtype and memory format.

    Instance norm is group norm with one channel per group; PyTorch's CPU group-norm kernel
    accumulates the statistics and normalises in float32 for bf16/fp16 input (its "opmath"
    type) in one fused pass, so there is no float32 copy of the activations (on CUDA there is). A ``[C]`` affine
    part goes into the kernel; a per-item ``[B, C]`` one (AdaIN) is applied after it, to the
    already normalised values, where low precision costs no cancellation.
    """
    channels = x.shape[1]
    if x.device.type != "cpu" and x.dtype in (torch.bfloat16, torch.float16):
        # the mixed-type (half input, float32 statistics) kernel is a CPU one; elsewhere go
        # through a float32 copy
        return instance_norm(x.float(), weight, bias, eps).to(x.dtype)
    if weight is None or weight.ndim == 1:
        if weight is not None:  # float32 parameters for half inputs (mixed-type kernel)
            dtype = torch.float32 if x.dtype in (torch.bfloat16, torch.float16) else x.dtype
            weight = weight.to(dtype)
            bias = None if bias is None else bias.to(dtype)
        with torch.autocast(x.device.type, enabled=False):
            return F.group_norm(x, channels, weight, bias, eps)
    with torch.autocast(x.device.type, enabled=False):
        y = F.group_norm(x, channels, None, None, eps)
    y = y * _per_channel(weight, x).to(y.dtype)
    return y if bias is None else y + _per_channel(bias, x).to(y.dtype)


def _per_channel(p: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``[B, C]`` → broadcastable against ``[B, C, *spatial]``."""
    return p.reshape(p.shape[0], p.shape[1], *(1,) * (x.ndim - 2))


class InstanceNorm(nn.Module):
    """Instance normalisation with a learned per-channel affine part (γ, β), in float32.

    ``scale=False``: the mean is removed but the scale kept, ``γ · (x − μ) + β`` (the
    ``first_norm="mean"`` variant of :class:`dvao.nn.ModelConfig`)."""

    def __init__(self, channels: int, scale: bool = True) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.ones(channels))
        self.bias = nn.Parameter(torch.zeros(channels))
        self.scale = scale

    def forward(self, x: torch.Tensor, descriptor: torch.Tensor | None = None) -> torch.Tensor:
        if self.scale:
            return instance_norm(x, self.weight, self.bias)
        with torch.autocast(x.device.type, enabled=False):
            mean = x.float().mean(dim=tuple(range(2, x.ndim)), keepdim=True)
            centred = x.float() - mean
            return (
                centred * _per_channel(self.weight[None], x) + _per_channel(self.bias[None], x)
            ).to(x.dtype)


class AdaptiveInstanceNorm(nn.Module):
    """AdaIN (paper Sect. 3.4, Huang & Belongie): normalise, then ``γ(d) · x̂ + β(d)``.

    A small MLP maps the TF descriptor ``d`` to per-channel scale and shift. It predicts
    ``γ − 1`` and ``β``, with its last layer's initial weights scaled down 100×, so that an
    untrained AdaIN starts close to a plain instance norm (γ ≈ 1, β ≈ 0) rather than a random
    modulation, while gradients still reach the TF extractor from the first step (an exactly
    zero last layer would block them).
    """

    def __init__(self, channels: int, descriptor_size: int, hidden: int = 64) -> None:
        super().__init__()
        self.mlp = nn.Sequential(
            nn.Linear(descriptor_size, hidden), nn.Mish(), nn.Linear(hidden, 2 * channels)
        )
        with torch.no_grad():
            self.mlp[-1].weight.mul_(0.01)
            self.mlp[-1].bias.zero_()

    def forward(self, x: torch.Tensor, descriptor: torch.Tensor | None = None) -> torch.Tensor:
        if descriptor is None:
            raise ValueError("AdaptiveInstanceNorm needs the TF descriptor")
        scale_minus_one, shift = self.mlp(descriptor.float()).chunk(2, dim=1)
        return instance_norm(x, 1.0 + scale_minus_one, shift)


class ConvBlock(nn.Module):
    """Two 3D convolutions, each with instance normalisation and Mish (paper Fig. 2b).

    ``order="paper"``: conv → IN → Mish (twice). ``order="authors"``: Mish → IN → conv
    (pre-activation, as in the released code).

    At a 1³ level (``pointwise=True``) a zero-padded 3×3×3 convolution only ever multiplies its
    centre tap with data, so it is the same function as a 1×1×1 convolution with 27× the weights;
    we use 1×1×1 convolutions there. Instance norm over a single voxel is undefined (zero
    variance: it would output β whatever the input), so the 1³ block has no normalisation, as in
    the authors' code; it is conv → Mish (or Mish → conv).

    With ``descriptor_size`` set, both normalisations are :class:`AdaptiveInstanceNorm`.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        order: str = "paper",
        pointwise: bool = False,
        descriptor_size: int | None = None,
        first_norm: str = "instance",
    ) -> None:
        super().__init__()
        if order not in ("paper", "authors"):
            raise ValueError(f"unknown block order {order!r}")
        self.order = order
        kernel, padding = (1, 0) if pointwise else (3, 1)
        self.conv1 = Conv3d(in_channels, out_channels, kernel, padding=padding)
        self.conv2 = Conv3d(out_channels, out_channels, kernel, padding=padding)
        norm_in = (
            (in_channels, out_channels) if order == "authors" else (out_channels, out_channels)
        )
        if pointwise:
            self.norm1 = self.norm2 = None
        elif descriptor_size is None:
            self.norm1 = InstanceNorm(norm_in[0], scale=first_norm == "instance")
            self.norm2 = InstanceNorm(norm_in[1])
        else:
            self.norm1, self.norm2 = (AdaptiveInstanceNorm(c, descriptor_size) for c in norm_in)

    def _norm(
        self, norm: nn.Module | None, x: torch.Tensor, d: torch.Tensor | None
    ) -> torch.Tensor:
        return x if norm is None else norm(x, d)

    def forward(self, x: torch.Tensor, descriptor: torch.Tensor | None = None) -> torch.Tensor:
        if self.order == "paper":  # Mish acts on fresh tensors here, so in place is safe
            x = _mish(self._norm(self.norm1, self.conv1(x), descriptor))
            return _mish(self._norm(self.norm2, self.conv2(x), descriptor))
        x = self.conv1(self._norm(self.norm1, F.mish(x), descriptor))
        return self.conv2(self._norm(self.norm2, F.mish(x), descriptor))


def _mish(x: torch.Tensor) -> torch.Tensor:
    """Mish, in place when no gradient is needed (saves a full-size allocation per call)."""
    return F.mish(x, inplace=not x.requires_grad)


def downsample(x: torch.Tensor, mode: str) -> torch.Tensor:
    """Halve the resolution of ``[B, C, D, H, W]``.

    "trilinear": trilinear interpolation at the half-resolution voxel centres, which for an exact
    factor 2 (align_corners=False) is the mean of each 2×2×2 cell; computed as that mean
    (``avg_pool3d``; for half precision, which ``avg_pool3d`` on CPU computes through a float32
    copy, as a depthwise 2×2×2 stride-2 convolution with weights 1/8, which keeps the dtype and
    the channels-last layout).
    "nearest": nearest-neighbour, i.e. every second voxel (indices 0, 2, 4, …).
    """
    if mode == "trilinear":
        if x.dtype in (torch.bfloat16, torch.float16):
            c = x.shape[1]
            w = torch.full((c, 1, 2, 2, 2), 0.125, dtype=x.dtype, device=x.device)
            if x.is_contiguous(memory_format=torch.channels_last_3d):
                w = w.contiguous(memory_format=torch.channels_last_3d)
            return F.conv3d(x, w, stride=2, groups=c)
        return F.avg_pool3d(x, 2)
    if mode == "nearest":
        return x[:, :, ::2, ::2, ::2]
    raise ValueError(f"unknown resampling mode {mode!r}")


def upsample(x: torch.Tensor, mode: str) -> torch.Tensor:
    """Double the resolution of ``[B, C, D, H, W]`` (trilinear with align_corners=False, or nearest)."""
    if mode == "trilinear":
        return F.interpolate(x, scale_factor=2.0, mode="trilinear", align_corners=False)
    if mode == "nearest":
        return F.interpolate(x, scale_factor=2.0, mode="nearest")
    raise ValueError(f"unknown resampling mode {mode!r}")
