"""ParkourEnv: the rsl-rl VecEnv of N quadrupeds (each its own legs ξ) on the shared parkour heightfield.

Policy step (50 Hz): a -> clip(+-clip_actions) -> joint targets q_default + action_scale a -> QuadrupedSim.step
(4 x 5 ms PD substeps) -> waypoints -> rewards -> terminations -> episode bookkeeping, curriculum and resets of the
done worlds -> pushes -> observations.  Everything stays on the device; the only host sync per step is the
`nonzero()` that lists the done worlds for QuadrupedSim.reset (none with env.reset_in_graph: the masked
QuadrupedSim.reset_where is captured as a "reset" graph instead).  The two static-shape phases around it (post-physics:
goals, rewards, terminations, episode statistics, curriculum, per-env reset bookkeeping, all masked by `dones`; and
observations) update persistent buffers in place, so on CUDA each is replayed as one captured torch CUDA graph
(env.cuda_graph) instead of a few hundred kernel launches; so is, on the box terrain, the write of every world's
terrain boxes after resets (env.terrain.boxes_in_graph).

Observation groups (fresh tensors every call, rsl-rl keeps references):
  policy = [x_t (48), m_t (132), h_t (10 x 48)]             -> 660
  privileged = [e'_t base lin vel (3), e_t (21)]            -> 24
  critic = policy + privileged                               -> 684
  e_t = [added mass, CoM offset (3), ξ - 1 (4), friction, motor strength - 1 (12)]
  The actor reads runner.obs_groups.actor: [policy, privileged] is the paper's full state s_t, [policy] the
  deployable proprioception + scan + history.
extras: "time_outs" (N,) bool; "log" (on steps where episodes end; with env.reset_in_graph on every step): rew_<term>
  (episode sum / T, mean over the envs done this step), goal_fraction, fell, diverged (physics blew up), parked_end
  (the episode ended parked: see below), and the per-step means over all envs terrain_level, episodes_done, parked,
  and per tile type present level/<type> and parked/<type>. A robot is parked when its farthest x has not grown
  by env.parked.min_progress for env.parked.seconds while waypoints remain (it stands in front of an obstacle).
  parkour.runner's runner weights the per-episode keys by episodes_done when it logs an iteration
  (LOG_PER_STEP_KEYS), so they are means over its episodes.
Evaluation: reset(), reset_eval_stats(), step ..., episode_stats("first"|"mean") -> STAT_KEYS, rew_<term>, "episodes".
The task is plain functions of the env and the step's state (envs.task_terms.StepState): the waypoints and
terminations (envs.task_terms), the reward terms (envs.rewards), the episode bookkeeping (statistics, log means,
curriculum, new-episode buffers: envs.episodes). Every attribute of the env is declared in the class body and set
in __init__ (the _build_* / _init_* steps).
Morphology (cfg.morphology.xi / cfg.dr.mode): a fixed ξ for all worlds if morphology.xi is set; else spatial
(each world ξ ~ U(bounds)), none (nominal), temporal (all worlds the first of the 81-grid; switch with set_morphology).
"""

from __future__ import annotations

import contextlib
import math
import time
import warnings

import numpy as np
import torch
import warp as wp
from omegaconf import DictConfig, OmegaConf
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from envs import episodes as E
from envs import morphology as morph
from envs import observations as O
from envs import rewards as R
from envs import task_terms as K
from envs import terrain as T
from envs.cuda_graphs import capture, side_stream
from envs.sim import QuadrupedSim

HIP_IDX = (0, 3, 6, 9)


def temporal_xi(dr_cfg) -> np.ndarray:
    """The Temporal-DR morphologies: a (thigh x shank) grid, front = hind, row-major: (n_t * n_s, 4)."""
    t = np.linspace(*[float(v) for v in dr_cfg.grid.thigh[:2]], int(dr_cfg.grid.thigh[2]))
    s = np.linspace(*[float(v) for v in dr_cfg.grid.shank[:2]], int(dr_cfg.grid.shank[2]))
    tt, ss = np.meshgrid(t, s, indexing="ij")
    return np.stack([tt.ravel(), ss.ravel(), tt.ravel(), ss.ravel()], axis=-1)


def initial_xi(cfg, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 4) legs of the robots at build: cfg.morphology.xi (checked by the job: parkour.job_config), else per
    cfg.dr.mode."""
    if cfg.morphology.xi is not None:
        return np.repeat(np.asarray(list(cfg.morphology.xi), dtype=np.float64)[None], n, axis=0)
    mode = str(cfg.dr.mode)
    if mode == "spatial":
        return morph.sample_xi(rng, n, cfg.morphology.bounds)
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


class _Plain(dict):
    """A config group as plain nested dicts with attribute access: a DictConfig lookup costs ~30 us, and the step
    reads a few dozen settings."""

    def __init__(self, d):
        super().__init__(d)
        self.__dict__ = self  # keys are attributes: a plain instance-dict lookup

    @classmethod
    def of(cls, node):
        c = OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else node
        return cls({k: cls.of(v) if isinstance(v, dict) else v for k, v in c.items()})


def _switch(value, auto: bool, key: str) -> bool:
    """A config switch that may be true, false or "auto" (= ``auto``: here, whether the env replays CUDA graphs)."""
    if isinstance(value, str) and value.lower() == "auto":
        return bool(auto)
    if isinstance(value, bool):
        return value
    raise ValueError(f"{key} must be true, false or auto, got {value!r}")


class ParkourEnv(VecEnv):
    # extras["log"]: these keys are means over all robots in the step; the others are means over the episodes that
    # ended in it, which parkour.runner.episode_weighted_logs weights by episodes_done when an iteration is logged.
    # The instance's tuple adds level/<type> and parked/<type> of the tile types present.
    LOG_PER_STEP_KEYS: tuple[str, ...] = ("terrain_level", "episodes_done", "parked")
    # dynamics that dr.physical.resample_on_reset redraws at resets
    SNAPSHOT_DYNAMICS = ("friction", "added_mass", "com_offset", "motor_strength")

    # ---- every attribute of an env, set in __init__ and the _init_* / _build_* steps it calls ----
    cfg: DictConfig
    env_cfg: _Plain                      # cfg.env, cfg.task, cfg.dr, cfg.env.rewards as plain dicts (read per step)
    task_cfg: _Plain
    dr_cfg: _Plain
    reward_cfg: _Plain
    device: torch.device
    num_envs: int
    num_actions: int
    _rng: np.random.Generator            # ξ draws (Spatial-DR)
    _gen: torch.Generator                # tiles, dynamics DR, commands, spawn yaw, pushes
    # terrain (_build_terrain)
    terrain: T.Terrain
    box_terrain: bool                    # env.terrain.physics == "boxes"
    _box_floor: float                    # box terrain: the floor under every tile's boxes (module docstring of terrain)
    sampler: T.HeightSampler | T.ProfileSampler
    scan_points: torch.Tensor            # (P, 2) the height scan's points around the base
    tile_goals: torch.Tensor             # (R, C, G, 2) every tile's waypoints
    tile_spawn: torch.Tensor             # (R, C, 2)
    tile_value: torch.Tensor             # (R, C, K) obstacle values
    tile_obs_end: torch.Tensor           # (R, C, K) obstacle far edge x
    tile_type: torch.Tensor              # (R, C) type ids (terrain.TYPE_ID)
    clear_behind: float                  # an obstacle is cleared once the hind hips (this far behind the base) pass it
    num_goals: int
    curriculum: bool                     # env.curriculum.enabled
    _arange: torch.Tensor                # (N,) 0 ... N - 1
    terrain_levels: torch.Tensor         # (N,) every robot's tile: level (row) ...
    terrain_cols: torch.Tensor           # (N,) ... and type column
    log_types: list[str]                 # the tile types present, logged as level/<type>, parked/<type>
    _type_ids: torch.Tensor              # (len(log_types),)
    # robots and the simulation (_build_sim)
    sim: QuadrupedSim
    dt: float                            # = step_dt: the policy step [s]
    step_dt: float
    max_episode_length: int              # policy steps
    q0: torch.Tensor                     # (12,) default joint positions
    hip_idx: torch.Tensor                # (4,) hip abduction joints
    action_scale: float
    clip_actions: float
    _v_range: tuple[float, float]        # the episodes' command speed ~ U(range) (task.v_cmd or env.commands.v_cmd)
    _yaw_range: float                    # spawn yaw ~ U(-r, r)
    push_interval: int                   # policy steps between pushes (0: none)
    # rewards (_init_rewards)
    reward_scales: dict[str, float]      # every registered term's weight
    reward_terms: tuple[str, ...]        # the terms of non-zero weight, computed each step in this order
    episode_sums: dict[str, torch.Tensor]  # (N,) per term: its weighted sum over the current episode
    # persistent buffers (_init_buffers): updated in place, the captured graphs read and write these addresses
    actions: torch.Tensor                # (N, 12) this step's clipped actions
    last_actions: torch.Tensor
    last_joint_vel: torch.Tensor
    last_torques: torch.Tensor
    _targets: torch.Tensor               # (N, 12) joint targets
    v_cmd: torch.Tensor                  # (N,) the episode's command speed
    goal_idx: torch.Tensor               # (N,) long: the current waypoint
    env_goals: torch.Tensor              # (N, G, 2) the waypoints of every robot's tile
    env_spawn: torch.Tensor              # (N, 3) where the episode started
    max_x: torch.Tensor                  # (N,) farthest x of the episode
    ep_return: torch.Tensor              # (N,) the episode's return so far
    _episode_length: torch.Tensor        # (N,) long: policy steps into the episode (episode_length_buf)
    _rew: torch.Tensor                   # (N,) this step's reward
    _dones: torch.Tensor                 # (N,) bool: this step ended the episode ...
    _terminated: torch.Tensor            # ... by a fall ...
    _time_out: torch.Tensor              # ... or a time-out
    _diverged: torch.Tensor              # (N,) bool: the physics blew up this step (_quarantine_diverged)
    _obs_mask: torch.Tensor              # (N,) bool: the history of these robots starts again
    _rand_v: torch.Tensor                # (N,) the next resets' random draws (_draw_reset_randoms)
    _spawn_yaw: torch.Tensor
    _rand_level: torch.Tensor
    _rand_col: torch.Tensor
    _rand_switch: torch.Tensor
    _park_steps: int                     # parked robots (module docstring)
    _park_progress: float
    _progress_x: torch.Tensor            # (N,) farthest x when it last grew by env.parked.min_progress ...
    _progress_step: torch.Tensor         # ... and the episode step then
    _parked: torch.Tensor                # (N,) bool
    _log_keys: list[str]                 # extras["log"]'s keys, in the order of ...
    _log_vec: torch.Tensor               # ... this step's log means
    history: torch.Tensor                # (N, H, 48) proprioceptive history
    _stats_first: dict[str, torch.Tensor]  # evaluation statistics: the first completed episode's ...
    _stats_sum: dict[str, torch.Tensor]    # ... and their sum over completed episodes
    _stats_count: torch.Tensor           # (N,) long: completed episodes
    _obs: dict[str, torch.Tensor]        # the observation groups, written in place each step
    extras: dict
    common_step_counter: int             # policy steps since the build (times the pushes)
    _scheduled_morphology: tuple | None  # (ξ, on_switch) applied at the end of the next step
    # CUDA graphs
    _graphs: dict[str, torch.cuda.CUDAGraph]
    _use_graphs: bool
    _boxes_in_graph: bool
    _reset_in_graph: bool

    def __init__(self, cfg, device: str = "cpu"):
        self.cfg = cfg
        self.env_cfg, self.task_cfg, self.dr_cfg = _Plain.of(cfg.env), _Plain.of(cfg.task), _Plain.of(cfg.dr)
        self.reward_cfg = self.env_cfg.rewards
        self.device = torch.device(device)
        self.num_envs = int(self.env_cfg.num_envs)
        self.num_actions = 12
        seed = int(cfg.seed)
        self._rng = np.random.default_rng(seed)
        self._gen = torch.Generator(device=self.device)
        self._gen.manual_seed(seed)
        self._init_rewards()
        self._build_terrain()
        self._build_sim()
        self._init_buffers()
        self.reset()

    def _build_terrain(self) -> None:
        """The terrain, its per-tile tensors and every robot's tile."""
        ec, n = self.env_cfg, self.num_envs
        self.terrain = ter = T.generate(ec.terrain, self.task_cfg.terrain)
        physics = str(ec.terrain.physics)
        if physics not in ("heightfield", "boxes"):
            raise ValueError(f"env.terrain.physics={physics!r}: expected 'heightfield' or 'boxes'")
        self.box_terrain = physics == "boxes"
        # box terrain: every robot's own tile as boxes on a floor this far below the lowest top (terrain docstring)
        self._box_floor = float(np.nanmin(ter.profile[..., 2])) - float(self.cfg.sim.safety_plane_depth)
        self.sampler = (T.ProfileSampler(ter, n, self._box_floor, self.device) if self.box_terrain
                        else T.HeightSampler(ter, self.device))
        self.scan_points = T.scan_grid(ec.scan, self.device)
        f32 = dict(dtype=torch.float32, device=self.device)
        self.tile_goals = torch.as_tensor(ter.goals, **f32)
        self.tile_spawn = torch.as_tensor(ter.spawn_xy, **f32)
        self.tile_value = torch.as_tensor(ter.obstacle_value, **f32)
        self.tile_obs_end = torch.as_tensor(ter.obstacle_x[..., 1], **f32)
        # an obstacle is cleared once the hind hips are past its far edge, not the trunk centre: a robot that
        # straddles a hurdle or hangs over a gap's far edge with its hind legs has not cleared it
        tpl = morph.template()
        self.clear_behind = float(max(-tpl.hip_pos[leg][0] for leg in morph.LEGS))
        self.tile_type = torch.as_tensor(ter.tile_type, device=self.device)
        self.num_goals = ter.num_goals
        self.curriculum = bool(ec.curriculum.enabled)
        self._arange = torch.arange(n, device=self.device)
        self.terrain_levels, self.terrain_cols = assign_tiles(n, ter.num_rows, ter.num_cols, ec.curriculum,
                                                              self._gen, self.device)
        self.sampler.assign(torch.ones(n, dtype=torch.bool, device=self.device), self.terrain_levels,
                            self.terrain_cols)
        self.log_types = [t for t in T.TILE_TYPES if (ter.tile_type == T.TYPE_ID[t]).any()]
        self._type_ids = torch.tensor([T.TYPE_ID[t] for t in self.log_types], device=self.device)

    def _build_sim(self) -> None:
        """The robots' legs (cfg.morphology.xi / cfg.dr.mode), the simulation on the terrain, and its dynamics DR
        (EP: drawn once per world at build)."""
        cfg, ec = self.cfg, self.env_cfg
        xi = initial_xi(cfg, self.num_envs, self._rng)
        pose = morph.standing_pose(xi)  # computed once, then owned (and kept current) by the sim
        spawn = self._spawn_pos(torch.as_tensor(pose[0], dtype=torch.float32, device=self.device))
        ter = self.terrain
        terrain = (dict(terrain_boxes=self._terrain_boxes(self._arange), plane_height=self._box_floor)
                   if self.box_terrain else dict(heights=ter.heights, resolution=ter.resolution,
                                                 origin_xy=ter.origin_xy))
        self.sim = QuadrupedSim(xi, cfg=cfg.sim, device=str(self.device), spawn_pos=spawn.cpu().numpy(),
                                stand_pose=pose, eta=OmegaConf.to_container(cfg.morphology.eta), **terrain)
        self.dt = self.step_dt = self.sim.policy_dt
        self.max_episode_length = int(math.ceil(float(ec.episode_length_s) / self.dt))
        self.q0 = self.sim.default_joint_pos.clone()
        self.hip_idx = torch.tensor(HIP_IDX, device=self.device)
        self.action_scale = float(ec.action_scale)
        self.clip_actions = float(ec.clip_actions)
        v = self.task_cfg.v_cmd or ec.commands.v_cmd   # a task may fix its command range
        self._v_range = (float(v[0]), float(v[1]))
        self._yaw_range = float(ec.spawn.yaw_range)
        self._apply_dynamics_dr(self._arange)
        dr = self.dr_cfg
        self.push_interval = int(round(float(dr.push.interval_s) / self.dt)) if bool(dr.push.enabled) else 0

    def _init_rewards(self) -> None:
        """Every registered reward term's weight (env.rewards.scales), and the episode sums of those that count;
        first, so that a bad weight is refused before anything is built."""
        rc = self.reward_cfg
        missing = [k for k in R.TERMS if k not in rc.scales]
        if missing:
            raise ValueError(f"env.rewards.scales has no weight for the reward term(s) {missing}")
        unknown = sorted(set(rc.scales) - set(R.TERMS))
        if unknown:
            raise ValueError(f"env.rewards.scales: unknown reward term(s) {unknown}; known: {tuple(R.TERMS)}")
        self.reward_scales = {k: float(rc.scales[k]) for k in R.TERMS}
        unknown = sorted(set(rc.obstacle_tile_scale or {}) - set(R.TERMS))
        if unknown:
            raise ValueError(f"env.rewards.obstacle_tile_scale: unknown reward term(s) {unknown}; "
                             f"known: {tuple(R.TERMS)}")
        if self.reward_scales["collision"] != 0.0 and not bool(self.cfg.sim.body_contact_sensor):
            raise ValueError("rewards.scales.collision != 0 needs body contact forces: set sim.body_contact_sensor")
        self.reward_terms = tuple(k for k in R.TERMS if self.reward_scales[k] != 0)
        self.episode_sums = {k: torch.zeros(self.num_envs, device=self.device) for k in self.reward_terms}

    def _init_buffers(self) -> None:
        """Every persistent buffer, zeroed (reset() then starts every episode)."""
        ec, n, dev = self.env_cfg, self.num_envs, self.device
        z = lambda *s: torch.zeros(*s, device=dev)  # noqa: E731
        zl = lambda: torch.zeros(n, dtype=torch.long, device=dev)  # noqa: E731
        zb = lambda: torch.zeros(n, dtype=torch.bool, device=dev)  # noqa: E731
        self.actions, self.last_actions = z(n, 12), z(n, 12)
        self.last_joint_vel, self.last_torques = z(n, 12), z(n, 12)
        self._targets = z(n, 12)
        self.v_cmd = z(n)
        self.goal_idx = zl()
        self.env_goals = z(n, self.num_goals, 2)
        self.env_spawn = z(n, 3)
        self.max_x = z(n)
        self.ep_return = z(n)
        self._episode_length = zl()
        self._rew = z(n)
        self._dones, self._terminated, self._time_out, self._diverged, self._obs_mask = (zb() for _ in range(5))
        self._rand_v, self._spawn_yaw, self._rand_level, self._rand_col, self._rand_switch = z(n), z(n), zl(), zl(), z(n)
        pk = ec.parked
        self._park_steps = int(round(float(pk.seconds) / self.dt))
        self._park_progress = float(pk.min_progress)
        self._progress_x, self._progress_step, self._parked = z(n), zl(), zb()
        per_type = [f"{g}/{t}" for g in ("level", "parked") for t in self.log_types]   # the order end_episodes logs
        self.LOG_PER_STEP_KEYS = type(self).LOG_PER_STEP_KEYS + tuple(per_type)
        self._log_keys = (["rew_" + k for k in self.episode_sums]
                          + ["terrain_level", "goal_fraction", "fell", "diverged", "parked_end", "episodes_done",
                             "parked"] + per_type)
        self._log_vec = z(len(self._log_keys))
        H = int(ec.observations.history_len)
        self.history = z(n, H, O.PROPRIO_DIM)
        stat_keys = E.STAT_KEYS + tuple("rew_" + k for k in self.episode_sums)   # + each reward term per second
        self._stats_first = {k: z(n) for k in stat_keys}
        self._stats_sum = {k: z(n) for k in stat_keys}
        self._stats_count = zl()
        policy = O.PROPRIO_DIM + len(self.scan_points) + H * O.PROPRIO_DIM
        privileged = O.EXPLICIT_PRIV_DIM + O.PRIV_DIM
        self._obs = {"policy": z(n, policy), "privileged": z(n, privileged), "critic": z(n, policy + privileged)}
        self.extras = {}
        self.common_step_counter = 0
        self._scheduled_morphology = None
        self._graphs = {}
        self._use_graphs = dev.type == "cuda" and bool(ec.cuda_graph)
        self._boxes_in_graph = self.box_terrain and bool(ec.terrain.boxes_in_graph)
        # The resets of a step as one more graph, so the step has no host sync. Dynamics DR drawn at every reset needs
        # the reset worlds' indices, so it keeps the eager path.
        self._reset_in_graph = _switch(ec.reset_in_graph, self._use_graphs, "env.reset_in_graph") and \
            not bool(self.dr_cfg.physical.resample_on_reset)

    # ----------------------------------------------------------------------------------------------------------------
    # properties used by training / evaluation
    @property
    def xi(self) -> torch.Tensor:
        return self.sim.xi

    @property
    def unwrapped(self):
        return self

    @property
    def episode_length_buf(self) -> torch.Tensor:
        return self._episode_length

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        # rsl-rl's learn(init_at_random_ep_len=True) assigns a new tensor: keep the buffer the graphs captured
        self._episode_length.copy_(torch.as_tensor(value, device=self.device))

    @property
    def num_obs(self) -> dict:
        return {k: v.shape[1] for k, v in self._obs.items()}

    def _spawn_pos(self, stand_height=None):
        """(N, 3) spawn point of every env on its current tile, at its ξ's standing height (default the sim's
        ``stand_height``) above the terrain."""
        xy = self.tile_spawn[self.terrain_levels, self.terrain_cols]
        h = self.sim.stand_height if stand_height is None else stand_height
        z = self.sampler.heights(xy) + h + float(self.env_cfg.spawn.height_margin)
        return torch.cat([xy, z[:, None]], dim=-1)

    def _terrain_boxes(self, ids):
        """(centre, half extents) (k, S, 3) of the box terrain of envs ``ids``: their current tiles."""
        return T.profile_boxes(self.sampler.profile[ids], self.sampler.y[ids], self._box_floor)

    def _warp_on_torch_stream(self):
        """Warp launches (Newton's notify, resets) on torch's current stream, so that a torch graph being captured
        records them. No sync_enter: it would wait on Warp's own stream, outside the capture; _run synchronises
        before the warm-up, and the replay (torch's default stream) is ordered with Warp's blocking stream as in
        QuadrupedSim.step."""
        if self.device.type != "cuda":
            return contextlib.nullcontext()
        return wp.ScopedStream(wp.stream_from_torch(torch.cuda.current_stream(self.device)), sync_enter=False)

    def _reset_done_worlds(self):
        """The "reset" phase of env.reset_in_graph (a CUDA graph on CUDA, eager on the CPU): QuadrupedSim.reset_where
        of the worlds done this step, at the spawn points _post_physics gave them, and with box terrain every world's
        boxes. The same result as _sim_reset, without the host sync that finding the done worlds' indices takes."""
        with self._warp_on_torch_stream():
            self._place_at_spawn(self._dones)
            if self.box_terrain:
                self._write_all_terrain_boxes()

    def _write_all_terrain_boxes(self):
        """The "boxes" phase (box terrain, CUDA graphs, env.terrain.boxes_in_graph): every world's terrain boxes from
        its current tile into the solver. Worlds that kept their tile get the same values again, so one captured graph
        replaces _sim_reset's eager write for the reset worlds (~0.5 ms of Python and launches per step on a GPU)."""
        with self._warp_on_torch_stream():  # Newton's notify launches Warp kernels
            self.sim.set_terrain_boxes(self._arange, *self._terrain_boxes(self._arange))

    def _uniform(self, lo_hi, *shape):
        lo, hi = float(lo_hi[0]), float(lo_hi[1])
        return lo + (hi - lo) * torch.rand(*shape, device=self.device, generator=self._gen)

    def _apply_dynamics_dr(self, ids):
        p, k = self.dr_cfg.physical, len(ids)
        self.sim.set_dynamics(ids, friction=self._uniform(p.friction, k), added_mass=self._uniform(p.added_mass, k),
                              com_offset=self._uniform(p.com_offset, k, 3),
                              motor_strength=self._uniform(p.motor_strength, k, 12))

    def _run(self, name: str, fn):
        """fn() eagerly, or (CUDA) replay its captured graph. The first call runs fn for real (warm-up, this step's
        result), then captures it; fn only touches persistent buffers, so later replays are the same computation."""
        if not self._use_graphs:
            return fn()
        g = self._graphs.get(name)
        if g is not None:
            g.replay()
            return None
        torch.cuda.synchronize(self.device)
        with side_stream(self.device):
            fn()                                            # the real computation of this call
        torch.cuda.synchronize(self.device)
        g = torch.cuda.CUDAGraph()
        err = capture(g, fn, self.device)                   # records only: state is not advanced twice
        if err is not None:  # keep training, eagerly, but say so
            warnings.warn(f"CUDA graph capture of '{name}' failed ({err}); running eagerly")
            self._use_graphs = False
            return None
        self._graphs[name] = g
        return None

    # ----------------------------------------------------------------------------------------------------------------
    def set_morphology(self, xi, env_ids=None) -> TensorDict:
        """Give worlds env_ids (default all) the legs xi ((4,) or (k, 4)) in place, then reset those worlds (the sim
        keeps base poses, so they must be re-spawned at the new standing height). Returns fresh observations."""
        ids = self._arange if env_ids is None else \
            torch.as_tensor(env_ids, device=self.device, dtype=torch.long).reshape(-1)
        xi = np.array(np.broadcast_to(np.asarray(xi.cpu() if torch.is_tensor(xi) else xi, dtype=np.float64),
                                      (len(ids), 4)))
        xi = morph.validate_xi_batch(xi, self.cfg.morphology.bounds)
        self.sim.set_morphology(xi, ids)
        mask = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        mask[ids] = True
        return self._reset_mask(mask)

    def resample_morphology(self, env_ids=None) -> TensorDict:
        """Spatial-DR on request: new ξ ~ U(bounds) for worlds env_ids (default all), in place; returns obs."""
        k = self.num_envs if env_ids is None else len(torch.as_tensor(env_ids).reshape(-1))
        return self.set_morphology(morph.sample_xi(self._rng, k, self.cfg.morphology.bounds), env_ids)

    def curriculum_state(self) -> dict:
        """What a resumed training run needs to continue the terrain curriculum where it stopped (every robot's
        level and column, on CPU) and the policy-step counter that times the pushes; ParkourRunner saves it in
        every checkpoint. The rest of the env is rebuilt identically from the config and seed. ``tile_type`` (the
        terrain's (levels, columns) type ids) tells a reader which obstacle type each robot trained on."""
        return {"terrain_levels": self.terrain_levels.cpu().clone(), "terrain_cols": self.terrain_cols.cpu().clone(),
                "common_step_counter": int(self.common_step_counter), "tile_type": self.tile_type.cpu().clone()}

    def snapshot(self) -> dict:
        """What an evaluation changes and the next one must not inherit: every robot's tile, the push counter, the
        env's random generator (commands, pushes, spawn yaw) and the robots' dynamics. ``restore`` puts it back, so
        evaluations of a reused env start from the same robots, tiles, commands and pushes as from a fresh build."""
        return {"levels": self.terrain_levels.clone(), "cols": self.terrain_cols.clone(),
                "counter": int(self.common_step_counter), "gen": self._gen.get_state(),
                "dynamics": {k: getattr(self.sim, k).clone() for k in self.SNAPSHOT_DYNAMICS}}

    def restore(self, snap: dict) -> None:
        """Put back a ``snapshot()`` (the worlds are not reset: the caller's next ``reset`` starts from it)."""
        self.terrain_levels.copy_(snap["levels"])
        self.terrain_cols.copy_(snap["cols"])
        self.common_step_counter = snap["counter"]
        self._gen.set_state(snap["gen"])
        if any(not torch.equal(getattr(self.sim, k), v) for k, v in snap["dynamics"].items()):
            self.sim.set_dynamics(None, **snap["dynamics"])

    def load_curriculum_state(self, state: dict) -> TensorDict:
        """Put every robot back on the level and column of ``state`` (from curriculum_state) and start new episodes
        there; returns the observations. A state of another robot count or terrain size is refused."""
        lv = torch.as_tensor(state["terrain_levels"], dtype=torch.long)
        col = torch.as_tensor(state["terrain_cols"], dtype=torch.long)
        n, rows, cols = self.num_envs, self.terrain.num_rows, self.terrain.num_cols
        if lv.shape != (n,) or col.shape != (n,):
            raise ValueError(f"curriculum state of {lv.numel()} robots, this env has {n}")
        if lv.min() < 0 or lv.max() >= rows or col.min() < 0 or col.max() >= cols:
            raise ValueError(f"curriculum state outside this terrain's {rows} levels x {cols} columns")
        self.terrain_levels.copy_(lv.to(self.device))
        self.terrain_cols.copy_(col.to(self.device))
        self.common_step_counter = int(state.get("common_step_counter", 0))
        return self.reset()

    def reset(self) -> TensorDict:
        """Reset every world (new episode everywhere, no statistics recorded) and return the observations."""
        return self._reset_mask(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))

    def _reset_mask(self, mask):
        self._draw_reset_randoms()
        E.begin_episodes(self, mask)
        self._sim_reset(mask, mask.nonzero(as_tuple=False).squeeze(-1))
        self._obs_mask.copy_(mask)
        self._run("obs", self._obs_fn)
        return self.get_observations()

    def reset_eval_stats(self) -> None:
        """Start counting completed episodes again (episode_stats)."""
        for d in (self._stats_first, self._stats_sum):
            for v in d.values():
                v.zero_()
        self._stats_count.zero_()

    def episode_stats(self, reduce: str = "first") -> dict:
        """Per-env statistics of completed episodes since reset_eval_stats(): reduce="first" -> the first completed
        episode, "mean" -> mean over completed episodes. Keys episodes.STAT_KEYS and rew_<term> (N,), and "episodes"
        (N,) completed counts. Envs with no completed episode hold 0 (check "episodes")."""
        cnt = self._stats_count
        if reduce == "first":
            out = {k: v.clone() for k, v in self._stats_first.items()}
        elif reduce == "mean":
            out = {k: v / cnt.clamp(min=1) for k, v in self._stats_sum.items()}
        else:
            raise ValueError("reduce must be 'first' or 'mean'")
        out["episodes"] = cnt.clone()
        return out

    def get_observations(self) -> TensorDict:
        return TensorDict({k: v.clone() for k, v in self._obs.items()}, batch_size=[self.num_envs],
                          device=self.device)

    # ----------------------------------------------------------------------------------------------------------------
    def step(self, actions: torch.Tensor):
        a = actions.to(self.device).clamp(-self.clip_actions, self.clip_actions)
        self.last_actions.copy_(self.actions)
        self.actions.copy_(a)
        self.last_joint_vel.copy_(self.sim.joint_vel)
        self.last_torques.copy_(self.sim.torques)
        torch.add(self.q0, a, alpha=self.action_scale, out=self._targets)
        self.sim.step(self._targets)
        self.common_step_counter += 1
        self._draw_reset_randoms()
        self._run("post", self._post_physics)          # rewards ... per-env reset bookkeeping, masked by dones
        if self._reset_in_graph:
            self._run("reset", self._reset_done_worlds)
            # Every step, as the step cannot know without a sync whether an episode ended: a step in which none
            # did logs zeros (episodes_done 0). At thousands of robots some episode ends in practically every step.
            log = self._step_log()
        else:
            ids = self._dones.nonzero(as_tuple=False).squeeze(-1)   # the one host sync per step
            log = {}
            if ids.numel() > 0:
                self._sim_reset(self._dones, ids)
                if bool(self.dr_cfg.physical.resample_on_reset):
                    self._apply_dynamics_dr(ids)
                log = self._step_log()
        if self.push_interval and self.common_step_counter % self.push_interval == 0:
            mv = float(self.dr_cfg.push.max_vel)
            self.sim.push(None, self._uniform((-mv, mv), self.num_envs, 2))
        self._obs_mask.copy_(self._dones)
        self._run("obs", self._obs_fn)
        self.extras = {"time_outs": self._time_out.clone(), "log": log}
        obs, dones = self.get_observations(), self._dones.clone()
        if self._scheduled_morphology is not None:
            obs, dones = self._switch_scheduled_morphology(dones)
        return obs, self._rew.clone(), dones, self.extras

    def schedule_morphology(self, xi, on_switch=None) -> None:
        """Give every robot the legs ``xi`` at the end of the next step (Temporal-DR's switch, parkour.temporal_dr),
        then call ``on_switch(seconds)`` with the time the switch took. That step reports every episode as a
        time-out (dones = time_outs = 1): the transition it returns was made on the old legs, and a learner
        bootstraps it instead of mistaking the re-spawn for a terminal state."""
        self._scheduled_morphology = (xi, on_switch)

    def _switch_scheduled_morphology(self, dones):
        (xi, on_switch), self._scheduled_morphology = self._scheduled_morphology, None
        t0 = time.perf_counter()
        obs = self.set_morphology(xi)
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        if on_switch is not None:
            on_switch(time.perf_counter() - t0)
        self.extras["time_outs"] = torch.ones_like(dones, dtype=torch.bool)
        return obs, torch.ones_like(dones)

    def _step_log(self) -> dict:
        """extras["log"]: this step's means over the episodes that ended in it (a copy: the buffer is reused)."""
        vec = self._log_vec.clone()
        return {k: vec[i] for i, k in enumerate(self._log_keys)}

    def _draw_reset_randoms(self):
        """Random draws of the next resets, outside the graphs (a few kernels): command speed, spawn yaw, and the
        random level of EP's beyond-the-top rule."""
        lo, hi = self._v_range
        torch.rand(self.num_envs, out=self._rand_v, generator=self._gen)
        self._rand_v.mul_(hi - lo).add_(lo)
        if self._yaw_range > 0:
            torch.rand(self.num_envs, out=self._spawn_yaw, generator=self._gen)
            self._spawn_yaw.mul_(2 * self._yaw_range).sub_(self._yaw_range)
        if self.curriculum and str(self.env_cfg.curriculum.top) == "random":
            self._rand_level.random_(0, self.terrain.num_rows, generator=self._gen)
        if self.curriculum and float(self.env_cfg.curriculum.change_column) > 0:
            self._rand_col.random_(0, self.terrain.num_cols, generator=self._gen)
            torch.rand(self.num_envs, out=self._rand_switch, generator=self._gen)

    def _place_at_spawn(self, mask):
        """QuadrupedSim.reset_where of the worlds in mask (N,), at their spawn points (set by episodes.begin_episodes)."""
        self.sim.reset_where(mask, self.env_spawn, self._spawn_yaw, self.q0.expand(self.num_envs, -1))

    def _sim_reset(self, mask, ids):
        """The reset of the worlds in mask (N,), whose indices are ids (k,), and their terrain boxes (the tile may
        have changed with the curriculum): eagerly for these worlds, or with CUDA graphs (boxes_in_graph) the graphed
        write of every world's."""
        if len(ids):
            graphed = self._boxes_in_graph and self._use_graphs
            if self.box_terrain and not graphed:
                self.sim.set_terrain_boxes(ids, *self._terrain_boxes(ids))
            self._place_at_spawn(mask)
            if graphed:
                self._run("boxes", self._write_all_terrain_boxes)

    # ----------------------------------------------------------------------------------------------------------------
    # phase 1 (static shapes): after the physics step, before the resets
    def _post_physics(self):
        self._episode_length.add_(1)
        self._quarantine_diverged()
        K.advance_goals(self)
        st = K.read_state(self)
        rew, terms = R.compute(self, st)
        rew = rew.masked_fill(self._diverged, 0.0)
        terms = {k: v.masked_fill(self._diverged, 0.0) for k, v in terms.items()}
        terminated, time_out = K.terminations(self, st)
        dones = terminated | time_out
        self._rew.copy_(rew)
        self._terminated.copy_(terminated)
        self._time_out.copy_(time_out)
        self._dones.copy_(dones)
        self.ep_return.add_(rew)
        for k, v in terms.items():
            self.episode_sums[k].add_(v)
        torch.maximum(self.max_x, st.pos[:, 0], out=self.max_x)
        self._update_parked()
        E.end_episodes(self, dones, terminated)
        E.update_curriculum(self, dones, st)
        E.begin_episodes(self, dones)

    def _update_parked(self) -> None:
        """Parked = no env.parked.min_progress of new farthest x for env.parked.seconds, waypoints remaining."""
        moved = self.max_x > self._progress_x + self._park_progress
        self._progress_x.copy_(torch.where(moved, self.max_x, self._progress_x))
        self._progress_step.copy_(torch.where(moved, self._episode_length, self._progress_step))
        stalled = self._episode_length - self._progress_step >= self._park_steps
        torch.logical_and(stalled, self.goal_idx < self.num_goals, out=self._parked)

    def _quarantine_diverged(self) -> None:
        """Worlds whose physics blew up (non-finite or absurd state, e.g. a solver failure in a pile-up of contacts)
        must not poison rewards, observations or the height-scan indices: zero their readouts in place (identity
        attitude), zero their reward and end their episode as a fall; the reset then rewrites their whole state."""
        s = self.sim
        fields = (s.base_pos, s.base_quat, s.base_lin_vel, s.base_ang_vel, s.joint_pos, s.joint_vel, s.torques,
                  s.foot_pos, s.foot_contact_force)
        ok = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        for f in fields:
            ok &= torch.isfinite(f.reshape(self.num_envs, -1)).all(-1)
        ok &= s.base_lin_vel.norm(dim=-1) < float(self.env_cfg.termination.max_base_speed)
        torch.logical_not(ok, out=self._diverged)
        for f in fields:
            f.masked_fill_(self._diverged.view(-1, *([1] * (f.dim() - 1))), 0.0)
        s.base_quat[:, 3].masked_fill_(self._diverged, 1.0)

    # ----------------------------------------------------------------------------------------------------------------
    # phase 2 (static shapes): observations, after the resets
    def _obs_fn(self) -> dict:
        oc = self.env_cfg.observations
        st = K.read_state(self)
        sc = oc.scales
        x = O.proprio(st.ang_vel_b, st.roll, st.pitch, R.wrap_angle(st.yaw - st.target_yaw),
                      R.wrap_angle(st.yaw - st.next_target_yaw), self.v_cmd, self.sim.joint_pos, self.q0,
                      self.sim.joint_vel, self.actions, st.contact, sc)
        hs = self.sampler.scan(st.pos, st.yaw, self.scan_points)
        m = O.height_scan(st.pos[:, 2], hs, float(self.env_cfg.scan.offset), float(self.env_cfg.scan.clip))
        self.history.copy_(O.push_history(self.history, x, self._obs_mask, bool(oc.zero_yaw_in_history)))
        policy = torch.cat([x, m, self.history.flatten(1)], dim=-1)
        s = self.sim
        e_exp = O.explicit_privileged(st.lin_vel_b, sc)
        e = O.privileged(s.added_mass, s.com_offset, s.xi, s.friction, s.motor_strength, sc)
        privileged = torch.cat([e_exp, e], dim=-1)
        critic = torch.cat([policy, privileged], dim=-1)
        self._obs["policy"].copy_(policy)
        self._obs["privileged"].copy_(privileged)
        self._obs["critic"].copy_(critic)
        return self._obs
