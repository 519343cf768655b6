"""TD3-BC (Fujimoto & Gu 2021, "A minimalist approach to offline RL"): TD3 plus a behaviour-cloning term.

The actor maximizes λ·Q(s, π(s)) - (π(s) - a)² with λ = α / mean|Q| (detached), which keeps the policy near the
data where the critic cannot be trusted; everything else is TD3 (target smoothing, clipped double-Q, delayed actor).
State normalization lives inside the actor and critic as buffers, so ``policy_module()`` maps a raw state
cat(obs, ξ) to an action on its own.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

from codesign.offline.common import StateNormalizer, StrictConfig


@dataclass
class TD3BCConfig(StrictConfig):
    hidden: tuple = (512, 256, 128)
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    batch_size: int = 1024
    discount: float = 0.99
    tau: float = 0.005
    policy_noise: float = 0.2
    noise_clip: float = 0.5
    policy_freq: int = 2
    alpha: float = 2.5
    max_action: float = 1.0


def mlp(inp: int, hidden, out: int) -> nn.Sequential:
    layers, last = [], inp
    for h in hidden:
        layers += [nn.Linear(last, h), nn.ELU()]
        last = h
    return nn.Sequential(*layers, nn.Linear(last, out))


class Actor(nn.Module):
    def __init__(self, state_dim, action_dim, hidden, max_action, mean, std):
        super().__init__()
        self.norm = StateNormalizer(mean, std)
        self.net = mlp(state_dim, hidden, action_dim)
        self.max_action = float(max_action)

    def forward(self, s: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(self.norm(s))) * self.max_action


class TwinCritic(nn.Module):
    def __init__(self, state_dim, action_dim, hidden, mean, std):
        super().__init__()
        self.norm = StateNormalizer(mean, std)
        self.q1 = mlp(state_dim + action_dim, hidden, 1)
        self.q2 = mlp(state_dim + action_dim, hidden, 1)

    def forward(self, s, a):
        x = torch.cat([self.norm(s), a], dim=-1)
        return self.q1(x), self.q2(x)

    def first(self, s, a):
        return self.q1(torch.cat([self.norm(s), a], dim=-1))


class TD3BC:
    def __init__(self, state_dim: int, action_dim: int, cfg: TD3BCConfig | None = None,
                 state_mean=None, state_std=None, device="cpu"):
        self.cfg = cfg = cfg or TD3BCConfig()
        self.device = torch.device(device)
        mean = torch.zeros(state_dim) if state_mean is None else torch.as_tensor(state_mean).cpu()
        std = torch.ones(state_dim) if state_std is None else torch.as_tensor(state_std).cpu()
        self.actor = Actor(state_dim, action_dim, cfg.hidden, cfg.max_action, mean, std).to(self.device)
        self.critic = TwinCritic(state_dim, action_dim, cfg.hidden, mean, std).to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr)
        self.total_it = 0

    def update(self, batch: dict) -> dict:
        """One TD3-BC step. Values are detached 0-dim tensors (no GPU sync here; float() them when logging)."""
        cfg = self.cfg
        s, a, r, s2, not_done = (batch[k].to(self.device) for k in ("s", "a", "r", "s2", "not_done"))
        r, not_done = r.reshape(-1, 1), not_done.reshape(-1, 1)
        self.total_it += 1

        with torch.no_grad():  # target policy smoothing + clipped double-Q
            noise = (torch.randn_like(a) * cfg.policy_noise).clamp(-cfg.noise_clip, cfg.noise_clip) * cfg.max_action
            a2 = (self.actor_target(s2) + noise).clamp(-cfg.max_action, cfg.max_action)
            target = r + not_done * cfg.discount * torch.min(*self.critic_target(s2, a2))
        q1, q2 = self.critic(s, a)
        critic_loss = F.mse_loss(q1, target) + F.mse_loss(q2, target)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        actor_loss = None
        if self.total_it % cfg.policy_freq == 0:  # delayed actor and target updates
            pi = self.actor(s)
            q = self.critic.first(s, pi)
            lmbda = cfg.alpha / q.abs().mean().detach()
            bc_mse = F.mse_loss(pi, a)
            actor_loss = -lmbda * q.mean() + bc_mse
            self.actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_opt.step()
            self._soft_update()
            actor_loss, bc_mse = actor_loss.detach(), bc_mse.detach()
        else:
            with torch.no_grad():
                bc_mse = F.mse_loss(self.actor(s), a)
        return {"critic_loss": critic_loss.detach(), "actor_loss": actor_loss, "q_mean": q1.detach().mean(),
                "bc_mse": bc_mse}

    @torch.no_grad()
    def _soft_update(self):
        for net, tgt in ((self.actor, self.actor_target), (self.critic, self.critic_target)):
            for p, tp in zip(net.parameters(), tgt.parameters()):
                tp.lerp_(p, self.cfg.tau)

    @torch.no_grad()
    def act(self, s: torch.Tensor) -> torch.Tensor:
        return self.actor(s.to(self.device))

    def policy_module(self) -> nn.Module:
        """The live actor (raw state -> action, normalization inside); deepcopy it to freeze a snapshot."""
        return self.actor

    def state_dict(self) -> dict:
        return {"cfg": asdict(self.cfg), "total_it": self.total_it,
                "actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "actor_target": self.actor_target.state_dict(), "critic_target": self.critic_target.state_dict(),
                "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict()}

    def load_state_dict(self, sd: dict) -> None:
        """Optimizer states are deep-copied: torch keeps their tensors by reference, which would tie two agents."""
        for k in ("actor", "critic", "actor_target", "critic_target", "actor_opt", "critic_opt"):
            getattr(self, k).load_state_dict(copy.deepcopy(sd[k]) if k.endswith("_opt") else sd[k])
        self.total_it = int(sd["total_it"])
