"""ParkourEnv: the rsl-rl VecEnv of N quadrupeds (each its own legs ξ) on the shared parkour heightfield.

Policy step (50 Hz): a -> clip(+-clip_actions) -> joint targets q_default + action_scale a -> QuadrupedSim.step
(4 x 5 ms PD substeps) -> waypoints -> rewards -> terminations -> episode bookkeeping, curriculum and resets of the
done worlds -> pushes -> observations.  Everything stays on the device; the only host sync per step is the
`nonzero()` that lists the done worlds for the reset.

Observation groups (fresh tensors every call, rsl-rl keeps references):
  policy = [x_t (48), m_t (132), h_t (10 x 48)]             -> 660
  critic = policy + [e'_t base lin vel (3), e_t (21)]        -> 684   (e_t holds ξ - 1 at columns PRIV_XI of e_t)
Morphology (cfg.morphology.xi / cfg.dr.mode): a fixed ξ for all worlds if morphology.xi is set; else spatial
(each world ξ ~ U(bounds)), none (nominal), temporal (all worlds the first of the 81-grid; switch with set_morphology).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from omegaconf import OmegaConf
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from envs import morphology as morph
from envs import observations as O
from envs import rewards as R
from envs import terrain as T
from envs.sim import QuadrupedSim

HIP_IDX = (0, 3, 6, 9)
STAT_KEYS = ("return", "goals_reached", "goal_fraction", "fell", "length", "max_gap_cleared",
             "max_platform_cleared", "obstacles_cleared", "level")


def temporal_xi(dr_cfg) -> np.ndarray:
    """The Temporal-DR morphologies: a (thigh x shank) grid, front = hind, row-major: (n_t * n_s, 4)."""
    t = np.linspace(*[float(v) for v in dr_cfg.grid.thigh[:2]], int(dr_cfg.grid.thigh[2]))
    s = np.linspace(*[float(v) for v in dr_cfg.grid.shank[:2]], int(dr_cfg.grid.shank[2]))
    tt, ss = np.meshgrid(t, s, indexing="ij")
    return np.stack([tt.ravel(), ss.ravel(), tt.ravel(), ss.ravel()], axis=-1)


def initial_xi(cfg, n: int, rng: np.random.Generator) -> np.ndarray:
    bounds = morph.validate_bounds(cfg.morphology.bounds)
    if cfg.morphology.get("xi") is not None:
        return np.repeat(morph.validate_xi(list(cfg.morphology.xi), bounds)[None], n, axis=0)
    mode = str(cfg.dr.mode)
    if mode == "spatial":
        return rng.uniform(bounds[0], bounds[1], size=(n, 4))
    if mode == "none":
        return np.ones((n, 4))
    if mode == "temporal":
        return np.repeat(temporal_xi(cfg.dr)[:1], n, axis=0)
    raise ValueError(f"dr.mode must be spatial|none|temporal, got {mode!r}")


def assign_tiles(n: int, rows: int, cols: int, cur_cfg, gen, device):
    """(levels, cols) per env. Curriculum: EP's fixed type column per env, initial level ~ U{0..max_init_level}.
    Without (evaluation): spread over every level first (the whole ladder), then over the columns."""
    ids = torch.arange(n, device=device)
    if bool(cur_cfg.enabled):
        top = min(int(cur_cfg.max_init_level), rows - 1)
        return torch.randint(0, top + 1, (n,), device=device, generator=gen), ids % cols
    return ids % rows, (ids // rows) % cols


def _standing_height(xi: np.ndarray) -> np.ndarray:
    """Analytic trunk height per ξ (unique rows only: fixed-ξ runs compute it once)."""
    uniq, inv = np.unique(np.round(xi, 6), axis=0, return_inverse=True)
    h = np.array([morph.nominal_standing_height(x)[0] for x in uniq])
    return h[inv.reshape(-1)]


class _Plain(dict):
    """A config group as plain nested dicts with attribute access: DictConfig lookups cost microseconds each, and
    the step reads a few dozen settings."""

    def __init__(self, d):
        super().__init__(d)
        self.__dict__ = self  # keys are attributes: a plain instance-dict lookup

    @classmethod
    def of(cls, node):
        c = OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else node
        return cls({k: cls.of(v) if isinstance(v, dict) else v for k, v in c.items()})


class ParkourEnv(VecEnv):
    def __init__(self, cfg, device: str = "cpu"):
        self.cfg = cfg
        self._env, self._task, self._dr = _Plain.of(cfg.env), _Plain.of(cfg.task), _Plain.of(cfg.dr)
        ec, tk = self._env, self._task
        self.device = torch.device(device)
        self.num_envs = n = int(ec.num_envs)
        self.num_actions = 12
        seed = int(cfg.get("seed", 0))
        self._rng = np.random.default_rng(seed)
        self._gen = torch.Generator(device=self.device)
        self._gen.manual_seed(seed)

        # terrain and the per-env tile assignment
        self.terrain = T.generate(ec.terrain, tk.terrain)
        ter = self.terrain
        self.sampler = T.HeightSampler(ter, self.device)
        self.scan_points = T.scan_grid(ec.scan, self.device)
        f32 = dict(dtype=torch.float32, device=self.device)
        self.tile_goals = torch.as_tensor(ter.goals, **f32)                   # (R, C, G, 2)
        self.tile_spawn = torch.as_tensor(ter.spawn_xy, **f32)                # (R, C, 2)
        self.tile_value = torch.as_tensor(ter.obstacle_value, **f32)          # (R, C, K)
        self.tile_obs_end = torch.as_tensor(ter.obstacle_x[..., 1], **f32)    # (R, C, K) far edge x
        self.tile_type = torch.as_tensor(ter.tile_type, device=self.device)
        self.num_goals = ter.num_goals
        self.curriculum = bool(ec.curriculum.enabled)
        ids = torch.arange(n, device=self.device)
        self.terrain_levels, self.terrain_cols = assign_tiles(n, ter.num_rows, ter.num_cols, ec.curriculum,
                                                              self._gen, self.device)

        # morphology and the simulation
        xi = initial_xi(cfg, n, self._rng)
        self._stand_h = torch.as_tensor(_standing_height(xi), **f32)
        spawn = self._spawn_pos(ids)
        self.sim = QuadrupedSim(xi, cfg=cfg.sim, device=str(device), heights=ter.heights,
                                resolution=ter.resolution, origin_xy=ter.origin_xy,
                                spawn_pos=spawn.cpu().numpy(), eta=OmegaConf.to_container(cfg.morphology.eta))
        self.dt = self.step_dt = self.sim.policy_dt
        self.max_episode_length = int(math.ceil(float(ec.episode_length_s) / self.dt))
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=self.device)
        self.q0 = self.sim.default_joint_pos.clone()
        self.hip_idx = torch.tensor(HIP_IDX, device=self.device)
        self.action_scale = float(ec.action_scale)
        self.clip_actions = float(ec.clip_actions)

        # reward configuration
        rc = ec.rewards
        self.reward_scales = {k: float(rc.scales[k]) for k in R.TERMS}
        if self.reward_scales["collision"] != 0.0 and not hasattr(self.sim, "body_contact_force"):
            raise ValueError("rewards.scales.collision != 0 needs body contact forces, which QuadrupedSim does not "
                             "expose (only foot_contact_force)")
        self.episode_sums = {k: torch.zeros(n, device=self.device) for k in R.TERMS if self.reward_scales[k] != 0}

        # domain randomisation (EP: drawn once per world at build)
        self._apply_dynamics_dr(ids)
        dr = self._dr
        self.push_interval = int(round(float(dr.push.interval_s) / self.dt)) if bool(dr.push.enabled) else 0
        self.common_step_counter = 0

        # buffers
        z = lambda *s: torch.zeros(*s, device=self.device)  # noqa: E731
        self.actions, self.last_actions = z(n, 12), z(n, 12)
        self.last_joint_vel, self.last_torques = z(n, 12), z(n, 12)
        self.v_cmd = z(n)
        self.goal_idx = torch.zeros(n, dtype=torch.long, device=self.device)
        self.env_goals = z(n, self.num_goals, 2)
        self.env_spawn = z(n, 2)
        self.max_x = z(n)
        self.ep_return = z(n)
        H = int(ec.observations.history_len)
        self.history = z(n, H, O.PROPRIO_DIM)
        self.reset_eval_stats()
        self.extras = {}
        self._reset_idx(ids, new_levels=False)
        self._obs = self._compute_obs(torch.ones(n, dtype=torch.bool, device=self.device))

    # ----------------------------------------------------------------------------------------------------------------
    # properties used by training / evaluation
    @property
    def xi(self) -> torch.Tensor:
        return self.sim.xi

    @property
    def unwrapped(self):
        return self

    @property
    def num_obs(self) -> dict:
        return {k: v.shape[1] for k, v in self._obs.items()}

    def _spawn_pos(self, ids):
        xy = self.tile_spawn[self.terrain_levels[ids], self.terrain_cols[ids]]
        z = self.sampler.heights(xy) + self._stand_h[ids] + float(self._env.spawn.height_margin)
        return torch.cat([xy, z[:, None]], dim=-1)

    def _uniform(self, lo_hi, *shape):
        lo, hi = float(lo_hi[0]), float(lo_hi[1])
        return lo + (hi - lo) * torch.rand(*shape, device=self.device, generator=self._gen)

    def _apply_dynamics_dr(self, ids):
        p, k = self._dr.physical, len(ids)
        self.sim.set_dynamics(ids, friction=self._uniform(p.friction, k), added_mass=self._uniform(p.added_mass, k),
                              com_offset=self._uniform(p.com_offset, k, 3),
                              motor_strength=self._uniform(p.motor_strength, k, 12))

    # ----------------------------------------------------------------------------------------------------------------
    def set_morphology(self, xi, env_ids=None) -> TensorDict:
        """Give worlds env_ids (default all) the legs xi ((4,) or (k, 4)) in place, then reset those worlds (the sim
        keeps base poses, so they must be re-spawned at the new standing height). Returns fresh observations."""
        ids = torch.arange(self.num_envs, device=self.device) if env_ids is None else \
            torch.as_tensor(env_ids, device=self.device, dtype=torch.long).reshape(-1)
        xi = np.array(np.broadcast_to(np.asarray(xi.cpu() if torch.is_tensor(xi) else xi, dtype=np.float64),
                                      (len(ids), 4)))
        xi = morph.validate_xi_batch(xi, morph.validate_bounds(self.cfg.morphology.bounds))
        self.sim.set_morphology(xi, ids)
        self._stand_h[ids] = torch.as_tensor(_standing_height(xi), dtype=torch.float32, device=self.device)
        self._reset_idx(ids, new_levels=False)
        mask = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        mask[ids] = True
        self._obs = self._compute_obs(mask)
        return self.get_observations()

    def resample_morphology(self, env_ids=None) -> TensorDict:
        """Spatial-DR on request: new ξ ~ U(bounds) for worlds env_ids (default all), in place; returns observations."""
        k = self.num_envs if env_ids is None else len(torch.as_tensor(env_ids).reshape(-1))
        lo, hi = morph.validate_bounds(self.cfg.morphology.bounds)
        return self.set_morphology(self._rng.uniform(lo, hi, size=(k, 4)), env_ids)

    def reset(self) -> TensorDict:
        """Reset every world (new episode everywhere) and return the observations."""
        ids = torch.arange(self.num_envs, device=self.device)
        self._reset_idx(ids, new_levels=False)
        self._obs = self._compute_obs(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))
        return self.get_observations()

    def get_observations(self) -> TensorDict:
        return TensorDict({k: v.clone() for k, v in self._obs.items()}, batch_size=[self.num_envs],
                          device=self.device)

    # ----------------------------------------------------------------------------------------------------------------
    def step(self, actions: torch.Tensor):
        a = actions.to(self.device).clamp(-self.clip_actions, self.clip_actions)
        self.last_actions = self.actions
        self.actions = a.clone()
        self.last_joint_vel = self.sim.joint_vel.clone()
        self.last_torques = self.sim.torques.clone()
        self.sim.step(self.q0 + self.action_scale * a)
        self.episode_length_buf += 1
        self.common_step_counter += 1

        st = self._state()
        self._update_goals(st)
        rew, terms = self._rewards(st)
        terminated, time_out = self._terminations(st)
        dones = terminated | time_out
        self.ep_return += rew
        for k, v in terms.items():
            self.episode_sums[k] += v
        self.max_x = torch.maximum(self.max_x, st["pos"][:, 0])

        self.extras = {"time_outs": time_out.clone(), "log": {}}
        ids = dones.nonzero(as_tuple=False).squeeze(-1)     # the one host sync per step
        if ids.numel() > 0:
            self._end_episodes(ids, terminated)
            self._reset_idx(ids, new_levels=self.curriculum)
        if self.push_interval and self.common_step_counter % self.push_interval == 0:
            mv = float(self._dr.push.max_vel)
            self.sim.push(None, self._uniform((-mv, mv), self.num_envs, 2))
        self._obs = self._compute_obs(dones)
        return self.get_observations(), rew, dones.clone(), self.extras

    # ----------------------------------------------------------------------------------------------------------------
    def _state(self) -> dict:
        s = self.sim
        quat = s.base_quat.clone()
        roll, pitch, yaw = O.euler_xyz(quat)
        lin_w = s.base_lin_vel.clone()
        fc = s.foot_contact_force.clone()
        return dict(pos=s.base_pos.clone(), quat=quat, roll=roll, pitch=pitch, yaw=yaw, lin_vel_w=lin_w,
                    lin_vel_b=O.quat_rotate_inverse(quat, lin_w),
                    ang_vel_b=O.quat_rotate_inverse(quat, s.base_ang_vel),
                    gravity_b=O.projected_gravity(quat), foot_force=fc,
                    contact=fc.norm(dim=-1) > float(self._env.observations.contact_threshold))

    def _goal_geometry(self, pos_xy):
        """(current, next) waypoint xy of every env (N, 2); after the last one both stay on the last."""
        ar = torch.arange(self.num_envs, device=self.device)
        G = self.num_goals
        cur = self.env_goals[ar, self.goal_idx.clamp(max=G - 1)]
        nxt = self.env_goals[ar, (self.goal_idx + 1).clamp(max=G - 1)]
        return cur, nxt

    def _update_goals(self, st):
        cur, _ = self._goal_geometry(st["pos"][:, :2])
        reached = (cur - st["pos"][:, :2]).norm(dim=-1) < float(self._env.goals.reach_threshold)
        self.goal_idx = torch.where(reached & (self.goal_idx < self.num_goals), self.goal_idx + 1, self.goal_idx)
        self._goal_yaws(st)

    def _rewards(self, st):
        rc = self._env.rewards
        s, dt = self.sim, self.dt
        on_edge = self.sampler.on_edge(s.foot_pos[..., :2])
        clear = R.clearance(st["contact"], on_edge) * (self.terrain_levels > int(rc.clearance_above_level)).float()
        fn = {
            "goal_tracking": lambda: R.goal_tracking(st["lin_vel_w"], st["pos"][:, :2], st["goal_xy"], self.v_cmd),
            "clearance": lambda: clear,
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
        w = R.weighted_terms(raw, self.reward_scales, dt)
        return R.total(w, bool(rc.only_positive), self.num_envs, self.device), w

    def _terminations(self, st):
        tc = self._env.termination
        h = self.sampler.heights(st["pos"][:, :2])
        term = (st["roll"].abs() > float(tc.max_roll)) | (st["pitch"].abs() > float(tc.max_pitch))
        term |= st["pos"][:, 2] < float(tc.min_base_z)
        term |= st["pos"][:, 2] - h < float(tc.min_height_above_terrain)
        term |= ~torch.isfinite(st["pos"]).all(-1)
        time_out = (self.episode_length_buf >= self.max_episode_length) | (self.goal_idx >= self.num_goals)
        return term, time_out & ~term                      # a fall on the last step is a fall, not a time-out

    # ----------------------------------------------------------------------------------------------------------------
    def _episode_values(self, ids, terminated):
        lv, col = self.terrain_levels[ids], self.terrain_cols[ids]
        passed = self.max_x[ids, None] > self.tile_obs_end[lv, col]              # (k, K) past the far edge
        val = self.tile_value[lv, col] * passed
        ttype = self.tile_type[lv, col]
        best = val.max(dim=-1).values
        return {
            "return": self.ep_return[ids],
            "goals_reached": self.goal_idx[ids].float(),
            "goal_fraction": self.goal_idx[ids].float() / self.num_goals,
            "fell": terminated[ids].float(),
            "length": self.episode_length_buf[ids].float(),
            "max_gap_cleared": best * (ttype == T.TYPE_ID["gap"]),
            "max_platform_cleared": best * (ttype == T.TYPE_ID["platform"]),
            "obstacles_cleared": passed.float().sum(-1),
            "level": lv.float(),
        }

    def _end_episodes(self, ids, terminated):
        vals = self._episode_values(ids, terminated)
        first = self._stats_count[ids] == 0
        for k, v in vals.items():
            self._stats_first[k][ids] = torch.where(first, v, self._stats_first[k][ids])
            self._stats_sum[k][ids] += v
        self._stats_count[ids] += 1
        log = self.extras["log"]
        T_s = float(self._env.episode_length_s)
        for k, v in self.episode_sums.items():
            log["rew_" + k] = v[ids] / T_s
        log["terrain_level"] = self.terrain_levels.float().mean()
        log["goal_fraction"] = vals["goal_fraction"]
        log["fell"] = vals["fell"]
        if self.curriculum:
            dist = (self.sim.base_pos[ids, :2] - self.env_spawn[ids]).norm(dim=-1)
            self.terrain_levels[ids] = T.update_levels(
                self.terrain_levels[ids], dist, self.v_cmd[ids], T_s, self.goal_idx[ids] >= self.num_goals,
                self._env.curriculum, self.terrain.num_rows, self._gen)

    def _reset_idx(self, ids, new_levels: bool):
        """New episode for worlds ids: tile goals, spawn, command, zeroed buffers (levels already updated)."""
        k = len(ids)
        lv, col = self.terrain_levels[ids], self.terrain_cols[ids]
        self.env_goals[ids] = self.tile_goals[lv, col]
        pos = self._spawn_pos(ids)
        self.env_spawn[ids] = pos[:, :2]
        yaw = self._uniform((-float(self._env.spawn.yaw_range), float(self._env.spawn.yaw_range)), k)
        self.sim.reset(ids, pos, yaw, self.q0.expand(k, -1))
        if bool(self._dr.physical.resample_on_reset) and new_levels:
            self._apply_dynamics_dr(ids)
        v = self._task.get("v_cmd") or self._env.commands.v_cmd
        self.v_cmd[ids] = self._uniform(v, k)
        self.goal_idx[ids] = 0
        self.episode_length_buf[ids] = 0
        self.actions[ids] = 0.0
        self.last_actions[ids] = 0.0
        self.max_x[ids] = pos[:, 0]
        self.ep_return[ids] = 0.0
        for v_ in self.episode_sums.values():
            v_[ids] = 0.0

    # ----------------------------------------------------------------------------------------------------------------
    def _compute_obs(self, reset_mask) -> dict:
        oc = self._env.observations
        st = self._state()
        self._goal_yaws(st)
        sc = oc.scales
        x = O.proprio(st["ang_vel_b"], st["roll"], st["pitch"], R.wrap_angle(st["yaw"] - st["target_yaw"]),
                      R.wrap_angle(st["yaw"] - st["next_target_yaw"]), self.v_cmd, self.sim.joint_pos, self.q0,
                      self.sim.joint_vel, self.actions, st["contact"], sc)
        hs = self.sampler.scan(st["pos"], st["yaw"], self.scan_points)
        m = O.height_scan(st["pos"][:, 2], hs, float(self._env.scan.offset), float(self._env.scan.clip))
        self.history = O.push_history(self.history, x, reset_mask, bool(oc.zero_yaw_in_history))
        policy = torch.cat([x, m, self.history.flatten(1)], dim=-1)
        s = self.sim
        e_exp = O.explicit_privileged(st["lin_vel_b"], sc)
        e = O.privileged(s.added_mass, s.com_offset, s.xi, s.friction, s.motor_strength, sc)
        return {"policy": policy, "critic": torch.cat([policy, e_exp, e], dim=-1)}

    def _goal_yaws(self, st):
        """Current goal, heading to it (target yaw) and heading to the next one (EP's next_target_yaw)."""
        cur, nxt = self._goal_geometry(st["pos"][:, :2])
        rel, rel_n = cur - st["pos"][:, :2], nxt - st["pos"][:, :2]
        st["goal_xy"] = cur
        st["target_yaw"] = torch.atan2(rel[:, 1], rel[:, 0])
        st["next_target_yaw"] = torch.atan2(rel_n[:, 1], rel_n[:, 0])

    # ----------------------------------------------------------------------------------------------------------------
    # evaluation statistics
    def reset_eval_stats(self) -> None:
        n = self.num_envs
        self._stats_first = {k: torch.zeros(n, device=self.device) for k in STAT_KEYS}
        self._stats_sum = {k: torch.zeros(n, device=self.device) for k in STAT_KEYS}
        self._stats_count = torch.zeros(n, dtype=torch.long, device=self.device)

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
