"""Activation regularization of the critic (the paper's "A-Reg" baseline, Sec. III-B).

The critic loss gets ``coef * mean(V(s)^2)`` over each mini-batch.  rsl-rl builds its loss inside one ``update()``
method; rather than copying that method, a forward hook on the critic attaches a gradient hook to the value tensor
the parent computes for the loss, adding d/dV [coef * mean(V^2)] = 2 coef V / n to the gradient flowing into it.
Because V enters the loss only through that tensor, this is exactly the gradient of (parent loss + penalty).
"""

from __future__ import annotations

import torch

from parkour.algorithms.gamma_reg_ppo import GammaRegPPO


def value_penalty(values: torch.Tensor, coef: float) -> torch.Tensor:
    """The A-Reg penalty coef * E[V(s)^2] on a batch of values."""
    return coef * values.pow(2).mean()


class ARegPPO(GammaRegPPO):
    """GammaRegPPO + ``value_reg_coef`` * mean V(s)^2 in the critic loss."""

    graphable_update = False  # the penalty rides on a critic forward hook, which the graphed step does not run

    def __init__(self, *args, value_reg_coef: float, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if value_reg_coef < 0:
            raise ValueError(f"value_reg_coef must be >= 0, got {value_reg_coef}")
        self.value_reg_coef = float(value_reg_coef)
        self._penalty_sum = 0.0
        self._penalty_count = 0

    def _on_critic_forward(self, module, inputs, values: torch.Tensor) -> None:
        if not values.requires_grad:  # rollout / bootstrap passes run without autograd
            return
        coef = self.value_reg_coef
        detached = values.detach()
        self._penalty_sum += value_penalty(detached, coef).item()
        self._penalty_count += 1
        values.register_hook(lambda grad: grad + (2.0 * coef / detached.numel()) * detached)

    def update(self) -> tuple[dict[str, float], dict[str, float]]:
        self._penalty_sum, self._penalty_count = 0.0, 0
        handle = self._raw_critic.register_forward_hook(self._on_critic_forward)
        try:
            loss_dict, stats_dict = super().update()
        finally:
            handle.remove()
        loss_dict["value_reg"] = self._penalty_sum / max(self._penalty_count, 1)
        return loss_dict, stats_dict
