"""The per-episode bookkeeping of ParkourEnv as plain functions of what they read: where an episode ends, its
evaluation statistics and the per-step log means (``end_episodes``) and the terrain curriculum (``update_curriculum``);
where one begins, its tile, goals, spawn point and command, and the zeroed per-episode buffers (``begin_episodes``).
All are masked by a (N,) bool (static shapes), so they run inside ParkourEnv's captured "post" graph, updating the
env's persistent buffers in place.

Evaluation: env.reset_eval_stats(), step ..., env.episode_stats("first"|"mean") -> STAT_KEYS, rew_<term> (the
episode's sum of each weighted reward term / episode_length_s, as logged) and "episodes".
"""
from __future__ import annotations

import torch

from envs import terrain as T
from envs.task_terms import StepState

STAT_KEYS = ("return", "goals_reached", "goal_fraction", "fell", "length", "max_gap_cleared",
             "max_platform_cleared", "obstacles_cleared", "level", "parked", "col")


def episode_values(env, terminated: torch.Tensor) -> dict:
    """Statistics of the current episode of every env (N,) (read where it ends)."""
    lv, col = env.terrain_levels, env.terrain_cols
    passed = env.max_x[:, None] - env.clear_behind > env.tile_obs_end[lv, col]  # (N, K) hind hips past it
    best = (env.tile_value[lv, col] * passed).max(dim=-1).values
    ttype = env.tile_type[lv, col]
    return {
        "return": env.ep_return,
        "goals_reached": env.goal_idx.float(),
        "goal_fraction": env.goal_idx.float() / env.num_goals,
        "fell": terminated.float(),
        "length": env.episode_length_buf.float(),
        "max_gap_cleared": best * (ttype == T.TYPE_ID["gap"]),
        "max_platform_cleared": best * (ttype == T.TYPE_ID["platform"]),
        "obstacles_cleared": passed.float().sum(-1),
        "level": lv.float(),
        "parked": env._parked.float(),     # ended parked: a time-out in front of an obstacle
        "col": col.float(),                # with "level": the tile the episode ran on
        **{"rew_" + k: v / float(env.env_cfg.episode_length_s) for k, v in env.episode_sums.items()},
    }


def end_episodes(env, dones: torch.Tensor, terminated: torch.Tensor) -> None:
    """Masked by dones: the evaluation statistics (first and sum per env) and this step's log means."""
    vals = episode_values(env, terminated)
    d = dones.float()
    first = dones & (env._stats_count == 0)
    for k, v in vals.items():
        env._stats_first[k].copy_(torch.where(first, v, env._stats_first[k]))
        env._stats_sum[k].add_(v * d)
    env._stats_count.add_(dones.long())
    T_s = float(env.env_cfg.episode_length_s)
    nd = d.sum()
    inv = 1.0 / nd.clamp(min=1.0)
    logs = [(v * d).sum() * inv / T_s for v in env.episode_sums.values()]
    logs += [env.terrain_levels.float().mean(), (vals["goal_fraction"] * d).sum() * inv,
             (vals["fell"] * d).sum() * inv, (env._diverged.float() * d).sum() * inv,
             (vals["parked"] * d).sum() * inv, nd, env._parked.float().mean()]
    # per tile type (the robots now on a tile of that type): mean level and parked fraction
    onehot = (env.tile_type[env.terrain_levels, env.terrain_cols][:, None] == env._type_ids[None]).float()
    per_type = torch.stack([env.terrain_levels.float(), env._parked.float()], -1).T @ onehot   # (2, K)
    per_type = per_type / onehot.sum(0).clamp(min=1.0)
    env._log_vec.copy_(torch.cat([torch.stack(logs), per_type.reshape(-1)]))


def update_curriculum(env, dones: torch.Tensor, st: StepState) -> None:
    """Masked by dones: EP's terrain curriculum (terrain.update_levels on the distance from the spawn point), and
    with env.curriculum.change_column a new random type column now and then, keeping the level."""
    if not env.curriculum:
        return
    cc = env.env_cfg.curriculum
    dist = (st.pos[:, :2] - env.env_spawn[:, :2]).norm(dim=-1)
    new = T.update_levels(env.terrain_levels, dist, env.v_cmd, float(env.env_cfg.episode_length_s),
                          env.goal_idx >= env.num_goals, cc, env.terrain.num_rows, rnd=env._rand_level)
    env.terrain_levels.copy_(torch.where(dones, new, env.terrain_levels))
    p = float(cc.change_column)
    if p > 0:
        env.terrain_cols.copy_(torch.where(dones & (env._rand_switch < p), env._rand_col, env.terrain_cols))


def begin_episodes(env, mask: torch.Tensor) -> None:
    """Masked: new episode bookkeeping for the envs in mask (tile goals, spawn point, command, zeroed buffers).
    The sim reset of the same envs follows (ParkourEnv._sim_reset, or _reset_done_worlds with env.reset_in_graph)."""
    m1 = mask[:, None]
    env.sampler.assign(mask, env.terrain_levels, env.terrain_cols)
    env.env_goals.copy_(torch.where(mask[:, None, None], env.tile_goals[env.terrain_levels, env.terrain_cols],
                                    env.env_goals))
    spawn = env._spawn_pos()
    env.env_spawn.copy_(torch.where(m1, spawn, env.env_spawn))
    env.v_cmd.copy_(torch.where(mask, env._rand_v, env.v_cmd))
    env.goal_idx.masked_fill_(mask, 0)
    env.episode_length_buf.masked_fill_(mask, 0)
    env.actions.masked_fill_(m1, 0.0)
    env.last_actions.masked_fill_(m1, 0.0)
    env.max_x.copy_(torch.where(mask, spawn[:, 0], env.max_x))
    env._progress_x.copy_(torch.where(mask, spawn[:, 0], env._progress_x))
    env._progress_step.masked_fill_(mask, 0)
    env._parked.masked_fill_(mask, False)
    env.ep_return.masked_fill_(mask, 0.0)
    for v in env.episode_sums.values():
        v.masked_fill_(mask, 0.0)
