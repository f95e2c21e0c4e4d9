"""Per-sample shading: where the ambient-occlusion term enters.

For a sample with transfer-function colour ``TF_rgb`` and sampled ambient occlusion ``AO``
(1 = unoccluded), the renderer uses

* ``AO_s = 1 − strength · (1 − AO)``  (strength in ``[0, 1]``; the renderer samples the occlusion
  ``1 − AO`` trilinearly, so ``AO ≡ 1`` gives ``AO_s = 1`` exactly),
* shading on (two-sided Blinn–Phong):
  ``c = TF_rgb · (k_a · AO_s + k_d · max(N·L, 0)) + k_s · max(N·H, 0)^shininess``,
* shading off: ``c = TF_rgb · AO_s``,

then clamps ``c`` to ``[0, 1]``. ``N = −∇I / |∇I|`` (towards lower intensity), flipped to face the
viewer (``N·V ≥ 0``); ``V`` points from the sample to the eye, ``L`` towards the light (``L = V``
for the headlight), ``H = normalise(L + V)``. Where ``|∇I| < GRADIENT_EPS`` the normal is
undefined: the diffuse factor is 1 and the specular term 0. Only the ambient term carries AO, as
in the paper's "simple texture lookup".
"""

from __future__ import annotations

import torch

GRADIENT_EPS = 1e-6
"""Gradient magnitude (normalised intensity per world unit) below which a sample has no normal."""


def ambient_factor(occlusion: torch.Tensor | float, strength: float) -> torch.Tensor | float:
    """``AO_s = 1 − strength · occlusion`` with ``occlusion = 1 − AO``."""
    return 1.0 - strength * occlusion


def blinn_phong(
    color: torch.Tensor,
    gradient: torch.Tensor,
    view: torch.Tensor,
    light: torch.Tensor | None,
    ao_s: torch.Tensor | float,
    *,
    ambient: float,
    diffuse: float,
    specular: float,
    shininess: float,
) -> torch.Tensor:
    """Two-sided gradient-based Blinn–Phong with AO on the ambient term.

    Args:
        color: TF colour ``[..., 3]``.
        gradient: intensity gradient ``[..., 3]`` (world ``(x, y, z)``).
        view: unit vectors towards the eye, broadcastable to ``[..., 3]``.
        light: unit vectors towards the light (broadcastable), ``None`` for the headlight.
        ao_s: ambient factor ``[...]`` or a number.

    Returns:
        shaded colour ``[..., 3]`` clamped to ``[0, 1]``.
    """
    norm = gradient.norm(dim=-1, keepdim=True)
    has_normal = norm > GRADIENT_EPS
    normal = -gradient / torch.clamp(norm, min=GRADIENT_EPS)
    facing = (normal * view).sum(-1, keepdim=True)
    normal = torch.where(facing < 0, -normal, normal)
    if light is None:
        n_dot_l = (normal * view).sum(-1, keepdim=True)
        n_dot_h = n_dot_l
    else:
        half = light + view
        half = half / torch.clamp(half.norm(dim=-1, keepdim=True), min=1e-12)
        n_dot_l = (normal * light).sum(-1, keepdim=True)
        n_dot_h = (normal * half).sum(-1, keepdim=True)
    lit = torch.where(has_normal, torch.clamp(n_dot_l, min=0.0), torch.ones_like(n_dot_l))
    spec = torch.where(
        has_normal, torch.clamp(n_dot_h, min=0.0) ** shininess, torch.zeros_like(n_dot_h)
    )
    if isinstance(ao_s, torch.Tensor):
        ao_s = ao_s.unsqueeze(-1)
    out = color * (ambient * ao_s + diffuse * lit) + specular * spec
    return torch.clamp(out, 0.0, 1.0)


def unshaded(color: torch.Tensor, ao_s: torch.Tensor | float) -> torch.Tensor:
    """Shading off: ``c = TF_rgb · AO_s`` (already in ``[0, 1]``)."""
    if isinstance(ao_s, torch.Tensor):
        ao_s = ao_s.unsqueeze(-1)
    return torch.clamp(color * ao_s, 0.0, 1.0)
