"""Reward terms of the paper's Appendix table (= Extreme Parkour's), each a small pure torch function returning (N,).

Every function returns the raw term; the sign lives in the weight (conf/env/default.yaml rewards.scales), so penalties
return non-negative values and carry negative weights, as EP does.  `weighted_terms` multiplies by weight * dt (EP).
"""

from __future__ import annotations

import torch


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    return torch.remainder(a + torch.pi, 2 * torch.pi) - torch.pi


def goal_tracking(lin_vel_w: torch.Tensor, base_xy: torch.Tensor, goal_xy: torch.Tensor, v_cmd: torch.Tensor,
                  normalized: bool = False):
    """min(<v_xy, d_hat_w>, v_cmd), d_hat_w = (p - x)/|p - x| towards the current waypoint p (paper's formula);
    ``normalized``: divided by v_cmd (EP's tracking_goal_vel), so progress is worth the same at every command speed
    (1 at v_cmd) instead of 0.3-0.8."""
    d = goal_xy - base_xy
    d_hat = d / d.norm(dim=-1, keepdim=True).clamp(min=1e-5)
    r = torch.minimum((lin_vel_w[:, :2] * d_hat).sum(-1), v_cmd)
    return r / v_cmd.clamp(min=1e-3) if normalized else r


def clearance(foot_contact: torch.Tensor, foot_on_edge: torch.Tensor):
    """Number of feet in contact within 5 cm of an edge: sum_i c_i M[p_i] (weight -1)."""
    return (foot_contact & foot_on_edge).float().sum(-1)


def yaw_tracking(yaw: torch.Tensor, target_yaw: torch.Tensor):
    """exp(-|psi_target - psi|) on the wrapped heading error (EP's tracking_yaw)."""
    return torch.exp(-wrap_angle(target_yaw - yaw).abs())


def lin_vel_z(lin_vel_b: torch.Tensor):
    """v_z^2 in the base frame."""
    return lin_vel_b[:, 2].square()


def ang_vel_xy(ang_vel_b: torch.Tensor):
    """omega_x^2 + omega_y^2 in the base frame."""
    return ang_vel_b[:, :2].square().sum(-1)


def action_rate(action: torch.Tensor, last_action: torch.Tensor):
    """||a_t - a_{t-1}||_2 (a norm, not squared, as the paper and EP)."""
    return (action - last_action).norm(dim=-1)


def hip_position(joint_pos: torch.Tensor, default_pos: torch.Tensor, hip_idx: torch.Tensor):
    """sum over hips of (q_hip - q_hip_default)^2."""
    return (joint_pos[:, hip_idx] - default_pos[..., hip_idx]).square().sum(-1)


def joint_acceleration(joint_vel: torch.Tensor, last_joint_vel: torch.Tensor, dt: float):
    """sum (dq/dt)^2 with the finite difference over one policy step."""
    return ((joint_vel - last_joint_vel) / dt).square().sum(-1)


def joint_cosmetic(joint_pos: torch.Tensor, default_pos: torch.Tensor):
    """sum (q - q_default)^2 (EP's dof_error)."""
    return (joint_pos - default_pos).square().sum(-1)


def torque_change(torques: torch.Tensor, last_torques: torch.Tensor):
    """sum (tau_t - tau_{t-1})^2."""
    return (torques - last_torques).square().sum(-1)


def torque_penalty(torques: torch.Tensor):
    """sum tau^2."""
    return torques.square().sum(-1)


def orientation(projected_gravity: torch.Tensor):
    """g_x^2 + g_y^2 of gravity in the base frame (0 when upright)."""
    return projected_gravity[:, :2].square().sum(-1)


def collision(body_contact_force: torch.Tensor, threshold: float):
    """EP: number of penalised bodies (trunk, thighs, calves) with contact force > threshold. (N, B, 3) -> (N,)."""
    return (body_contact_force.norm(dim=-1) > threshold).float().sum(-1)


def feet_stumble(foot_contact_force: torch.Tensor, ratio: float):
    """EP: 1 if any foot is pushed sideways, |F_xy| > ratio |F_z| (hitting a vertical face)."""
    fxy = foot_contact_force[..., :2].norm(dim=-1)
    return (fxy > ratio * foot_contact_force[..., 2].abs()).any(-1).float()


TERMS = ("goal_tracking", "clearance", "yaw_tracking", "lin_vel_z", "ang_vel_xy", "action_rate", "hip_position",
         "joint_acceleration", "joint_cosmetic", "torque_change", "torque_penalty", "orientation", "collision",
         "feet_stumble")


def weighted_terms(raw: dict, scales, dt: float) -> dict:
    """{name: weight * dt * raw} for every term with a non-zero weight."""
    return {k: float(scales[k]) * dt * raw[k] for k in raw if float(scales[k]) != 0.0}


def total(weighted: dict, only_positive: bool, num_envs: int, device) -> torch.Tensor:
    """Sum of the weighted terms, clipped at 0 if only_positive (EP)."""
    r = torch.zeros(num_envs, device=device)
    for v in weighted.values():
        r = r + v
    return r.clamp(min=0.0) if only_positive else r
