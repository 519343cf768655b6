"""Warp kernels of the quadruped simulation: explicit PD torques, the per-step readout of robot state and the count
of worlds whose solver ran out of iterations.

All run inside the captured graph of ``QuadrupedSim.step`` (no host work), one thread per (world, joint) or world.
"""

from __future__ import annotations

import warp as wp


@wp.kernel
def pd_torque(
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    q_index: wp.array[int],  # (12,) local joint_q index of each actuated joint
    qd_index: wp.array[int],  # (12,) local joint_qd index
    coords_per_world: int,
    dofs_per_world: int,
    target: wp.array2d[float],  # (N, 12) joint targets [rad]
    motor_strength: wp.array2d[float],  # (N, 12)
    pd_scale: wp.array2d[float],  # (N, 12) eta(xi) on Kp and Kd
    kp: float,
    kd: float,
    effort: wp.array[float],  # (12,) torque limit [Nm]
    joint_f: wp.array[float],  # out: generalized forces, joint_qd layout
    torque: wp.array2d[float],  # out: (N, 12) applied (clipped) torque
):
    w, j = wp.tid()
    q = joint_q[w * coords_per_world + q_index[j]]
    qd = joint_qd[w * dofs_per_world + qd_index[j]]
    tau = motor_strength[w, j] * pd_scale[w, j] * (kp * (target[w, j] - q) - kd * qd)
    tau = wp.clamp(tau, -effort[j], effort[j])
    joint_f[w * dofs_per_world + qd_index[j]] = tau
    torque[w, j] = tau


@wp.kernel
def read_state(
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    body_q: wp.array[wp.transform],
    shape_transform: wp.array[wp.transform],
    q_index: wp.array[int],
    qd_index: wp.array[int],
    coords_per_world: int,
    dofs_per_world: int,
    bodies_per_world: int,
    shapes_per_world: int,
    shape_start: int,
    calf: wp.array[int],  # (4,) local calf body per leg
    foot_shape: wp.array[int],  # (4,) local foot sphere shape per leg (relative to world 0's first shape)
    base_pos: wp.array2d[float],
    base_quat: wp.array2d[float],
    base_lin_vel: wp.array2d[float],
    base_ang_vel: wp.array2d[float],
    joint_pos: wp.array2d[float],
    joint_vel: wp.array2d[float],
    foot_pos: wp.array3d[float],
):
    """Contiguous (N, ...) copies of what the env reads; base pose from the free joint (world frame, quat xyzw),
    base velocities = free-joint qd (Newton's convention: linear = CoM velocity in world frame, angular world)."""
    w = wp.tid()
    q0 = w * coords_per_world
    d0 = w * dofs_per_world
    for k in range(3):
        base_pos[w, k] = joint_q[q0 + k]
        base_lin_vel[w, k] = joint_qd[d0 + k]
        base_ang_vel[w, k] = joint_qd[d0 + 3 + k]
    for k in range(4):
        base_quat[w, k] = joint_q[q0 + 3 + k]
    for j in range(12):
        joint_pos[w, j] = joint_q[q0 + q_index[j]]
        joint_vel[w, j] = joint_qd[d0 + qd_index[j]]
    for leg in range(4):
        X = body_q[w * bodies_per_world + calf[leg]]
        local = wp.transform_get_translation(shape_transform[shape_start + w * shapes_per_world + foot_shape[leg]])
        p = wp.transform_point(X, local)
        for k in range(3):
            foot_pos[w, leg, k] = p[k]


@wp.kernel
def count_solver_limits(
    overflow: wp.array[int],  # MuJoCo-Warp's per-world overflow bits of the substep just run
    bits: int,  # OverflowType.ITERATIONS | LS_ITERATIONS
    hits: wp.array[int],  # in/out: substeps per world that used the whole solver budget
):
    w = wp.tid()
    if (overflow[w] & bits) != 0:
        hits[w] = hits[w] + 1
