"""ParkourEnv on CPU with a handful of robots of different ξ on a small terrain grid: obs groups, privileged contents,
waypoints, resets of a subset, extras, episode statistics, in-place morphology change, no NaN."""


import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from envs.config import compose as compose_config
from tests.conf import group
from envs import morphology as M
from envs import observations as O
from envs import rewards as R
from envs import terrain as T
from envs.episodes import STAT_KEYS, episode_values
from envs.parkour_env import ParkourEnv, _switch, assign_tiles, initial_xi, temporal_xi
from envs.sim_build import base_quat_xyzw

N = 6


def compose(task="parkour", dr="spatial", **env_over):
    """The pretraining job's config, as parkour.pretrain composes it, on a small terrain."""
    cfg = compose_config("pretrain", [f"task={task}", f"dr={dr}", "seed=0", f"env.num_envs={N}",
                                      "env.terrain.num_rows=3", "env.terrain.num_cols=2", "env.terrain.border=1.0"])
    OmegaConf.set_struct(cfg, False)
    cfg.env = OmegaConf.merge(cfg.env, env_over)
    return cfg


@pytest.fixture(scope="module")
def env():
    return ParkourEnv(compose(), "cpu")


def test_obs_groups_and_privileged_contents(env):
    obs = env.get_observations()
    H = int(env.cfg.env.observations.history_len)
    n_scan = env.scan_points.shape[0]
    dp = O.PROPRIO_DIM * (1 + H) + n_scan
    assert obs["policy"].shape == (N, dp)
    assert obs["critic"].shape == (N, dp + O.EXPLICIT_PRIV_DIM + O.PRIV_DIM)
    assert torch.equal(obs["critic"][:, :dp], obs["policy"])
    assert torch.equal(obs["critic"][:, dp:], obs["privileged"])              # the actor's [policy, privileged]
    e = obs["critic"][:, dp + O.EXPLICIT_PRIV_DIM:]
    s = env.sim
    # e_t = [added mass, CoM (3), xi - 1 (4), friction, motor strength - 1 (12)] with unit scales
    assert torch.allclose(e[:, 0], s.added_mass)
    assert torch.allclose(e[:, 1:4], s.com_offset)
    assert torch.allclose(e[:, 4:8], env.xi - 1.0)
    assert torch.allclose(e[:, 8], s.friction)
    assert torch.allclose(e[:, 9:21], s.motor_strength - 1.0)
    assert len({tuple(np.round(x, 4)) for x in env.xi.numpy()}) == N          # spatial DR: all different
    eta = OmegaConf.to_container(env.cfg.morphology.eta)                   # the paper's PD correction reaches the sim
    assert np.allclose(s.pd_scale.numpy(), M.pd_gain_scale(env.xi.numpy().astype(np.float64), eta), atol=1e-5)
    lo, hi = env.cfg.dr.physical.friction
    assert torch.all((s.friction >= lo) & (s.friction <= hi)) and s.friction.std() > 0
    # fresh tensors: a later step must not change what was returned before
    before = obs["policy"].clone()
    env.step(torch.zeros(N, 12))
    assert torch.equal(obs["policy"], before)


def test_steps_without_nan_and_extras(env):
    for _ in range(10):
        obs, rew, dones, extras = env.step(torch.randn(N, 12, generator=torch.Generator().manual_seed(1)))
        for v in obs.values():
            assert torch.isfinite(v).all()
        assert torch.isfinite(rew).all() and rew.shape == (N,) and dones.dtype == torch.bool
        assert extras["time_outs"].shape == (N,) and extras["time_outs"].dtype == torch.bool
        assert "log" in extras
    assert (rew >= 0).all()                                                    # only_positive_rewards (EP)


def test_reset_touches_only_reset_worlds_and_logs(env):
    env.reset()
    for _ in range(5):
        env.step(torch.zeros(N, 12))
    env.reset_eval_stats()
    pos_before = env.sim.base_pos.clone()
    len_before = env.episode_length_buf.clone()
    env.episode_length_buf[0] = env.max_episode_length - 1                   # world 0 times out on this step
    _, _, dones, extras = env.step(torch.zeros(N, 12))
    assert dones.tolist() == [True] + [False] * (N - 1)
    assert extras["time_outs"].tolist() == [True] + [False] * (N - 1)
    assert env.episode_length_buf[0] == 0
    assert torch.equal(env.episode_length_buf[1:], len_before[1:] + 1)
    # world 0 is back at its spawn point; the others moved on from where they were (one 20 ms step)
    assert torch.allclose(env.sim.base_pos[0], env.env_spawn[0])
    yaw_sum = env.episode_sums["yaw_tracking"]                              # > 0 every step (exp of an error)
    assert yaw_sum[0] == 0 and torch.all(yaw_sum[1:] > 0)                    # the others' episodes go on
    h = env.history
    assert torch.equal(h[0, 0], h[0, -1]) and not torch.equal(h[1, 0], h[1, -1])  # only world 0's history refilled
    assert (env.sim.base_pos[1:] - pos_before[1:]).norm(dim=-1).max() < 0.1
    log = extras["log"]
    for k in env.episode_sums:                                                # mean over the envs done this step
        assert log["rew_" + k].shape == () and torch.isfinite(log["rew_" + k])
    assert {"terrain_level", "goal_fraction", "fell"} <= set(log) and log["episodes_done"] == 1 and log["fell"] == 0
    st = env.episode_stats()
    assert st["episodes"].tolist() == [1] + [0] * (N - 1)
    assert st["length"][0] == env.max_episode_length and st["fell"][0] == 0
    assert set(STAT_KEYS) <= set(st)


def test_waypoint_reached_advances_goal(env):
    env.reset()
    g0 = env.env_goals[1, 0]
    ids = torch.tensor([1])
    z = env.sampler.heights(g0[None], worlds=ids) + env.sim.stand_height[1] + 0.02
    env.sim.reset(ids, torch.cat([g0, z])[None], torch.zeros(1), env.q0[None])  # stand on the first waypoint
    env.step(torch.zeros(N, 12))
    assert env.goal_idx[1] == 1 and env.goal_idx[2] == 0
    # the goal direction now points at waypoint 1: target yaw = heading from the base to it
    obs = env.get_observations()["policy"]
    rel = env.env_goals[1, 1] - env.sim.base_pos[1, :2]
    _, _, yaw = O.euler_xyz(env.sim.base_quat[1:2])
    expect = R.wrap_angle(yaw - torch.atan2(rel[1], rel[0]))
    assert obs[1, O.YAW_SLICE.start].item() == pytest.approx(expect.item(), abs=1e-4)


def test_fall_below_terrain_terminates(env):
    env.reset()
    env.reset_eval_stats()
    ids = torch.tensor([2])
    xy = env.env_spawn[2, :2]
    env.sim.reset(ids, torch.tensor([[xy[0], xy[1], -0.6]]), torch.zeros(1), env.q0[None])
    _, _, dones, extras = env.step(torch.zeros(N, 12))
    assert dones[2] and not extras["time_outs"][2]
    assert env.episode_stats()["fell"][2] == 1


def test_set_morphology_in_place(env):
    xi = torch.tensor([0.7, 1.3, 1.2, 0.8])
    obs = env.set_morphology(xi)
    assert torch.allclose(env.xi, xi.expand(N, 4))
    dp = obs["policy"].shape[1] + O.EXPLICIT_PRIV_DIM
    assert torch.allclose(obs["critic"][:, dp + 4: dp + 8], (xi - 1).expand(N, 4))
    for _ in range(5):
        obs, *_ = env.step(torch.zeros(N, 12))
    assert torch.isfinite(obs["critic"]).all()
    # one world back to nominal: the others keep theirs
    env.set_morphology(np.ones(4), env_ids=[3])
    assert torch.allclose(env.xi[3], torch.ones(4)) and torch.allclose(env.xi[4], xi)


def test_morphology_modes():
    rng = np.random.default_rng(0)
    assert np.allclose(initial_xi(compose(dr="none"), 4, rng), 1.0)
    sp = initial_xi(compose(dr="spatial"), 64, rng)
    assert sp.min() >= 0.6 and sp.max() <= 1.4 and sp.std(axis=0).min() > 0.1
    fixed = compose(dr="spatial")
    fixed.morphology.xi = [0.8, 0.9, 1.1, 1.2]
    assert np.allclose(initial_xi(fixed, 3, rng), [[0.8, 0.9, 1.1, 1.2]] * 3)
    grid = temporal_xi(compose(dr="temporal").dr)
    assert grid.shape == (81, 4) and np.allclose(grid[:, 0], grid[:, 2]) and np.allclose(grid[:, 1], grid[:, 3])
    assert np.allclose(initial_xi(compose(dr="temporal"), 2, rng), grid[[0, 0]])


def test_corners_and_centre_of_xi_space_random_actions_no_nan():
    """The 16 corners and the centre of ξ-space on parkour terrain, 10 s of random actions: finite obs/rewards."""
    lo, hi = group("morphology/default").bounds
    corners = np.array(np.meshgrid(*[[lo, hi]] * 4, indexing="ij")).reshape(4, -1).T
    xis = np.vstack([corners, np.full((1, 4), (lo + hi) / 2)])
    cfg = compose(num_envs=len(xis))
    e = ParkourEnv(cfg, "cpu")
    e.set_morphology(xis)
    assert torch.allclose(e.xi, torch.as_tensor(xis, dtype=torch.float32))
    g = torch.Generator().manual_seed(0)
    for _ in range(int(10.0 / e.dt)):
        obs, rew, dones, _ = e.step(torch.randn(len(xis), 12, generator=g))
        assert torch.isfinite(obs["critic"]).all() and torch.isfinite(rew).all()
    assert torch.isfinite(e.sim.base_pos).all()


def test_last_waypoint_is_a_time_out_and_promotes(env):
    env.terrain_levels[1] = 0
    env.reset()
    env.reset_eval_stats()
    G = env.num_goals
    last = env.env_goals[1, G - 1]
    z = env.sampler.heights(last[None], worlds=[1]) + env.sim.stand_height[1] + 0.02
    env.sim.reset(torch.tensor([1]), torch.cat([last, z])[None], torch.zeros(1), env.q0[None])
    env.goal_idx[1] = G - 1
    _, _, dones, extras = env.step(torch.zeros(N, 12))
    assert dones[1] and extras["time_outs"][1]
    assert env.terrain_levels[1] == 1                                            # EP curriculum: promoted
    st = env.episode_stats()
    assert st["goals_reached"][1] == G and st["fell"][1] == 0
    # teleported past every obstacle of its tile: all count as cleared, none of the un-run worlds' do
    assert st["obstacles_cleared"][1] == env.terrain.obstacle_value.shape[2]


def test_an_obstacle_is_cleared_once_the_hind_hips_are_past_its_far_edge(env):
    """A robot whose trunk centre is over a hurdle's far edge still straddles it: not cleared until its hind hips
    (the template's rear hip offset behind the centre) are past the edge."""
    lv, col = env.terrain_levels[0], env.terrain_cols[0]
    edge = float(env.tile_obs_end[lv, col, 0])
    saved = env.max_x.clone()
    try:
        cleared = []
        for x in (edge + 0.5 * env.clear_behind, edge + env.clear_behind + 0.01):
            env.max_x[0] = x
            cleared.append(float(episode_values(env, torch.zeros(N, dtype=torch.bool))["obstacles_cleared"][0]))
    finally:
        env.max_x.copy_(saved)
    assert env.clear_behind > 0.1 and cleared == [0.0, 1.0]


def test_tile_assignment():
    cur = compose().env.curriculum
    lv, col = assign_tiles(4, 3, 2, OmegaConf.merge(cur, {"enabled": False}), None, "cpu")
    assert lv.tolist() == [0, 1, 2, 0] and col.tolist() == [0, 0, 0, 1]     # evaluation: the whole ladder first
    lv, col = assign_tiles(400, 10, 4, cur, torch.Generator().manual_seed(0), "cpu")
    assert lv.max() == cur.max_init_level and lv.min() == 0 and col.tolist()[:5] == [0, 1, 2, 3, 0]


def _buffers(e):
    out = {k: v.data_ptr() for k, v in vars(e).items() if torch.is_tensor(v)}
    for name in ("episode_sums", "_stats_first", "_stats_sum", "_obs"):
        out.update({f"{name}.{k}": v.data_ptr() for k, v in getattr(e, name).items()})
    for k in ("base_pos", "base_quat", "joint_pos", "joint_vel", "torques", "foot_pos", "foot_contact_force", "xi",
              "friction", "added_mass", "com_offset", "motor_strength"):
        out["sim." + k] = getattr(e.sim, k).data_ptr()
    return out


def test_step_updates_buffers_in_place(env):
    """On CUDA the post-physics and observation phases are replayed graphs: they must never rebind a buffer."""
    before = _buffers(env)
    env.episode_length_buf = torch.randint(0, env.max_episode_length, (N,))   # as rsl-rl's init_at_random_ep_len
    env.episode_length_buf[0] = env.max_episode_length - 1
    for _ in range(3):
        env.step(torch.randn(N, 12))
    env.set_morphology(env.xi.clone())
    env.reset_eval_stats()
    assert _buffers(env) == before


def test_diverged_world_is_quarantined_and_reset(env):
    """A world whose physics blows up (NaN, or an absurd speed) ends as a fall with zero reward and is reset; nothing
    non-finite reaches the observations, rewards or the height-scan indices (NaN.long() would index out of range)."""
    sim_step = env.sim.step

    def exploding_step(q):
        sim_step(q)
        env.sim.base_pos[1] = float("nan")
        env.sim.joint_vel[1, 4] = float("inf")
        env.sim.base_lin_vel[3] = 1e4          # finite but diverged

    env.sim.step = exploding_step
    try:
        obs, rew, dones, extras = env.step(torch.zeros(N, 12))
    finally:
        env.sim.step = sim_step
    assert all(torch.isfinite(v).all() for v in obs.values())
    assert torch.isfinite(rew).all() and rew[1] == 0.0 and rew[3] == 0.0
    assert dones[1] and dones[3] and not extras["time_outs"][1] and not extras["time_outs"][3]
    assert torch.isfinite(env.sim.base_pos).all() and torch.isfinite(env.sim.joint_vel).all()
    assert int(env.episode_length_buf[1]) == 0                                # reset this step
    assert extras["log"]["diverged"] * extras["log"]["episodes_done"] >= 2    # both counted in the log
    obs, rew, dones, _ = env.step(torch.zeros(N, 12))
    assert torch.isfinite(rew).all() and not dones[1]


def test_box_terrain_follows_the_curriculum(env):
    """Default physics is the box terrain: a robot moved to another tile gets that tile's boxes in the solver (and its
    height scan reads them), the other robots keep theirs."""
    assert env.box_terrain
    lay = env.sim.layout
    local = lay.terrain_boxes - lay.shape_start

    def solver_boxes():
        return env.sim.mujoco_arrays()["geom_pos"][:, local]

    before = solver_boxes()
    env.terrain_levels[1] = (env.terrain_levels[1] + 1) % env.terrain.num_rows
    mask = torch.zeros(N, dtype=torch.bool)
    mask[1] = True
    env._reset_mask(mask)
    lv, col = int(env.terrain_levels[1]), int(env.terrain_cols[1])
    want, _ = T.profile_boxes(torch.as_tensor(env.terrain.profile[lv, col], dtype=torch.float32)[None],
                              torch.as_tensor(env.terrain.profile_y[lv, col], dtype=torch.float32)[None],
                              env._box_floor)
    after = solver_boxes()
    np.testing.assert_allclose(after[1], want[0].numpy(), atol=1e-5)
    np.testing.assert_allclose(np.delete(after, 1, 0), np.delete(before, 1, 0))
    assert torch.allclose(env.sampler.profile[1], torch.as_tensor(env.terrain.profile[lv, col], dtype=torch.float32),
                          equal_nan=True)


def test_graphed_box_write_matches_the_per_reset_write(env, monkeypatch):
    """With CUDA graphs (env.terrain.boxes_in_graph) resets leave the boxes to _write_all_terrain_boxes, which writes
    every world's; run here eagerly (_run patched): the moved robots get their new tiles' boxes, as the per-reset write
    gives them, the others keep theirs, and a direct call rewrites all of them from the current tiles."""
    lay = env.sim.layout
    local = lay.terrain_boxes - lay.shape_start

    def solver_boxes():
        a = env.sim.mujoco_arrays()
        return np.stack([a["geom_pos"][:, local], a["geom_size"][:, local]])        # (2, N, S, 3)

    writes, set_boxes = [], env.sim.set_terrain_boxes

    def spy(ids, *boxes):
        writes.append(len(ids))
        set_boxes(ids, *boxes)

    monkeypatch.setattr(env.sim, "set_terrain_boxes", spy)
    moved = [0, 3]
    mask = torch.zeros(N, dtype=torch.bool)
    mask[moved] = True
    env._reset_mask(mask)                                                           # CPU: the reset worlds, eagerly
    monkeypatch.setattr(env, "_use_graphs", True)
    monkeypatch.setattr(env, "_run", lambda name, fn: fn())
    monkeypatch.setattr(env, "_boxes_in_graph", False)
    env._reset_mask(mask)                                                           # switched off: the same
    assert writes == [len(moved)] * 2
    monkeypatch.setattr(env, "_boxes_in_graph", True)
    before = solver_boxes()
    writes.clear()
    env.terrain_levels[moved] = (env.terrain_levels[moved] + 1) % env.terrain.num_rows
    env._reset_mask(mask)
    assert writes == [N]                                                            # all worlds, not the reset ones
    assert torch.isnan(env.sampler.profile[..., 2]).any()                          # padding boxes are covered too
    after = solver_boxes()
    per_reset = torch.stack(env._terrain_boxes(torch.tensor(moved))).numpy()        # the ids path: T.profile_boxes
    np.testing.assert_allclose(after[:, moved], per_reset, atol=1e-6)
    assert not np.allclose(after[:, moved], before[:, moved])                       # they did change tiles
    kept = [i for i in range(N) if i not in moved]
    np.testing.assert_allclose(after[:, kept], before[:, kept], atol=1e-6)
    set_boxes(env._arange, torch.zeros(N, len(local), 3), torch.full((N, len(local), 3), 0.01))  # clobber all
    env._write_all_terrain_boxes()
    np.testing.assert_allclose(solver_boxes(), after, atol=1e-6)


def _force_endings(env, t: int) -> None:
    """Every 7th step two worlds time out, one of them moved to a harder tile."""
    if t % 7 == 3:
        env.episode_length_buf[[t % N, (t + 2) % N]] = env.max_episode_length - 1
        env.terrain_levels[t % N] = (env.terrain_levels[t % N] + 1) % env.terrain.num_rows


def _assert_solver_boxes_are_tiles(env) -> None:
    """Every world's terrain boxes in the solver are those of its current tile."""
    lay = env.sim.layout
    local = lay.terrain_boxes - lay.shape_start
    a = env.sim.mujoco_arrays()
    want = [b.cpu().numpy() for b in env._terrain_boxes(torch.arange(N, device=env.device))]
    np.testing.assert_allclose(a["geom_pos"][:, local], want[0], atol=1e-5)
    np.testing.assert_allclose(a["geom_size"][:, local], want[1], atol=1e-5)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="the captured 'boxes' phase needs a GPU")
def test_graphed_box_write_on_cuda():
    """On a GPU the "boxes" phase is a replayed CUDA graph: the Warp launches of Newton's notify must be recorded in
    it, not lost. After a curriculum move and a replay, the solver's geoms are the moved worlds' new tiles."""
    env = ParkourEnv(compose(terrain={"boxes_in_graph": True}), "cuda:0")
    for _ in range(3):
        env.step(torch.zeros(N, env.num_actions, device=env.device))
    assert env._use_graphs and "boxes" in env._graphs                              # captured, no fallback
    moved = [1, 4]
    mask = torch.zeros(N, dtype=torch.bool, device=env.device)
    mask[moved] = True
    env.terrain_levels[moved] = (env.terrain_levels[moved] + 1) % env.terrain.num_rows
    env._reset_mask(mask)
    torch.cuda.synchronize()
    _assert_solver_boxes_are_tiles(env)


def _reset_paths_in_lockstep(device: str, steps: int = 30):
    """Two envs alike but for env.reset_in_graph, stepped with the same random actions, some worlds timed out on
    purpose and some moved to other tiles. The masked reset of every done world (no host sync, a graph on CUDA) must
    give what the per-index reset gives: state, observations, rewards, dones, logs and the solver's terrain boxes."""
    envs = [ParkourEnv(compose(reset_in_graph=flag), device) for flag in (False, True)]
    gen = torch.Generator(device=device).manual_seed(3)
    lay = envs[0].sim.layout
    local = lay.terrain_boxes - lay.shape_start
    ended = 0
    for t in range(steps):
        a = 2.0 * torch.randn(N, envs[0].num_actions, device=device, generator=gen)
        outs = []
        for e in envs:
            _force_endings(e, t)
            outs.append(e.step(a))
        (o0, r0, d0, x0), (o1, r1, d1, x1) = outs
        assert torch.equal(d0, d1) and torch.equal(x0["time_outs"], x1["time_outs"])
        torch.testing.assert_close(r0, r1, atol=1e-5, rtol=1e-5)
        for k in o0.keys():
            torch.testing.assert_close(o0[k], o1[k], atol=1e-4, rtol=1e-4)
        if d0.any():
            ended += int(d0.sum())
            assert set(x0["log"]) == set(x1["log"]) and x1["log"]["episodes_done"] == d0.sum()
            for k in x0["log"]:
                torch.testing.assert_close(x0["log"][k], x1["log"][k], atol=1e-5, rtol=1e-5)
        else:
            assert x0["log"] == {} and x1["log"]["episodes_done"] == 0   # the graphed path logs every step
    assert ended >= 8                                        # the forced time-outs and the falls of random actions
    for name in ("base_pos", "base_quat", "joint_pos", "joint_vel", "foot_pos"):
        torch.testing.assert_close(getattr(envs[0].sim, name), getattr(envs[1].sim, name), atol=1e-4, rtol=1e-4)
    assert torch.equal(envs[0].terrain_levels, envs[1].terrain_levels)
    boxes = [e.sim.mujoco_arrays() for e in envs]
    for key in ("geom_pos", "geom_size"):
        np.testing.assert_allclose(boxes[0][key][:, local], boxes[1][key][:, local], atol=1e-5)
    return envs


def test_masked_reset_matches_the_per_index_reset():
    """env.reset_in_graph on the CPU (no graph: the same masked reset, run eagerly)."""
    _reset_paths_in_lockstep("cpu")


def test_reset_in_graph_auto_follows_the_graphs_and_rejects_other_values():
    """env.reset_in_graph defaults to auto: on where the env replays CUDA graphs, off on the CPU (where the masked
    reset would rewrite every world's boxes each step); true and false force it, anything else is an error."""
    assert group("env/default").reset_in_graph == "auto"
    assert _switch("auto", True, "k") is True and _switch("AUTO", False, "k") is False
    assert _switch(True, False, "k") is True and _switch(False, True, "k") is False
    for bad in ("yes", 1, None):
        with pytest.raises(ValueError, match="k must be true, false or auto"):
            _switch(bad, True, "k")


def _reset_worlds_start_at_spawn(device: str, steps: int = 30):
    """One env with env.reset_in_graph, stepped with random actions, some worlds timed out on purpose and some moved
    to other tiles. After every step, each world done in it stands where its next episode begins: its spawn point on
    its (possibly new) tile, the spawn yaw and its standing pitch, the default joint pose, at rest; and every world's
    solver boxes are its current tile's. This checks the reset itself, not two simulations against each other, so it
    holds on a GPU too, whose contact solver need not give the last bits twice alike."""
    env = ParkourEnv(compose(reset_in_graph=True), device)
    gen = torch.Generator(device=device).manual_seed(3)
    ended = 0
    for t in range(steps):
        _force_endings(env, t)
        _, _, done, _ = env.step(2.0 * torch.randn(N, env.num_actions, device=device, generator=gen))
        if not done.any():
            continue
        ended += int(done.sum())
        sim = env.sim
        torch.testing.assert_close(sim.base_pos[done], env.env_spawn[done], atol=1e-5, rtol=0)
        want = base_quat_xyzw(env._spawn_yaw, sim.stand_pitch)[done]
        got = sim.base_quat[done]
        assert torch.allclose((got * want).sum(-1).abs(), torch.ones(len(got), device=device), atol=1e-5)
        torch.testing.assert_close(sim.joint_pos[done], env.q0.expand(N, -1)[done], atol=1e-5, rtol=0)
        assert float(sim.joint_vel[done].abs().max()) == 0.0
        _assert_solver_boxes_are_tiles(env)
    assert ended >= 8                                        # the forced time-outs and the falls of random actions
    return env


def test_masked_reset_puts_done_worlds_at_their_spawn():
    """The same check on the CPU (the masked reset, run eagerly)."""
    _reset_worlds_start_at_spawn("cpu")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="the captured 'reset' phase needs a GPU")
def test_captured_reset_puts_done_worlds_at_their_spawn_on_cuda():
    """On a GPU the "reset" phase is a replayed CUDA graph (no fallback: a host sync in it would fail the capture).
    The lockstep comparison with the per-index reset above is CPU only: on an H200 two envs' observations
    differed in 70 of 3960 elements, by up to 0.033, after 30 steps of random actions whose rewards and dones had
    matched; this checks what a replay must get right instead."""
    env = _reset_worlds_start_at_spawn("cuda:0")
    assert env._use_graphs and "reset" in env._graphs


def test_a_scheduled_morphology_switches_at_the_end_of_the_next_step_as_a_time_out(env):
    before = env.xi.clone()
    new = np.array([0.7, 1.2, 1.3, 0.8])
    seconds = []
    env.schedule_morphology(new, seconds.append)
    assert torch.equal(env.xi, before)                      # nothing happens before the step
    _, _, dones, extras = env.step(torch.zeros(N, env.num_actions))
    assert np.allclose(env.xi.cpu().numpy(), new[None].repeat(N, 0))
    assert bool(dones.all()) and bool(extras["time_outs"].all())  # bootstrapped, not terminal
    assert len(seconds) == 1 and seconds[0] > 0
    _, _, dones, extras = env.step(torch.zeros(N, env.num_actions))
    assert not bool(extras["time_outs"].all()) and len(seconds) == 1  # once only
    env.set_morphology(before)


def test_every_attribute_is_declared_and_set_at_construction(env):
    """The env's state is what its class body declares, all of it set by __init__: stepping, resets, morphology
    changes, curriculum state and snapshots create no attribute (of the env or of its simulator) later."""
    declared = set(ParkourEnv.__annotations__)
    assert set(vars(env)) == declared
    sim_attrs = set(vars(env.sim))
    xi = env.xi.clone()
    env.step(torch.zeros(N, env.num_actions))
    env.set_morphology(xi)
    env.restore(env.snapshot())
    env.load_curriculum_state(env.curriculum_state())
    env.resample_morphology([0])
    env.episode_length_buf[:] = env.max_episode_length - 1         # every episode ends: bookkeeping of all of them
    env.step(torch.zeros(N, env.num_actions))
    env.sim.set_terrain_boxes([1], *env._terrain_boxes(torch.tensor([1])))
    assert set(vars(env)) == declared and set(vars(env.sim)) == sim_attrs
    env.set_morphology(xi)
