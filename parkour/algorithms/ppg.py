"""Phasic Policy Gradient (Cobbe et al., ICML 2021), the paper's "PPG" regularization baseline (Sec. III-B).

Policy phase: ``n_policy_iterations`` ordinary (γ_reg-)PPO iterations, each rollout's observations and value targets
kept in a buffer.  Auxiliary phase: ``aux_epochs`` passes over the buffer that (a) train the value network on the
stored targets and (b) distill the targets into an auxiliary value head on the *policy* trunk, under a behaviour-
cloning KL term that keeps the policy where the policy phase left it:

    L_joint = 0.5 E[(V_aux(s) - V_targ)^2] + clone_coef * E[KL(pi_old(.|s) || pi(.|s))]
    L_value = 0.5 E[(V(s) - V_targ)^2]

The actor must be a :class:`PPGActorModel` (an rsl-rl MLPModel plus the auxiliary head; export ignores the head).
"""

from __future__ import annotations

import torch
import torch.nn as nn
from tensordict import TensorDict

from rsl_rl.models import MLPModel
from parkour.algorithms.gamma_reg_ppo import GammaRegPPO


class PPGActorModel(MLPModel):
    """rsl-rl MLP actor with an auxiliary value head on the last hidden layer (PPG's shared-trunk value)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        last = self.mlp[-1]
        if not isinstance(last, nn.Linear):
            raise ValueError("PPGActorModel needs an MLP ending in a linear layer (a Gaussian action head)")
        self.aux_value_head = nn.Linear(last.in_features, 1)

    def aux_forward(self, obs: TensorDict) -> tuple[torch.Tensor, torch.Tensor]:
        """Return (raw MLP output for the action distribution, auxiliary value) from one trunk pass."""
        x = self.get_latent(obs)
        layers = list(self.mlp)
        for layer in layers[:-1]:
            x = layer(x)
        return layers[-1](x), self.aux_value_head(x)


class PPGPPO(GammaRegPPO):
    """GammaRegPPO policy phase + PPG auxiliary phase every ``n_policy_iterations`` updates."""

    graphable_update = False  # the auxiliary phase steps the same optimizer and parameters outside the graph

    def __init__(
        self,
        *args,
        n_policy_iterations: int,
        aux_epochs: int,
        aux_num_mini_batches: int | None,
        clone_coef: float,
        aux_learning_rate: float | None,
        **kwargs,
    ) -> None:
        super().__init__(*args, **kwargs)
        if not hasattr(self._raw_actor, "aux_forward"):
            raise ValueError("PPG needs actor.class_name = parkour.algorithms.ppg:PPGActorModel")
        if n_policy_iterations < 1 or aux_epochs < 1:
            raise ValueError("PPG needs n_policy_iterations >= 1 and aux_epochs >= 1")
        self.n_policy_iterations = int(n_policy_iterations)
        self.aux_epochs = int(aux_epochs)
        # Default: the same mini-batch size as the policy phase.
        self.aux_num_mini_batches = aux_num_mini_batches or self.num_mini_batches * self.n_policy_iterations
        self.clone_coef = float(clone_coef)
        params = list(dict.fromkeys([*self._raw_actor.parameters(), *self._raw_critic.parameters()]))
        self.aux_optimizer = torch.optim.Adam(params, lr=aux_learning_rate or self.learning_rate)
        self._aux_groups = list(dict.fromkeys([*self._raw_actor.obs_groups, *self._raw_critic.obs_groups]))
        self._buffer: list[tuple[TensorDict, torch.Tensor]] = []

    def update(self) -> tuple[dict[str, float], dict[str, float]]:
        # Keep this rollout's observations and value targets for the auxiliary phase (the parent leaves them intact,
        # but the next rollout overwrites them).
        obs = self.storage.observations.select(*self._aux_groups).flatten(0, 1).clone()
        self._buffer.append((obs, self.storage.returns.flatten(0, 1).clone()))
        loss_dict, stats_dict = super().update()
        stats_dict["PPG/buffered_iterations"] = len(self._buffer)
        if len(self._buffer) >= self.n_policy_iterations:
            loss_dict.update(self.auxiliary_phase())
            self._buffer.clear()
        return loss_dict, stats_dict

    def auxiliary_phase(self) -> dict[str, float]:
        """Run PPG's auxiliary phase on the buffered rollouts; return its mean losses."""
        obs = torch.cat([o for o, _ in self._buffer], dim=0)
        targets = torch.cat([r for _, r in self._buffer], dim=0)
        n = targets.shape[0]
        actor, critic = self._raw_actor, self._raw_critic
        # pi_old: the policy as the policy phase left it, evaluated once on all buffered states.
        with torch.no_grad():
            old_params = []
            for chunk in torch.split(torch.arange(n, device=targets.device), 65536):
                actor(obs[chunk], stochastic_output=True)
                old_params.append(tuple(p.detach() for p in actor.output_distribution_params))
            old_params = tuple(torch.cat(ps, dim=0) for ps in zip(*old_params))

        sums = {"aux_value": 0.0, "aux_clone_kl": 0.0, "aux_critic": 0.0}
        count = 0
        for _ in range(self.aux_epochs):
            perm = torch.randperm(n, device=targets.device)
            for idx in torch.tensor_split(perm, self.aux_num_mini_batches):
                if idx.numel() == 0:
                    continue
                batch, target = obs[idx], targets[idx]
                mlp_out, aux_value = actor.aux_forward(batch)
                actor.distribution.update(mlp_out)
                kl = actor.get_kl_divergence(tuple(p[idx] for p in old_params), actor.output_distribution_params)
                aux_loss = 0.5 * (aux_value - target).pow(2).mean()
                clone_loss = kl.mean()
                critic_loss = 0.5 * (critic(batch) - target).pow(2).mean()
                loss = aux_loss + self.clone_coef * clone_loss + critic_loss
                self.aux_optimizer.zero_grad()
                loss.backward()
                if self.is_multi_gpu:  # average the auxiliary gradients across ranks, as PPO.update does
                    self.reduce_parameters()
                nn.utils.clip_grad_norm_(actor.parameters(), self.max_grad_norm)
                nn.utils.clip_grad_norm_(critic.parameters(), self.max_grad_norm)
                self.aux_optimizer.step()
                sums["aux_value"] += aux_loss.item()
                sums["aux_clone_kl"] += clone_loss.item()
                sums["aux_critic"] += critic_loss.item()
                count += 1
        return {k: v / max(count, 1) for k, v in sums.items()}

    def save(self) -> dict:
        saved = super().save()
        saved["ppg_aux_optimizer_state_dict"] = self.aux_optimizer.state_dict()
        return saved

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        load_iteration = super().load(loaded_dict, load_cfg, strict)
        cfg = self.get_default_load_cfg() if load_cfg is None else load_cfg
        if cfg.get("optimizer") and "ppg_aux_optimizer_state_dict" in loaded_dict:
            self.aux_optimizer.load_state_dict(loaded_dict["ppg_aux_optimizer_state_dict"])
        return load_iteration
