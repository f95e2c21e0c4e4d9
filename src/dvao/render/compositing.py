"""Front-to-back emission–absorption compositing of blocks of samples, with opacity correction
and early ray termination (``docs/rendering.md``, "Compositing")."""

from __future__ import annotations

import math

import torch


def correct_opacity(alpha: torch.Tensor, ratio: float) -> torch.Tensor:
    """``α' = 1 − (1 − α)^ratio`` with ``ratio = Δ/Δ_ref`` (``α`` itself when ratio is 1)."""
    if ratio == 1.0:
        return alpha
    return 1.0 - (1.0 - alpha) ** ratio


def transmittance_weights(
    alpha: torch.Tensor, transmittance: torch.Tensor, early_stop: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Front-to-back weights ``T_k·α'_k`` of a block of samples, with early termination.

    Args:
        alpha: ``[R, S]`` corrected opacities; transmittance: ``[R]`` ``T`` before the block.
        early_stop: a sample contributes only while ``T > 1 − early_stop``.

    Returns:
        ``(weights [R, S], transmittance after the block [R])``, identical to the sequential loop
        ``if T <= 1 − early_stop: stop; w_k = T·α_k; T *= 1 − α_k``.
    """
    trans = torch.cumprod(torch.cat([transmittance[:, None], 1.0 - alpha], dim=1), dim=1)
    before = trans[:, :-1]
    live = before > 1.0 - early_stop
    weight = torch.where(live, alpha * before, 0.0)
    after = torch.where(live, trans[:, 1:], math.inf).amin(dim=1)
    return weight, torch.minimum(after, transmittance)


def composite(
    color: torch.Tensor,
    alpha: torch.Tensor,
    transmittance: torch.Tensor,
    early_stop: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Emission–absorption of a block: ``(colour added [R, 3], transmittance after [R])``.

    ``color`` is ``[R, S, 3]``; see :func:`transmittance_weights`.
    """
    weight, after = transmittance_weights(alpha, transmittance, early_stop)
    return (weight.unsqueeze(-1) * color).sum(dim=1), after
