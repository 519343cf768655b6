"""Observation blocks of the paper (x_t, e'_t, e_t, m_t, h_t), scaled as Extreme Parkour; small pure torch functions.

Quaternions are xyzw (Newton's convention).  Layout of the proprio frame x_t (PROPRIO_DIM = 48):
  [0:3]  base angular velocity (base frame) * 0.25
  [3:5]  roll, pitch
  [5:7]  yaw - target yaw (current waypoint), yaw - next target yaw (heading of the next segment)   (YAW_SLICE)
  [7]    commanded speed v_cmd
  [8:20] q - q_default ; [20:32] qdot * 0.05 ; [32:44] previous action ; [44:48] foot contact - 0.5
EP's zero placeholders and its terrain-class flags are dropped.
"""

from __future__ import annotations

import torch

PROPRIO_DIM = 48
YAW_SLICE = slice(5, 7)
EXPLICIT_PRIV_DIM = 3
PRIV_DIM = 1 + 3 + 4 + 1 + 12  # added mass, CoM offset, xi, friction, motor strength


def quat_rotate_inverse(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate world vectors v (N,3) into the body frame of xyzw quaternions q (N,4)."""
    qv, w = q[:, :3], q[:, 3:4]
    a = v * (2.0 * w.square() - 1.0)
    b = torch.cross(qv, v, dim=-1) * w * 2.0
    c = qv * (qv * v).sum(-1, keepdim=True) * 2.0
    return a - b + c


def euler_xyz(q: torch.Tensor):
    """Roll, pitch, yaw of xyzw quaternions (ZYX intrinsic = world xyz extrinsic)."""
    x, y, z, w = q.unbind(-1)
    roll = torch.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = torch.asin((2 * (w * y - z * x)).clamp(-1.0, 1.0))
    yaw = torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def projected_gravity(q: torch.Tensor) -> torch.Tensor:
    g = torch.zeros(q.shape[0], 3, device=q.device, dtype=q.dtype)
    g[:, 2] = -1.0
    return quat_rotate_inverse(q, g)


def proprio(ang_vel_b, roll, pitch, delta_yaw, delta_yaw_next, v_cmd, joint_pos, default_pos, joint_vel,
            last_action, contact, scales) -> torch.Tensor:
    """x_t, (N, PROPRIO_DIM)."""
    return torch.cat([
        ang_vel_b * float(scales["ang_vel"]),
        roll[:, None], pitch[:, None],
        delta_yaw[:, None], delta_yaw_next[:, None],
        v_cmd[:, None],
        joint_pos - default_pos,
        joint_vel * float(scales["dof_vel"]),
        last_action,
        contact.float() - 0.5,
    ], dim=-1)


def height_scan(base_z: torch.Tensor, heights: torch.Tensor, offset: float, clip: float) -> torch.Tensor:
    """m_t: clip(z_base - offset - h, -clip, clip), (N, P)."""
    return (base_z[:, None] - offset - heights).clamp(-clip, clip)


def explicit_privileged(lin_vel_b: torch.Tensor, scales) -> torch.Tensor:
    """e'_t: base linear velocity in the base frame * 2 (EP), (N, 3)."""
    return lin_vel_b * float(scales["lin_vel"])


def privileged(added_mass, com_offset, xi, friction, motor_strength, scales) -> torch.Tensor:
    """e_t: added mass (1), CoM offset (3), xi - 1 (4), friction (1), motor strength - 1 (12) -> (N, PRIV_DIM)."""
    return torch.cat([
        added_mass[:, None] * float(scales["added_mass"]),
        com_offset * float(scales["com"]),
        (xi - 1.0) * float(scales["xi"]),
        friction[:, None] * float(scales["friction"]),
        (motor_strength - 1.0) * float(scales["motor_strength"]),
    ], dim=-1)


def push_history(history: torch.Tensor, frame: torch.Tensor, reset: torch.Tensor, zero_yaw: bool) -> torch.Tensor:
    """h_t: a NEW (N, H, D) buffer with `frame` appended (oldest dropped); reset rows are filled with the frame (EP)."""
    f = frame.clone()
    if zero_yaw:
        f[:, YAW_SLICE] = 0.0
    rolled = torch.cat([history[:, 1:], f[:, None]], dim=1)
    return torch.where(reset[:, None, None], f[:, None].expand_as(history), rolled)
