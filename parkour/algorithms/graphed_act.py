"""rsl-rl's ``PPO.act`` recorded once as a CUDA graph and replayed at every rollout step.

Why: at 6144 robots the policy step of a rollout (actor forward, sample, critic forward, log-prob) is a few dozen
small kernels, and its cost is their launches: 1.5 ms per step on an H100, 0.035 s of a 0.455 s iteration. The
arithmetic is well under 0.1 ms.

How: the graph records rsl-rl's own ``act`` on a static copy of the observations. A replay refills the copy, replays
the graph, and points the transition at the graph's output tensors. The storage copies them in ``process_env_step``,
before the next replay overwrites them. The Gaussian is sampled as ``Normal.rsample`` does (graph_safe_sampling:
``torch.normal`` with a tensor std syncs with the host), its noise from torch's graph-safe generator: the same
distribution as eager sampling. Observations of another shape or structure cause a new capture.
"""

from __future__ import annotations

import warnings

import torch
from rsl_rl.algorithms import PPO

from envs.cuda_graphs import capture, side_stream
from parkour.algorithms.graphed_update import graph_safe_sampling


class GraphedAct:
    """``act(obs)`` = ``PPO.act(alg, obs)``; the first call runs eagerly (warm-up), the second captures."""

    def __init__(self, alg) -> None:
        self.alg = alg
        self.device = torch.device(alg.device)
        self._graph = None
        self._calls = 0
        self._signature = None

    def act(self, obs):
        alg = self.alg
        signature = tuple((k, tuple(v.shape), v.dtype) for k, v in sorted(obs.items()))
        if signature != self._signature:
            self._signature, self._graph, self._calls = signature, None, 0
        if self._graph is None:
            self._calls += 1
            if self._calls == 1:  # the eager warm-up
                with side_stream(self.device):
                    return PPO.act(alg, obs)
            if not self._capture(obs):
                return PPO.act(alg, obs)
        for key, value in obs.items():
            self._obs[key].copy_(value)
        self._graph.replay()
        t = alg.transition
        t.hidden_states = (None, None)
        t.actions, t.values, t.actions_log_prob, t.distribution_params = self._out
        t.observations = obs
        return t.actions

    def _capture(self, obs) -> bool:
        alg = self.alg
        self._obs = obs.clone()
        graph = torch.cuda.CUDAGraph()
        torch.cuda.synchronize(self.device)
        with graph_safe_sampling(alg.actor):
            err = capture(graph, lambda: PPO.act(alg, self._obs), self.device)
        if err is not None:  # keep training, eagerly, but say so
            warnings.warn(f"CUDA graph capture of the policy step failed ({err}); running rsl-rl's act eagerly")
            alg._graphed_act = None
            return False
        t = alg.transition
        self._out = (t.actions, t.values, t.actions_log_prob, t.distribution_params)
        self._graph = graph
        return True
