"""Lookahead (Zhang et al. 2019) over torch's RAdam: the paper's optimiser ("Ranger").

Every ``k`` inner steps the slow weights move ``alpha`` of the way to the fast weights,
``slow ← slow + alpha · (fast − slow)``, and the fast weights restart from them.
"""

from __future__ import annotations

from typing import Any

import torch


class Lookahead:
    """Lookahead around an inner optimiser (state: the slow weights and the step counter)."""

    def __init__(self, inner: torch.optim.Optimizer, k: int = 6, alpha: float = 0.5):
        if k < 1 or not 0 < alpha <= 1:
            raise ValueError(f"Lookahead needs k ≥ 1 and 0 < alpha ≤ 1, got k={k}, alpha={alpha}")
        self.inner = inner
        self.k = int(k)
        self.alpha = float(alpha)
        self.counter = 0
        self.slow = [p.detach().clone() for g in inner.param_groups for p in g["params"]]

    @property
    def param_groups(self) -> list[dict[str, Any]]:
        return self.inner.param_groups

    def _params(self) -> list[torch.Tensor]:
        return [p for g in self.inner.param_groups for p in g["params"]]

    def zero_grad(self, set_to_none: bool = True) -> None:
        self.inner.zero_grad(set_to_none=set_to_none)

    def step(self) -> None:
        """One inner step, then the Lookahead update every ``k`` steps."""
        self.inner.step()
        self.after_inner_step()

    @torch.no_grad()
    def after_inner_step(self) -> None:
        """The Lookahead part alone (for callers that step the inner optimiser, e.g. GradScaler)."""
        self.counter += 1
        if self.counter % self.k:
            return
        for p, s in zip(self._params(), self.slow):
            s.add_(p.detach() - s, alpha=self.alpha)
            p.copy_(s)

    def state_dict(self) -> dict[str, Any]:
        return {
            "inner": self.inner.state_dict(),
            "counter": self.counter,
            "slow": self.slow,
            "k": self.k,
            "alpha": self.alpha,
        }

    @torch.no_grad()
    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.inner.load_state_dict(state["inner"])
        self.counter = int(state["counter"])
        for s, v in zip(self.slow, state["slow"]):
            s.copy_(v)


def ranger(params, lr: float = 1e-3, k: int = 6, alpha: float = 0.5) -> Lookahead:
    """RAdam (torch defaults: betas (0.9, 0.999), eps 1e-8) wrapped in Lookahead(k, alpha)."""
    return Lookahead(torch.optim.RAdam(params, lr=lr), k=k, alpha=alpha)
