"""TaskTerms: the parkour task of ParkourEnv, read from the post-physics state ``st`` (ParkourEnv._state): the
waypoints (reached, current and next heading), the paper's reward terms (envs.rewards) and the terminations.

A mixin, not a separate object: these run inside the captured "post" and "obs" graphs and read the env's persistent
buffers (goal_idx, env_goals, actions, the sim's state), so they stay methods of the env.
"""
from __future__ import annotations

import torch

from envs import rewards as R
from envs import terrain as T


class TaskTerms:
    def _goal_geometry(self):
        """(current, next) waypoint xy of every env (N, 2); after the last one both stay on the last."""
        G = self.num_goals
        cur = self.env_goals[self._arange, self.goal_idx.clamp(max=G - 1)]
        nxt = self.env_goals[self._arange, (self.goal_idx + 1).clamp(max=G - 1)]
        return cur, nxt

    def _goal_yaws(self, st):
        """Current goal, heading to it (target yaw) and heading to the next one (EP's next_target_yaw)."""
        cur, nxt = self._goal_geometry()
        rel, rel_n = cur - st["pos"][:, :2], nxt - st["pos"][:, :2]
        st["goal_xy"] = cur
        st["target_yaw"] = torch.atan2(rel[:, 1], rel[:, 0])
        st["next_target_yaw"] = torch.atan2(rel_n[:, 1], rel_n[:, 0])

    def _update_goals(self, st):
        cur, _ = self._goal_geometry()
        reached = (cur - st["pos"][:, :2]).norm(dim=-1) < float(self._env.goals.reach_threshold)
        self.goal_idx.add_((reached & (self.goal_idx < self.num_goals)).long())
        self._goal_yaws(st)

    def _rewards(self, st):
        rc = self._env.rewards
        s, dt = self.sim, self.dt
        fn = {
            "goal_tracking": lambda: R.goal_tracking(st["lin_vel_w"], st["pos"][:, :2], st["goal_xy"], self.v_cmd,
                                                     bool(rc.goal_tracking_normalized)),
            "clearance": lambda: R.clearance(st["contact"], self.sampler.on_edge(s.foot_pos[..., :2]))
            * (self.terrain_levels > int(rc.clearance_above_level)).float(),
            "yaw_tracking": lambda: R.yaw_tracking(st["yaw"], st["target_yaw"]),
            "lin_vel_z": lambda: R.lin_vel_z(st["lin_vel_b"]),
            "ang_vel_xy": lambda: R.ang_vel_xy(st["ang_vel_b"]),
            "action_rate": lambda: R.action_rate(self.actions, self.last_actions),
            "hip_position": lambda: R.hip_position(s.joint_pos, self.q0, self.hip_idx),
            "joint_acceleration": lambda: R.joint_acceleration(s.joint_vel, self.last_joint_vel, dt),
            "joint_cosmetic": lambda: R.joint_cosmetic(s.joint_pos, self.q0),
            "torque_change": lambda: R.torque_change(s.torques, self.last_torques),
            "torque_penalty": lambda: R.torque_penalty(s.torques),
            "orientation": lambda: R.orientation(st["gravity_b"]),
            "collision": lambda: R.collision(s.body_contact_force, float(rc.collision_threshold)),
            "feet_stumble": lambda: R.feet_stumble(st["foot_force"], float(rc.stumble_ratio)),
        }
        raw = {k: fn[k]() for k in self.episode_sums}
        if rc.obstacle_tile_scale:  # EP: no orientation term and half the v_z term off its flat tiles
            on_obstacles = self.tile_type[self.terrain_levels, self.terrain_cols] != T.TYPE_ID["flat"]
            for k, f in rc.obstacle_tile_scale.items():
                if k in raw:
                    raw[k] = torch.where(on_obstacles, raw[k] * float(f), raw[k])
        w = R.weighted_terms(raw, self.reward_scales, dt)
        return R.total(w, bool(rc.only_positive), self.num_envs, self.device), w

    def _terminations(self, st):
        tc = self._env.termination
        h = self.sampler.heights(st["pos"][:, :2])
        term = (st["roll"].abs() > float(tc.max_roll)) | (st["pitch"].abs() > float(tc.max_pitch))
        term |= st["pos"][:, 2] < float(tc.min_base_z)
        term |= st["pos"][:, 2] - h < float(tc.min_height_above_terrain)
        term |= self._diverged
        time_out = (self._episode_length >= self.max_episode_length) | (self.goal_idx >= self.num_goals)
        return term, time_out & ~term                      # a fall on the last step is a fall, not a time-out
