"""A tiny rsl-rl VecEnv with point-mass dynamics, for unit tests of the *algorithms* only.

The jobs tests use the real envs.parkour_env.ParkourEnv; this one exists so PPO maths can be checked in milliseconds.
State x in R^3 is pushed by the first three action dims (plus noise); the reward prefers x near a per-env privileged
target p, which only the critic observes (asymmetric actor-critic, like the parkour env).  Episodes time out after
``max_episode_length`` steps or terminate when |x| leaves a box.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from rsl_rl.env import VecEnv


class PointMassVecEnv(VecEnv):
    def __init__(self, num_envs: int = 8, num_actions: int = 4, max_episode_length: int = 10, device: str = "cpu"):
        self.num_envs = num_envs
        self.num_actions = num_actions
        self.max_episode_length = max_episode_length
        self.device = device
        self.cfg = {"name": "point_mass"}
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long, device=device)
        self.x = torch.zeros(num_envs, 3, device=device)
        self.target = torch.zeros(num_envs, 3, device=device)
        self._reset(torch.arange(num_envs, device=device))

    def _reset(self, ids: torch.Tensor) -> None:
        self.x[ids] = 0.5 * torch.randn(len(ids), 3, device=self.device)
        self.target[ids] = torch.rand(len(ids), 3, device=self.device) - 0.5
        self.episode_length_buf[ids] = 0

    def get_observations(self) -> TensorDict:
        policy = self.x.clone()
        critic = torch.cat([self.x, self.target], dim=-1)
        return TensorDict({"policy": policy, "critic": critic}, batch_size=[self.num_envs], device=self.device)

    def step(self, actions: torch.Tensor):
        a = actions.clamp(-1.0, 1.0)
        self.x = self.x + 0.1 * a[:, :3] + 0.01 * torch.randn_like(self.x)
        self.episode_length_buf += 1
        reward = 1.0 - (self.x - self.target).pow(2).sum(-1) - 0.01 * a.pow(2).sum(-1)
        terminated = self.x.abs().max(dim=-1).values > 2.0
        time_outs = self.episode_length_buf >= self.max_episode_length
        dones = terminated | time_outs
        done_ids = dones.nonzero(as_tuple=False).flatten()
        if len(done_ids):
            self._reset(done_ids)
        extras = {"time_outs": time_outs & ~terminated, "log": {"terminated": terminated.float().mean()}}
        return self.get_observations(), reward, dones.long(), extras
