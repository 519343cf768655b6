"""Reward terms of the paper's Appendix table (= Extreme Parkour's), each a plain function ``f(env, st) -> (N,)`` of
what it reads: the step's state ``st`` (envs.task_terms.StepState) and the env's buffers and settings.

Every function returns the raw term; the sign lives in the weight (conf/env/rewards/ ``scales.<name>``), so penalties
return non-negative values and carry negative weights, as EP does.  ``weighted_terms`` multiplies by weight * dt (EP).
A term is registered under its function's name by ``@term``; a new one is that function and its weight in the
config's ``scales`` (docs/extending.md). Only the terms of non-zero weight are computed.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from envs import terrain as T

# name -> f(env, st): every reward term, in the order they are summed (and logged as rew_<name>)
TERMS: dict[str, Callable] = {}


def term(fn: Callable) -> Callable:
    """Register ``fn`` as the reward term of its name (its weight: env.rewards.scales.<name>)."""
    if fn.__name__ in TERMS:
        raise ValueError(f"reward term {fn.__name__!r} is already registered")
    TERMS[fn.__name__] = fn
    return fn


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    return torch.remainder(a + torch.pi, 2 * torch.pi) - torch.pi


@term
def goal_tracking(env, st):
    """min(<v_xy, d_hat_w>, v_cmd), d_hat_w = (p - x)/|p - x| towards the current waypoint p (paper's formula);
    ``rewards.goal_tracking_normalized``: divided by v_cmd (EP's tracking_goal_vel), so progress is worth the same
    at every command speed (1 at v_cmd) instead of 0.3-0.8."""
    d = st.goal_xy - st.pos[:, :2]
    d_hat = d / d.norm(dim=-1, keepdim=True).clamp(min=1e-5)
    r = torch.minimum((st.lin_vel_w[:, :2] * d_hat).sum(-1), env.v_cmd)
    return r / env.v_cmd.clamp(min=1e-3) if bool(env.reward_cfg.goal_tracking_normalized) else r


@term
def clearance(env, st):
    """Number of feet in contact within 5 cm of an edge: sum_i c_i M[p_i] (weight -1), on terrain levels above
    ``rewards.clearance_above_level`` (EP)."""
    on_edge = env.sampler.on_edge(env.sim.foot_pos[..., :2])
    return (st.contact & on_edge).float().sum(-1) * \
        (env.terrain_levels > int(env.reward_cfg.clearance_above_level)).float()


@term
def yaw_tracking(env, st):
    """exp(-|psi_target - psi|) on the wrapped heading error (EP's tracking_yaw)."""
    return torch.exp(-wrap_angle(st.target_yaw - st.yaw).abs())


@term
def lin_vel_z(env, st):
    """v_z^2 in the base frame."""
    return st.lin_vel_b[:, 2].square()


@term
def ang_vel_xy(env, st):
    """omega_x^2 + omega_y^2 in the base frame."""
    return st.ang_vel_b[:, :2].square().sum(-1)


@term
def action_rate(env, st):
    """||a_t - a_{t-1}||_2 (a norm, not squared, as the paper and EP)."""
    return (env.actions - env.last_actions).norm(dim=-1)


@term
def hip_position(env, st):
    """sum over hips of (q_hip - q_hip_default)^2."""
    return (env.sim.joint_pos[:, env.hip_idx] - env.q0[..., env.hip_idx]).square().sum(-1)


@term
def joint_acceleration(env, st):
    """sum (dq/dt)^2 with the finite difference over one policy step."""
    return ((env.sim.joint_vel - env.last_joint_vel) / env.dt).square().sum(-1)


@term
def joint_cosmetic(env, st):
    """sum (q - q_default)^2 (EP's dof_error)."""
    return (env.sim.joint_pos - env.q0).square().sum(-1)


@term
def torque_change(env, st):
    """sum (tau_t - tau_{t-1})^2."""
    return (env.sim.torques - env.last_torques).square().sum(-1)


@term
def torque_penalty(env, st):
    """sum tau^2."""
    return env.sim.torques.square().sum(-1)


@term
def orientation(env, st):
    """g_x^2 + g_y^2 of gravity in the base frame (0 when upright)."""
    return st.gravity_b[:, :2].square().sum(-1)


@term
def collision(env, st):
    """EP: number of penalised bodies (trunk, thighs, calves) with contact force > ``rewards.collision_threshold``.
    (N, B, 3) -> (N,); needs the sim's body contact sensor (sim.body_contact_sensor)."""
    return (env.sim.body_contact_force.norm(dim=-1) > float(env.reward_cfg.collision_threshold)).float().sum(-1)


@term
def feet_stumble(env, st):
    """EP: 1 if any foot is pushed sideways, |F_xy| > ``rewards.stumble_ratio`` |F_z| (hitting a vertical face)."""
    f = st.foot_force
    fxy = f[..., :2].norm(dim=-1)
    return (fxy > float(env.reward_cfg.stumble_ratio) * f[..., 2].abs()).any(-1).float()


def weighted_terms(raw: dict, scales, dt: float) -> dict:
    """{name: weight * dt * raw} for every term with a non-zero weight."""
    return {k: float(scales[k]) * dt * raw[k] for k in raw if float(scales[k]) != 0.0}


def total(weighted: dict, only_positive: bool, num_envs: int, device) -> torch.Tensor:
    """Sum of the weighted terms, clipped at 0 if only_positive (EP)."""
    r = torch.zeros(num_envs, device=device)
    for v in weighted.values():
        r = r + v
    return r.clamp(min=0.0) if only_positive else r


def compute(env, st) -> tuple[torch.Tensor, dict]:
    """The step's reward (N,) and its weighted terms {name: (N,)}: env.reward_terms (those of non-zero weight), with
    ``rewards.obstacle_tile_scale`` applied off the flat tiles (EP: no orientation term and half the v_z term there)."""
    rc = env.reward_cfg
    raw = {k: TERMS[k](env, st) for k in env.reward_terms}
    if rc.obstacle_tile_scale:
        on_obstacles = env.tile_type[env.terrain_levels, env.terrain_cols] != T.TYPE_ID["flat"]
        for k, f in rc.obstacle_tile_scale.items():
            if k in raw:
                raw[k] = torch.where(on_obstacles, raw[k] * float(f), raw[k])
    w = weighted_terms(raw, env.reward_scales, env.dt)
    return total(w, bool(rc.only_positive), env.num_envs, env.device), w
