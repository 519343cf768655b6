"""EpisodeBook: the per-episode bookkeeping of ParkourEnv: where an episode ends, its evaluation statistics, the
per-step log means and the terrain curriculum; where one begins, its tile, goals, spawn point and command, and the
zeroed per-episode buffers. Both are masked by a (N,) bool (static shapes), so they run inside ParkourEnv's captured
"post" graph; a mixin, as they update the env's persistent buffers in place.

Evaluation: reset_eval_stats(), step ..., episode_stats("first"|"mean") -> STAT_KEYS, rew_<term> (the episode's
sum of each weighted reward term / episode_length_s, as logged) and "episodes".
"""
from __future__ import annotations

import torch

from envs import terrain as T

STAT_KEYS = ("return", "goals_reached", "goal_fraction", "fell", "length", "max_gap_cleared",
             "max_platform_cleared", "obstacles_cleared", "level", "parked", "col")


class EpisodeBook:
    def _episode_values(self, terminated):
        """Statistics of the current episode of every env (N,) (read where it ends)."""
        lv, col = self.terrain_levels, self.terrain_cols
        passed = self.max_x[:, None] - self.clear_behind > self.tile_obs_end[lv, col]  # (N, K) hind hips past it
        best = (self.tile_value[lv, col] * passed).max(dim=-1).values
        ttype = self.tile_type[lv, col]
        return {
            "return": self.ep_return,
            "goals_reached": self.goal_idx.float(),
            "goal_fraction": self.goal_idx.float() / self.num_goals,
            "fell": terminated.float(),
            "length": self._episode_length.float(),
            "max_gap_cleared": best * (ttype == T.TYPE_ID["gap"]),
            "max_platform_cleared": best * (ttype == T.TYPE_ID["platform"]),
            "obstacles_cleared": passed.float().sum(-1),
            "level": lv.float(),
            "parked": self._parked.float(),     # ended parked: a time-out in front of an obstacle
            "col": col.float(),                 # with "level": the tile the episode ran on
            **{"rew_" + k: v / float(self._env.episode_length_s) for k, v in self.episode_sums.items()},
        }

    def _end_episodes(self, dones, terminated, st):
        """Masked by dones: evaluation statistics, the per-step log means, the curriculum."""
        vals = self._episode_values(terminated)
        d = dones.float()
        first = dones & (self._stats_count == 0)
        for k, v in vals.items():
            self._stats_first[k].copy_(torch.where(first, v, self._stats_first[k]))
            self._stats_sum[k].add_(v * d)
        self._stats_count.add_(dones.long())
        T_s = float(self._env.episode_length_s)
        nd = d.sum()
        inv = 1.0 / nd.clamp(min=1.0)
        logs = [(v * d).sum() * inv / T_s for v in self.episode_sums.values()]
        logs += [self.terrain_levels.float().mean(), (vals["goal_fraction"] * d).sum() * inv,
                 (vals["fell"] * d).sum() * inv, (self._diverged.float() * d).sum() * inv,
                 (vals["parked"] * d).sum() * inv, nd, self._parked.float().mean()]
        # per tile type (the robots now on a tile of that type): mean level and parked fraction
        onehot = (self.tile_type[self.terrain_levels, self.terrain_cols][:, None] == self._type_ids[None]).float()
        per_type = torch.stack([self.terrain_levels.float(), self._parked.float()], -1).T @ onehot   # (2, K)
        per_type = per_type / onehot.sum(0).clamp(min=1.0)
        self._log_vec.copy_(torch.cat([torch.stack(logs), per_type.reshape(-1)]))
        if self.curriculum:
            dist = (st["pos"][:, :2] - self.env_spawn[:, :2]).norm(dim=-1)
            new = T.update_levels(self.terrain_levels, dist, self.v_cmd, T_s, self.goal_idx >= self.num_goals,
                                  self._env.curriculum, self.terrain.num_rows, rnd=self._rand_level)
            self.terrain_levels.copy_(torch.where(dones, new, self.terrain_levels))
            p = float(self._env.curriculum.change_column)
            if p > 0:  # a new type column now and then, keeping the level
                self.terrain_cols.copy_(torch.where(dones & (self._rand_switch < p), self._rand_col,
                                                    self.terrain_cols))

    def _begin_episodes(self, mask):
        """Masked: new episode bookkeeping for the envs in mask (tile goals, spawn point, command, zeroed buffers).
        The sim reset of the same envs follows (_sim_reset, or _reset_done_worlds with env.reset_in_graph)."""
        m1 = mask[:, None]
        self.sampler.assign(mask, self.terrain_levels, self.terrain_cols)
        self.env_goals.copy_(torch.where(mask[:, None, None], self.tile_goals[self.terrain_levels,
                                                                             self.terrain_cols], self.env_goals))
        spawn = self._spawn_pos()
        self.env_spawn.copy_(torch.where(m1, spawn, self.env_spawn))
        self.v_cmd.copy_(torch.where(mask, self._rand_v, self.v_cmd))
        self.goal_idx.masked_fill_(mask, 0)
        self._episode_length.masked_fill_(mask, 0)
        self.actions.masked_fill_(m1, 0.0)
        self.last_actions.masked_fill_(m1, 0.0)
        self.max_x.copy_(torch.where(mask, spawn[:, 0], self.max_x))
        self._progress_x.copy_(torch.where(mask, spawn[:, 0], self._progress_x))
        self._progress_step.masked_fill_(mask, 0)
        self._parked.masked_fill_(mask, False)
        self.ep_return.masked_fill_(mask, 0.0)
        for v in self.episode_sums.values():
            v.masked_fill_(mask, 0.0)

    # evaluation statistics
    def reset_eval_stats(self) -> None:
        for d in (self._stats_first, self._stats_sum):
            for v in d.values():
                v.zero_()
        self._stats_count.zero_()

    def episode_stats(self, reduce: str = "first") -> dict:
        """Per-env statistics of completed episodes since reset_eval_stats(): reduce="first" -> the first completed
        episode, "mean" -> mean over completed episodes. Keys STAT_KEYS (N,) + "episodes" (N,) completed counts.
        Envs with no completed episode hold 0 (check "episodes")."""
        cnt = self._stats_count
        if reduce == "first":
            out = {k: v.clone() for k, v in self._stats_first.items()}
        elif reduce == "mean":
            out = {k: v / cnt.clamp(min=1) for k, v in self._stats_sum.items()}
        else:
            raise ValueError("reduce must be 'first' or 'mean'")
        out["episodes"] = cnt.clone()
        return out
