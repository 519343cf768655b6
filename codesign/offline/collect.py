"""Interaction data for the offline baselines: rollouts of an online-RL policy on robots of one morphology.

Offline-PCODP (Chen 2023) and EAT (Yu 2023) first train a policy with online RL on each of a few typical
morphologies, then learn one design-conditioned policy offline from what those policies did. A shard holds T steps
of N robots (the layout codesign.offline.dataset reads): the observation each action was taken from, the applied
(clipped) action, the reward, the episode ends and time-outs, the step within the episode, and ξ per robot. The
behaviour policy samples from its Gaussian (``stochastic``) so the data covers more than the mean action, as the
online-RL interactions the baselines learn from would.
"""

from __future__ import annotations

import time

import torch


@torch.inference_mode()
def collect_shard(env, policy, steps: int, stochastic: bool = True, log=print, every: int = 100) -> dict:
    """Run ``policy`` (an rsl-rl inference model) on ``env`` for ``steps`` policy steps from a reset; the shard is
    kept on the CPU in float16 observations (hundreds of MB per morphology at GPU sizes)."""
    if steps < 2:
        raise ValueError(f"collect: need at least 2 steps per shard, got {steps}")
    n = env.num_envs
    obs = env.reset()
    s_obs = obs["policy"].shape[-1]
    shard = {
        "obs": torch.empty(steps, n, s_obs, dtype=torch.float16),
        "actions": torch.empty(steps, n, int(env.num_actions)),
        "rewards": torch.empty(steps, n),
        "dones": torch.empty(steps, n, dtype=torch.bool),
        "timeouts": torch.empty(steps, n, dtype=torch.bool),
        "ep_step": torch.empty(steps, n, dtype=torch.int32),
        "xi": env.xi.detach().float().cpu().clone(),
    }
    t0 = time.perf_counter()
    for t in range(steps):
        # float16 keeps a 16-morphology dataset in GPU memory; a diverging world's huge values must not become inf
        shard["obs"][t] = torch.nan_to_num(obs["policy"], 0.0, 6e4, -6e4).clamp(-6e4, 6e4).half().cpu()
        shard["ep_step"][t] = env.episode_length_buf.int().cpu()
        obs, rew, dones, extras = env.step(policy(obs, stochastic_output=stochastic))
        shard["actions"][t] = env.actions.cpu()  # as applied: clipped to ±clip_actions
        shard["rewards"][t] = rew.cpu()
        shard["dones"][t] = dones.bool().cpu()
        shard["timeouts"][t] = (extras["time_outs"].bool() & dones.bool()).cpu()
        if log and every and (t + 1) % every == 0:
            done = shard["dones"][: t + 1]
            log(f"[collect] step {t + 1}/{steps}: {int(done.sum())} episodes ended, "
                f"{(t + 1) * n / (time.perf_counter() - t0):,.0f} steps/s")
    return shard
