"""QuadrupedSim: N quadrupeds with per-world leg morphology ξ in one Newton 1.8 simulation under SolverMuJoCo.

One robot per world (separate MuJoCo-Warp worlds, identical topology, per-world parameters) on a static terrain: a
shared ground plane or heightfield (world -1), or each world's own boxes (``terrain_boxes``: the box terrain of
envs/terrain.py, moved per world by ``set_terrain_boxes``) over a shared plane. The model is built once from the nominal template and each world's legs are
written into it (envs/sim_build.py); ``set_morphology`` rewrites them in place and lets the solver recompute its
derived constants (``notify_model_changed`` runs MuJoCo-Warp's set_const_fixed / set_const_0 for inertial changes).

A policy step is ``substeps`` solver steps of ``dt``; before each, a Warp kernel computes the explicit PD torque
tau = clip(motor_strength * pd_scale * (Kp (q* - q) - Kd qd), ±effort) into ``control.joint_f``. The whole policy
step (PD, solver, contact sensor, readout) is captured once in a Warp graph (CUDA graph on GPU, Warp's CPU graph on
CPU) and replayed; all tensors below are zero-copy torch views of Warp arrays, valid after ``step``/``reset``.
"""

from __future__ import annotations

import contextlib
import logging
import warnings

import numpy as np
import torch
import warp as wp
from omegaconf import DictConfig, OmegaConf

import newton
from mujoco_warp import OverflowType
from newton.sensors import SensorContact

from envs import morphology as morph
from envs import warp_runtime
from envs.sim_build import (MORPH_FLAGS, base_quat_xyzw, build_model, mujoco_per_world, per_world_shapes,
                             write_box_shapes, write_morphology)
from envs.sim_kernels import count_solver_limits, pd_torque, read_state

log = logging.getLogger(__name__)
# Newton 1.8's metadata asks for mujoco ~=3.17 and mujoco-warp ~=3.17; pyproject.toml pins mujoco 4.0.1 and mujoco-warp
# 4.0.0, which SolverMuJoCo runs with (the whole test suite does), so its version warning at every build is noise
warnings.filterwarnings("ignore", message="MuJoCo dependency version mismatch", category=newton.NewtonWarning)


def _limit_bits() -> int:
    return int(OverflowType.ITERATIONS) | int(OverflowType.LS_ITERATIONS)


def mute_solver_limit_warnings(mjw_model) -> None:
    """Stop MuJoCo-Warp printing "(linesearch) iterations limit reached" from inside its kernels (the default,
    ``sim.solver_limit_warnings`` follows ``verbose``; ``QuadrupedSim.take_solver_limit_worlds`` counts them).

    With deliberately few solver iterations (MuJoCo Playground's quadrupeds run 1 iteration / 5 line-search
    iterations) nearly every world hits the limit on every substep, and the device-side printf then dominates the
    step: on an H200 at 6144 robots (heightfield terrain), 1/5 ran at 124 k env-steps/s against 480 k at 10/10 while
    printing 2.6 M lines (docs/performance.md). MuJoCo-Warp still records the overflow bits per world; only the print
    goes. The mask is a compile-time constant of the solver kernels, so set it before the first step.
    """
    mjw_model.opt.warn_overflow = int(mjw_model.opt.warn_overflow) & ~_limit_bits()


class QuadrupedSim:
    """N separate worlds, one robot each (topology shared, per-world morphology), on a shared terrain or each on boxes
    of its own."""

    num_dof = 12
    BODY_CONTACT_NAMES = ("trunk",) + tuple(f"{leg}_{part}" for leg in morph.LEGS for part in ("thigh", "calf"))

    def __init__(self, xi, *, cfg, device: str = "cpu", heights=None, resolution: float | None = None,
                 origin_xy=(0.0, 0.0), spawn_pos=None, stand_pose=None, eta, terrain_boxes=None,
                 plane_height: float = 0.0):
        """xi (N, 4): the robots' legs, checked by the caller (ParkourEnv's config, its set_morphology).
        heights (ny, nx), resolution, origin_xy: a shared heightfield (envs.terrain.Terrain's), else a plane.
        eta: the PD correction's coefficients {a, b, c, d} of paper eq. (1) (cfg.morphology.eta).
        stand_pose: (height (N,), pitch (N,)) of morphology.standing_pose(xi), if the caller already has it.
        terrain_boxes: (centre, half extents), each (N, S, 3): every world gets S static boxes of its own instead of
        the shared ``heights`` (which must then be None), over a ground plane at ``plane_height``."""
        self.cfg = cfg if isinstance(cfg, DictConfig) else OmegaConf.create(dict(cfg))
        c = self.cfg
        xi = np.asarray(xi, dtype=np.float64)
        self.num_envs = n = len(xi)
        self.dt, self.substeps = float(c.dt), int(c.substeps)
        self.policy_dt = self.dt * self.substeps
        self.kp, self.kd = float(c.kp), float(c.kd)
        self.eta = dict(eta)
        warp_runtime.ensure_configured()  # the kernel cache and Warp's output, before Warp initializes
        self.wp_device = wp.get_device(device)
        self.device = torch.device(wp.device_to_torch(self.wp_device))
        tpl = morph.template()

        with wp.ScopedDevice(self.wp_device):
            if terrain_boxes is not None and heights is not None:
                raise ValueError("terrain_boxes replace the shared heightfield: pass heights=None")
            n_boxes = 0 if terrain_boxes is None else int(np.shape(terrain_boxes[0])[1])
            self.model, self.layout = build_model(c, n, self.wp_device, heights, resolution, origin_xy,
                                                  terrain_boxes=n_boxes, plane_height=plane_height)
            lay = self.layout
            # (N, S) global shape index of every world's terrain boxes (S = 0 without them)
            self._terrain_shapes = torch.as_tensor(per_world_shapes(lay, n, lay.terrain_boxes),
                                                   dtype=torch.long, device=self.device).view(n, n_boxes)
            write_morphology(self.model, lay, xi, np.arange(n))
            if n_boxes:
                self._write_terrain_boxes(torch.arange(n), *terrain_boxes)
            self._trunk_mass = float(self.model.body_mass.numpy()[lay.trunk])
            if not bool(c.native_ccd):  # box-box contacts by MuJoCo's closed-form primitive
                self.model.mujoco.flag_nativeccd.assign(np.zeros(1, dtype=bool))
            self.solver = newton.solvers.SolverMuJoCo(
                self.model, solver=str(c.solver), integrator=str(c.integrator), cone=str(c.cone),
                iterations=int(c.iterations), ls_iterations=int(c.ls_iterations), tolerance=float(c.tolerance),
                ccd_iterations=int(c.ccd_iterations), nconmax=int(c.nconmax), njmax=int(c.njmax),
                use_mujoco_contacts=True)
            if not bool(c.solver_limit_warnings):
                mute_solver_limit_warnings(self.solver.mjw_model)
            self.state_0, self.state_1 = self.model.state(), self.model.state()
            self.control = self.model.control()
            # Contacts buffer (storage only) into which SolverMuJoCo exports its native contacts + forces.
            # It never runs collision itself, so its triangle-pair buffers stay minimal (the automatic size is
            # ~474 MiB at 4096 worlds on the H100).
            self.contacts = newton.CollisionPipeline(
                self.model, rigid_contact_max=self.solver.get_max_contact_count(), max_triangle_pairs=1).contacts()
            self.sensor = SensorContact(self.model, sensing_shapes=self._per_world_shapes(lay.foot_collider),
                                        request_contact_attributes=False)
            # trunk / thigh / calf boxes (feet excluded): EP's collision penalty; optional, one more small kernel
            self.body_sensor = SensorContact(self.model, sensing_shapes=self._per_world_shapes(lay.body_colliders),
                                             request_contact_attributes=False) if bool(c.body_contact_sensor) else None
            self.observables = self.solver.observables(kinds=self.sensor.solver_observable_kinds,
                                                       contacts=self.contacts)
            self._alloc(n, tpl)
            self.xi = torch.as_tensor(xi, dtype=torch.float32, device=self.device)
            self._set_pd_scale(xi, torch.arange(n, device=self.device))
            height, pitch = morph.standing_pose(xi) if stand_pose is None else stand_pose
            self.stand_height = torch.as_tensor(height, dtype=torch.float32, device=self.device)
            self.stand_pitch = torch.as_tensor(pitch, dtype=torch.float32, device=self.device)
            if spawn_pos is None:
                spawn_pos = np.zeros((n, 3))
                spawn_pos[:, 2] = height + float(c.spawn_clearance)
            # the initial placement, restored after the graph capture's warm-up steps
            self._init_pos = torch.as_tensor(spawn_pos, dtype=torch.float32, device=self.device).reshape(n, 3)
            self._init_yaw = torch.zeros(n, device=self.device)
            self._init_q = self.default_joint_pos.expand(n, -1).clone()
            self._init_pitch = self.stand_pitch.clone()
            self.reset(torch.arange(n, device=self.device), self._init_pos.clone(), self._init_yaw.clone(),
                       self._init_q.clone(), self._init_pitch.clone())
            self._graph = None
            if bool(c.graph):
                self._capture()
        # A context manager entered around every step: a timing hook for the benchmarks (envs.bench.timed_physics)
        self.step_hook = contextlib.nullcontext

    def _per_world_shapes(self, local_shapes) -> list:
        return per_world_shapes(self.layout, self.num_envs, local_shapes)

    # ------------------------------------------------------------------------------------------------------------
    def _alloc(self, n, tpl):
        lay, d = self.layout, self.wp_device

        def arr(*shape, fill=0.0):
            return wp.full(shape, fill, dtype=float, device=d)

        self._q_index = wp.array(lay.q_index, dtype=int, device=d)
        self._qd_index = wp.array(lay.qd_index, dtype=int, device=d)
        self._calf = wp.array(lay.calf, dtype=int, device=d)
        self._foot_shape = wp.array(lay.foot_collider - lay.shape_start, dtype=int, device=d)
        self._effort = wp.array(np.full(12, tpl.effort), dtype=float, device=d)
        self._target, self._torque = arr(n, 12), arr(n, 12)
        self._motor_strength, self._pd_scale = arr(n, 12, fill=1.0), arr(n, 12, fill=1.0)
        self._base_pos, self._base_quat = arr(n, 3), arr(n, 4)
        self._base_lin_vel, self._base_ang_vel = arr(n, 3), arr(n, 3)
        self._joint_pos, self._joint_vel = arr(n, 12), arr(n, 12)
        self._foot_pos = arr(n, 4, 3)
        self._reset_mask = wp.zeros(n + 1, dtype=wp.bool, device=d)  # SolverMuJoCo.reset wants world_count + 1
        self._limit_hits = wp.zeros(n, dtype=int, device=d)  # substeps that used the whole solver budget, per world
        self._limit_bits = _limit_bits()
        t = wp.to_torch
        self.joint_targets = t(self._target)  # what step() copies the caller's targets into
        self.joint_targets[:] = torch.as_tensor(tpl.default_joint_pos, dtype=torch.float32, device=self.device)
        self.torques = t(self._torque)
        self.motor_strength, self.pd_scale = t(self._motor_strength), t(self._pd_scale)
        self.base_pos, self.base_quat = t(self._base_pos), t(self._base_quat)
        self.base_lin_vel, self.base_ang_vel = t(self._base_lin_vel), t(self._base_ang_vel)
        self.joint_pos, self.joint_vel = t(self._joint_pos), t(self._joint_vel)
        self.foot_pos = t(self._foot_pos)
        self.foot_contact_force = t(self.sensor.total_force).view(n, 4, 3)
        # (N, 9, 3) world frame, rows BODY_CONTACT_NAMES; None without sim.body_contact_sensor
        self.body_contact_force = (t(self.body_sensor.total_force).view(n, len(lay.body_colliders), 3)
                                   if self.body_sensor is not None else None)
        self._mask_t = t(self._reset_mask)
        self._q_index_t = torch.as_tensor(lay.q_index, device=self.device)
        self.default_joint_pos = torch.as_tensor(tpl.default_joint_pos, dtype=torch.float32, device=self.device)
        self.friction = torch.full((n,), float(self.cfg.friction), device=self.device)
        self.added_mass = torch.zeros(n, device=self.device)
        self.com_offset = torch.zeros(n, 3, device=self.device)

    def _jq(self):
        return wp.to_torch(self.state_0.joint_q).view(self.num_envs, -1)

    def _jqd(self):
        return wp.to_torch(self.state_0.joint_qd).view(self.num_envs, -1)

    # ------------------------------------------------------------------------------------------------------------
    def _read(self):
        lay = self.layout
        wp.launch(read_state, dim=self.num_envs, device=self.wp_device, inputs=[
            self.state_0.joint_q, self.state_0.joint_qd, self.state_0.body_q, self.model.shape_transform,
            self._q_index, self._qd_index, lay.coords_per_world, lay.dofs_per_world, lay.bodies_per_world,
            lay.shapes_per_world, lay.shape_start, self._calf, self._foot_shape],
            outputs=[self._base_pos, self._base_quat, self._base_lin_vel, self._base_ang_vel, self._joint_pos,
                     self._joint_vel, self._foot_pos])

    def _physics(self):
        """One policy step: substeps x (PD torque -> solver step); contact forces exported on the last substep."""
        lay = self.layout
        for s in range(self.substeps):
            wp.launch(pd_torque, dim=(self.num_envs, 12), device=self.wp_device, inputs=[
                self.state_0.joint_q, self.state_0.joint_qd, self._q_index, self._qd_index, lay.coords_per_world,
                lay.dofs_per_world, self._target, self._motor_strength, self._pd_scale, self.kp, self.kd,
                self._effort], outputs=[self.control.joint_f, self._torque])
            last = s == self.substeps - 1
            self.solver.step(self.state_0, self.state_1, self.control, self.contacts, self.dt,
                             observables=self.observables if last else None)
            # the solver clears its overflow bits before each step: count this substep's before the next
            wp.launch(count_solver_limits, dim=self.num_envs, device=self.wp_device,
                      inputs=[self.solver.mjw_data.overflow, self._limit_bits], outputs=[self._limit_hits])
            self.state_0, self.state_1 = self.state_1, self.state_0
        if self.substeps % 2:  # keep the newest state in the buffer the graph and the torch views were made from
            self.state_1.assign(self.state_0)
            self.state_0, self.state_1 = self.state_1, self.state_0
        self.sensor.update(self.state_0, self.contacts, observables=self.observables)
        if self.body_sensor is not None:
            self.body_sensor.update(self.state_0, self.contacts, observables=self.observables)
        self._read()

    def _capture(self):
        self._physics()  # warm-up: compiles kernels and allocates solver scratch outside the capture
        try:
            with wp.ScopedCapture(device=self.wp_device) as cap:
                self._physics()
            self._graph = cap.graph
        except Exception as err:  # noqa: BLE001 - fall back to eager stepping, but say so
            log.warning("Warp graph capture failed (%s: %s); stepping eagerly", type(err).__name__, err)
            self._graph = None
        # the warm-up and capture advanced the robots by up to two policy steps: restore the initial state
        self.reset(torch.arange(self.num_envs, device=self.device), self._init_pos.clone(), self._init_yaw.clone(),
                   self._init_q.clone(), self._init_pitch.clone())
        self._limit_hits.zero_()

    def take_solver_limit_worlds(self) -> int:
        """How many worlds used the whole solver budget (``sim.iterations`` or ``sim.ls_iterations``) in at least one
        substep since the last call, which starts the count again. One host sync (at log time, not per step)."""
        hits = wp.to_torch(self._limit_hits)
        n = int((hits > 0).sum())
        hits.zero_()
        return n

    # ------------------------------------------------------------------------------------------------------------
    def step(self, joint_targets: torch.Tensor) -> None:
        """Advance one policy step (``policy_dt``) holding ``joint_targets`` (N, 12) [rad] under PD.

        No host synchronisation. On CUDA, torch work on its default stream and Warp's (blocking) stream are ordered
        by the legacy default-stream semantics, so the copy below precedes the graph launch."""
        with self.step_hook(), wp.ScopedDevice(self.wp_device):
            self.joint_targets.copy_(joint_targets)
            if self._graph is not None:
                wp.capture_launch(self._graph)
            else:
                self._physics()

    def reset(self, env_ids, base_pos, base_yaw, joint_pos, base_pitch=None) -> None:
        """Place worlds ``env_ids`` (k,) at base_pos (k, 3) world, yaw (k,), joints (k, 12); zero velocities.
        The trunk is pitched by base_pitch (k,), by default each world's standing pitch (``stand_pitch``: the tilt
        at which its front and hind feet of the default pose touch flat ground together). On device; other worlds
        are untouched."""
        ids = torch.as_tensor(env_ids, device=self.device, dtype=torch.long).reshape(-1)
        n = self.num_envs

        def full(x, *shape):  # the k rows scattered into an (N, ...) tensor; reset_where reads only those rows
            x = torch.as_tensor(x, device=self.device, dtype=torch.float32)
            return torch.zeros(n, *shape, device=self.device).index_copy_(0, ids, x.reshape(len(ids), *shape))

        mask = torch.zeros(n, dtype=torch.bool, device=self.device)
        mask[ids] = True
        self.reset_where(mask, full(base_pos, 3), full(base_yaw), full(joint_pos, 12),
                         None if base_pitch is None else full(base_pitch))

    def reset_where(self, mask, base_pos, base_yaw, joint_pos, base_pitch=None) -> None:
        """``reset`` of the worlds where ``mask`` (N,) bool is set, from full-size inputs (N, 3), (N,), (N, 12) and
        base_pitch (N,) (default ``stand_pitch``) of which only those rows are read. No host sync and no
        shape that depends on the mask, so a CUDA graph can record it (env.reset_in_graph)."""
        base_pitch = self.stand_pitch if base_pitch is None else base_pitch
        jq, jqd, m = self._jq(), self._jqd(), mask[:, None]
        jq[:, 0:3] = torch.where(m, base_pos, jq[:, 0:3])
        jq[:, 3:7] = torch.where(m, base_quat_xyzw(base_yaw, base_pitch), jq[:, 3:7])
        jq[:, self._q_index_t] = torch.where(m, joint_pos, jq[:, self._q_index_t])
        jqd.masked_fill_(m, 0.0)
        self._mask_t[: self.num_envs].copy_(mask)
        self.torques.masked_fill_(m, 0.0)
        self.foot_contact_force.masked_fill_(m[:, :, None], 0.0)
        if self.body_sensor is not None:
            self.body_contact_force.masked_fill_(m[:, :, None], 0.0)
        with wp.ScopedDevice(self.wp_device):
            # clears MuJoCo's warm start and applied forces of these worlds only (state left as written above)
            self.solver.reset(self.state_0, world_mask=self._reset_mask, flags=newton.StateFlags.NONE)
            newton.eval_fk(self.model, self.state_0.joint_q, self.state_0.joint_qd, self.state_0,
                           mask=self._reset_mask[: self.num_envs])
            self._read()

    # ------------------------------------------------------------------------------------------------------------
    def _ids(self, env_ids):
        if env_ids is None:
            return torch.arange(self.num_envs, device=self.device)
        return torch.as_tensor(env_ids, device=self.device, dtype=torch.long).reshape(-1)

    def _set_pd_scale(self, xi: np.ndarray, ids: torch.Tensor):
        scale = morph.pd_gain_scale(xi, self.eta)
        self.pd_scale[ids] = torch.as_tensor(scale, dtype=torch.float32, device=self.device)

    def set_morphology(self, xi, env_ids=None) -> None:
        """Give worlds ``env_ids`` (default all) the legs ``xi`` ((k, 4) or (4,)) in place, without rebuilding:
        body mass/CoM/inertia, knee joint origin, collision boxes and foot sphere, then notify the solver
        (MuJoCo-Warp recomputes subtree masses and inverse weights). Call reset() for those worlds afterwards:
        robots keep their base pose, so longer legs start inside the ground. ``xi`` is checked by the caller
        (ParkourEnv.set_morphology)."""
        ids = self._ids(env_ids)
        xi = np.array(np.broadcast_to(np.asarray(xi, dtype=np.float64), (len(ids), 4)))
        with wp.ScopedDevice(self.wp_device):
            write_morphology(self.model, self.layout, xi, ids.cpu().numpy())
            self.solver.notify_model_changed(MORPH_FLAGS)
            newton.eval_fk(self.model, self.state_0.joint_q, self.state_0.joint_qd, self.state_0)
            self._read()
        self.xi[ids] = torch.as_tensor(xi, dtype=torch.float32, device=self.device)
        height, pitch = morph.standing_pose(xi)
        self.stand_height[ids] = torch.as_tensor(height, dtype=torch.float32, device=self.device)
        self.stand_pitch[ids] = torch.as_tensor(pitch, dtype=torch.float32, device=self.device)
        self._set_pd_scale(xi, ids)

    def _write_terrain_boxes(self, ids, centre, half) -> None:
        """Newton's pose and size of the boxes of worlds ``ids``; the solver picks them up at construction or on
        notify_model_changed."""
        idx = self._terrain_shapes[torch.as_tensor(ids, device=self.device, dtype=torch.long)].reshape(-1)
        tf = torch.zeros(len(idx), 7, device=self.device)
        tf[:, :3] = torch.as_tensor(centre, dtype=torch.float32, device=self.device).reshape(-1, 3)
        tf[:, 6] = 1.0
        write_box_shapes(self.model, idx, tf, half)

    def set_terrain_boxes(self, env_ids, centre, half) -> None:
        """Move and resize the own terrain boxes of worlds ``env_ids`` (k,): centres and half extents (k, S, 3),
        world frame, axis-aligned; then notify the solver. Meant for reset time (a world changing tiles)."""
        if not len(self.layout.terrain_boxes):
            raise ValueError("this simulation was built without terrain boxes (QuadrupedSim(terrain_boxes=...))")
        self._write_terrain_boxes(env_ids, centre, half)
        with wp.ScopedDevice(self.wp_device):
            self.solver.notify_model_changed(newton.ModelFlags.SHAPE_PROPERTIES)

    def _per_env(self, value, n: int, width: int) -> torch.Tensor:
        """``value`` as an (n, width) float tensor: one number for all, one per env, or (n, width)."""
        v = torch.as_tensor(value, dtype=torch.float32, device=self.device)
        if v.numel() == n * width:
            return v.reshape(n, width)
        if v.numel() in (1, n):
            return v.reshape(-1, 1).expand(n, width)
        if v.numel() == width:
            return v.reshape(1, width).expand(n, width)
        raise ValueError(f"expected {n} x {width} values, got shape {tuple(v.shape)}")

    def set_dynamics(self, env_ids, friction=None, added_mass=None, com_offset=None, motor_strength=None) -> None:
        """Domain randomisation of worlds ``env_ids``: friction (k,) of every robot shape (MuJoCo takes the larger of
        the two geoms' coefficients and the terrain's is cfg.terrain_friction = 0.01, so this is the contact
        friction), base mass added (k,) [kg], base CoM offset (k, 3) [m] in the trunk frame, motor strength (k,) or
        (k, 12) multiplying the PD torque. Scalars apply to all k. Meant for reset time (notifies the solver)."""
        ids = self._ids(env_ids)
        lay, n = self.layout, len(ids)
        flags = 0
        if friction is not None:
            f = self._per_env(friction, n, 1)[:, 0]
            shapes = lay.shape_start + ids[:, None] * lay.shapes_per_world + torch.as_tensor(
                lay.robot_shapes - lay.shape_start, device=self.device)[None, :]
            wp.to_torch(self.model.shape_material_mu)[shapes] = f[:, None].expand_as(shapes)
            self.friction[ids] = f
            flags |= newton.ModelFlags.SHAPE_PROPERTIES
        if added_mass is not None or com_offset is not None:
            if added_mass is not None:
                self.added_mass[ids] = self._per_env(added_mass, n, 1)[:, 0]
            if com_offset is not None:
                self.com_offset[ids] = self._per_env(com_offset, n, 3)
            body = ids * lay.bodies_per_world + lay.trunk
            mass = self._trunk_mass + self.added_mass[ids]
            wp.to_torch(self.model.body_mass)[body] = mass
            wp.to_torch(self.model.body_inv_mass)[body] = 1.0 / mass
            wp.to_torch(self.model.body_com)[body] = self.com_offset[ids]
            flags |= newton.ModelFlags.BODY_INERTIAL_PROPERTIES
        if motor_strength is not None:
            self.motor_strength[ids] = self._per_env(motor_strength, n, 12)
        if flags:
            with wp.ScopedDevice(self.wp_device):
                self.solver.notify_model_changed(flags)

    def push(self, env_ids, delta_vel_xy) -> None:
        """Add ``delta_vel_xy`` (k, 2) [m/s] to the base's horizontal velocity of worlds ``env_ids`` (EP's pushes);
        on device, takes effect in the next step."""
        ids = self._ids(env_ids)
        d = self._per_env(delta_vel_xy, len(ids), 2)
        self._jqd()[ids, 0:2] += d
        self.base_lin_vel[ids, 0:2] += d

    # ------------------------------------------------------------------------------------------------------------
    @property
    def graph_captured(self) -> bool:
        return self._graph is not None

    def mujoco_arrays(self) -> dict:
        """The solver's own per-world MuJoCo-Warp model arrays (numpy), by world and Newton world-local body/shape
        index (rows of shapes MuJoCo does not simulate are NaN): what the physics really uses (tests, checks)."""
        return mujoco_per_world(self.solver, self.layout, self.num_envs)
