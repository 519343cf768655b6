"""The parkour task of ParkourEnv as plain functions of what they read: the step's state (``StepState``, read once
per phase by ``read_state``), the waypoints (reached, current and next heading) and the terminations. The reward
terms are in envs.rewards, the episode bookkeeping and the curriculum in envs.episodes.

They run inside ParkourEnv's captured "post" and "obs" graphs: they read the env's persistent buffers (goal_idx,
env_goals, the sim's state) and write only the ones they name.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from envs import observations as O


@dataclass(frozen=True)
class StepState:
    """What the task reads of the robots after a physics step (world frame unless named _b: base frame), (N, ...)."""

    pos: torch.Tensor              # (N, 3) base position
    quat: torch.Tensor             # (N, 4) base orientation, xyzw
    roll: torch.Tensor             # (N,)
    pitch: torch.Tensor            # (N,)
    yaw: torch.Tensor              # (N,)
    lin_vel_w: torch.Tensor        # (N, 3)
    lin_vel_b: torch.Tensor        # (N, 3)
    ang_vel_b: torch.Tensor        # (N, 3)
    gravity_b: torch.Tensor        # (N, 3) projected gravity
    foot_force: torch.Tensor       # (N, 4, 3) foot contact forces
    contact: torch.Tensor          # (N, 4) bool: |foot force| > env.observations.contact_threshold
    goal_xy: torch.Tensor          # (N, 2) the current waypoint
    target_yaw: torch.Tensor       # (N,) heading to the current waypoint
    next_target_yaw: torch.Tensor  # (N,) heading from the base to the next one (EP's next_target_yaw)


def goal_geometry(env) -> tuple[torch.Tensor, torch.Tensor]:
    """(current, next) waypoint xy of every env (N, 2); after the last one both stay on the last."""
    G = env.num_goals
    cur = env.env_goals[env._arange, env.goal_idx.clamp(max=G - 1)]
    nxt = env.env_goals[env._arange, (env.goal_idx + 1).clamp(max=G - 1)]
    return cur, nxt


def read_state(env) -> StepState:
    """The robots' state now (copies of the sim's readouts) and the headings to their waypoints."""
    s = env.sim
    quat = s.base_quat.clone()
    roll, pitch, yaw = O.euler_xyz(quat)
    lin_w = s.base_lin_vel.clone()
    fc = s.foot_contact_force.clone()
    pos = s.base_pos.clone()
    cur, nxt = goal_geometry(env)
    rel, rel_n = cur - pos[:, :2], nxt - pos[:, :2]
    return StepState(pos=pos, quat=quat, roll=roll, pitch=pitch, yaw=yaw, lin_vel_w=lin_w,
                     lin_vel_b=O.quat_rotate_inverse(quat, lin_w),
                     ang_vel_b=O.quat_rotate_inverse(quat, s.base_ang_vel),
                     gravity_b=O.projected_gravity(quat), foot_force=fc,
                     contact=fc.norm(dim=-1) > float(env.env_cfg.observations.contact_threshold),
                     goal_xy=cur, target_yaw=torch.atan2(rel[:, 1], rel[:, 0]),
                     next_target_yaw=torch.atan2(rel_n[:, 1], rel_n[:, 0]))


def advance_goals(env) -> None:
    """A robot whose base is within env.goals.reach_threshold of its current waypoint moves on to the next."""
    cur, _ = goal_geometry(env)
    reached = (cur - env.sim.base_pos[:, :2]).norm(dim=-1) < float(env.env_cfg.goals.reach_threshold)
    env.goal_idx.add_((reached & (env.goal_idx < env.num_goals)).long())


def terminations(env, st: StepState) -> tuple[torch.Tensor, torch.Tensor]:
    """(terminated, time_out) (N,) bool: a fall (env.termination: tilt, below the pit floor or the terrain, a
    diverged world), and an episode at its length or past its last waypoint that did not fall."""
    tc = env.env_cfg.termination
    h = env.sampler.heights(st.pos[:, :2])
    term = (st.roll.abs() > float(tc.max_roll)) | (st.pitch.abs() > float(tc.max_pitch))
    term |= st.pos[:, 2] < float(tc.min_base_z)
    term |= st.pos[:, 2] - h < float(tc.min_height_above_terrain)
    term |= env._diverged
    time_out = (env.episode_length_buf >= env.max_episode_length) | (env.goal_idx >= env.num_goals)
    return term, time_out & ~term                      # a fall on the last step is a fall, not a time-out
