"""PPO with discount regularization (paper Sec. II-B-2, eqs. 2-3, Appendix B).

rsl-rl's PPO reads ``self.gamma`` in exactly three places: the time-out bootstrap (``process_env_step``), the TD error
δ_t = r_t + γ V(s_{t+1}) − V(s_t) and the GAE recursion A_t = δ_t + γλ A_{t+1} (``compute_returns``); the critic's
target is R_t = A_t + V(s_t).  Handing the parent γ_reg therefore gives the paper's A^{γ_reg} and δ^{γ_reg} (and the
TD(λ) target built from them) without copying any of rsl-rl's code.  The nominal γ is kept separately: it defines
the objective we report (the discounted return logged below) and the optional reward scale γ_reg/γ of the
Appendix's equivalence argument.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from rsl_rl.algorithms import PPO


class GammaRegPPO(PPO):
    """rsl-rl PPO whose advantages, value targets and time-out bootstrap use ``gamma_reg`` instead of ``gamma``.

    ``gamma_reg`` equal to ``gamma`` is stock PPO, bit for bit (algo=normal).  ``reward_scaling=True`` multiplies the
    rewards the learner sees by γ_reg/γ (Appendix: the scaled problem is the one the regularizer argument is about);
    the logged rewards stay unscaled. (CUDA graphs for act and update come by composition:
    parkour.algorithms.cuda_graphs.)
    """

    def __init__(
        self,
        *args,
        gamma: float,
        gamma_reg: float,
        reward_scaling: bool,
        **kwargs,
    ) -> None:
        gamma_reg = float(gamma_reg)
        if not 0.0 < gamma_reg <= 1.0 or not 0.0 < gamma <= 1.0:
            raise ValueError(f"discounts must lie in (0, 1]: gamma={gamma}, gamma_reg={gamma_reg}")
        # The parent's `gamma` is the discount used for learning: hand it γ_reg.
        super().__init__(*args, gamma=gamma_reg, **kwargs)
        self.gamma_nominal = float(gamma)
        self.gamma_reg = gamma_reg
        self.reward_scaling = bool(reward_scaling)
        self.reward_scale = gamma_reg / gamma if reward_scaling else 1.0
        # Per-env step index inside the current episode, for the discounted returns we log (γ^t r_t summed by the
        # rsl-rl logger over each episode).  Allocated lazily: num_envs is only known from the first step.
        self._episode_step: torch.Tensor | None = None

    def process_env_step(
        self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict[str, torch.Tensor]
    ) -> dict[str, torch.Tensor]:
        learn_rewards = rewards * self.reward_scale if self.reward_scaling else rewards
        step_dict = super().process_env_step(obs, learn_rewards, dones, extras)
        # Log the task's own (unscaled) reward and both discounted returns.
        step_dict["Training/mean_reward"] = rewards
        if self._episode_step is None or self._episode_step.shape != rewards.shape:
            with torch.inference_mode(False):
                self._episode_step = torch.zeros(rewards.shape, dtype=torch.float, device=rewards.device)
        t = self._episode_step
        step_dict["Training/discounted_return_gamma"] = rewards * torch.pow(self.gamma_nominal, t)
        step_dict["Training/discounted_return_gamma_reg"] = rewards * torch.pow(self.gamma_reg, t)
        t.add_(1.0).mul_(1.0 - dones.float().view_as(t))
        return step_dict

    def update(self) -> tuple[dict[str, float], dict[str, float]]:
        # Value statistics of this rollout, read before the parent's update consumes the storage.
        mean_value = self.storage.values.mean().item()
        mean_return = self.storage.returns.mean().item()
        loss_dict, stats_dict = super().update()
        stats_dict.update(
            {
                "Algo/gamma": self.gamma_nominal,
                "Algo/gamma_reg": self.gamma_reg,
                "Algo/reward_scale": self.reward_scale,
                "Value/mean_value": mean_value,
                "Value/mean_target": mean_return,
            }
        )
        return loss_dict, stats_dict
