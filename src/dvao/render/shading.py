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


def _dot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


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

    Vectors are channel-first (fast on CPU): the first axis holds ``(x, y, z)`` or ``(r, g, b)``.

    Args:
        color: TF colour ``[3, ...]``.
        gradient: intensity gradient ``[3, ...]`` (world ``(x, y, z)``).
        view: unit vectors towards the eye, broadcastable to ``[3, ...]``.
        light: unit vectors towards the light (broadcastable), ``None`` for the headlight.
        ao_s: ambient factor ``[...]`` or a number.

    Returns:
        shaded colour ``[3, ...]`` clamped to ``[0, 1]``.
    """
    norm = torch.sqrt(_dot(gradient, gradient))
    has_normal = norm >= GRADIENT_EPS
    normal = gradient / -torch.clamp(norm, min=GRADIENT_EPS)
    normal = torch.where(_dot(normal, view) < 0, -normal, normal)
    if light is None:
        n_dot_l = _dot(normal, view)
        n_dot_h = n_dot_l
    else:
        half = light + view
        half = half / torch.clamp(torch.sqrt(_dot(half, half)), min=1e-12)
        n_dot_l = _dot(normal, light)
        n_dot_h = _dot(normal, half)
    lit = torch.where(has_normal, torch.clamp(n_dot_l, min=0.0), 1.0)
    spec = torch.where(has_normal, torch.clamp(n_dot_h, min=0.0) ** shininess, 0.0)
    out = color * (ambient * ao_s + diffuse * lit) + specular * spec
    return torch.clamp(out, 0.0, 1.0)


def unshaded(color: torch.Tensor, ao_s: torch.Tensor | float) -> torch.Tensor:
    """Shading off: ``c = TF_rgb · AO_s`` for ``color [3, ...]`` (already in ``[0, 1]``)."""
    return torch.clamp(color * ao_s, 0.0, 1.0)
