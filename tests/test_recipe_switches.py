"""Each switch of the training recipe (conf/env/rewards/, conf/env/default.yaml) changes what it says it changes.

The reward recipe (Extreme Parkour's by default, the paper's table by env/rewards=paper), the goal-tracking
normalisation, the per-tile-type term scales, the parked-robot detection and its logs, the curriculum's column
change, and a checkpoint trained on another actor input loading under today's defaults.
"""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch
from omegaconf import OmegaConf

from envs import config as envs_config
from envs import rewards as R
from envs import terrain as T
from envs.parkour_env import ParkourEnv
from envs.task_terms import read_state
from parkour.checkpoints import adopt_checkpoint_layout
from parkour.runner import build_runner
from tests.conf import group
from tests.test_parkour_env import compose

N = 6


def test_goal_tracking_normalized_divides_by_the_command():
    v = torch.tensor([[0.4, 0.0, 0.0], [1.0, 0.0, 0.0], [-0.2, 0.0, 0.0]])
    xy, goal = torch.zeros(3, 2), torch.tensor([[1.0, 0.0]] * 3)
    cmd = torch.tensor([0.8, 0.5, 0.5])
    state = SimpleNamespace(lin_vel_w=v, pos=xy, goal_xy=goal)
    for normalized, expected in ((False, [0.4, 0.5, -0.2]), (True, [0.5, 1.0, -0.4])):
        env = SimpleNamespace(v_cmd=cmd, reward_cfg=SimpleNamespace(goal_tracking_normalized=normalized))
        assert torch.allclose(R.goal_tracking(env, state), torch.tensor(expected))


def test_reward_recipes():
    ep, paper = group("env/default").rewards, group("env/default", ["rewards=paper"]).rewards
    assert (ep.scales.collision, ep.scales.feet_stumble, ep.goal_tracking_normalized) == (-10.0, -1.0, True)
    assert OmegaConf.to_container(ep.obstacle_tile_scale) == {"orientation": 0.0, "lin_vel_z": 0.5}
    assert (paper.scales.collision, paper.scales.feet_stumble, paper.goal_tracking_normalized) == (0.0, 0.0, False)
    assert not paper.obstacle_tile_scale
    shared = set(R.TERMS) - {"collision", "feet_stumble"}
    assert all(ep.scales[k] == paper.scales[k] for k in shared)


@pytest.fixture(scope="module")
def pair():
    """The same robots on the same flat + obstacle tiles, one env with obstacle_tile_scale, one without."""
    over = {"terrain": {"num_cols": 10}, "rewards": {"scales": {"collision": 0.0}}}   # 10 columns: one flat
    cfg = compose(**over)
    envs = []
    for scale in ({"orientation": 0.0, "lin_vel_z": 0.5}, {}):
        c = OmegaConf.merge(cfg, {"env": {"rewards": {"obstacle_tile_scale": None}}})
        c.env.rewards.obstacle_tile_scale = scale
        e = ParkourEnv(c, "cpu")
        flat = int((e.tile_type[0] == T.TYPE_ID["flat"]).nonzero()[0])
        e.load_curriculum_state({"terrain_levels": torch.zeros(N, dtype=torch.long),
                                 "terrain_cols": torch.tensor([0, 3, 5, 7, flat, flat])})
        envs.append(e)
    return envs


def test_obstacle_tile_scale_scales_terms_off_the_flat_tiles(pair):
    scaled, plain = pair
    flat = scaled.tile_type[0, scaled.terrain_cols] == T.TYPE_ID["flat"]
    assert flat.any() and (~flat).any()
    torch.manual_seed(0)
    a = torch.randn(N, 12) * 0.5
    for e in pair:
        e.step(a)
    ws, wp = (R.compute(e, read_state(e))[1] for e in pair)
    assert (wp["orientation"][~flat] != 0).all()                             # every robot tilts a little
    assert (ws["orientation"][~flat] == 0).all()
    assert torch.allclose(ws["orientation"][flat], wp["orientation"][flat])
    assert torch.allclose(ws["lin_vel_z"][~flat], 0.5 * wp["lin_vel_z"][~flat])
    assert torch.allclose(ws["goal_tracking"], wp["goal_tracking"])


def test_an_unknown_term_in_obstacle_tile_scale_is_refused():
    cfg = compose()
    cfg.env.rewards.obstacle_tile_scale = {"orientaton": 0.0}
    with pytest.raises(ValueError, match="orientaton"):
        ParkourEnv(cfg, "cpu")


def test_a_robot_that_stops_is_parked_one_that_moves_is_not():
    cfg = compose(parked={"seconds": 0.1, "min_progress": 0.2})             # 5 policy steps
    env = ParkourEnv(cfg, "cpu")
    env.reset()
    zero = torch.zeros(N, 12)
    for _ in range(3):
        env.step(zero)
    assert not env._parked.any()                                             # not stalled for long enough yet
    for _ in range(3):
        env.max_x[0] += 0.25                                                 # robot 0 keeps making progress
        env.step(zero)
    assert not env._parked[0] and env._parked[1:].all()
    # robot 1's episode ends parked: counted so, logged (with the step's parked robots per tile type), and its
    # next episode starts unparked
    parked, lv = env._parked.clone(), env.terrain_levels.clone()
    kind = env.tile_type[lv, env.terrain_cols]
    env.max_x[0] += 0.25
    env.episode_length_buf[1] = env.max_episode_length - 1
    _, _, _, extras = env.step(zero)
    log = extras["log"]
    assert env.episode_stats()["parked"][1] == 1 and not env._parked[1]
    assert log["parked_end"].item() == 1.0 and log["parked"].item() == pytest.approx((N - 1) / N)
    for t in env.log_types:
        on = kind == T.TYPE_ID[t]
        assert log[f"parked/{t}"].item() == pytest.approx(parked[on].float().mean().item())
        assert log[f"level/{t}"].item() == pytest.approx(lv[on].float().mean().item())


@pytest.mark.parametrize("p", [0.0, 1.0])
def test_change_column_moves_robots_to_other_columns_at_episode_ends(p):
    cfg = compose(terrain={"num_cols": 5}, curriculum={"change_column": p})
    env = ParkourEnv(cfg, "cpu")
    env.reset()
    before = env.terrain_cols.clone()
    for _ in range(4):
        env.episode_length_buf[:] = env.max_episode_length - 1               # everyone times out, again and again
        env.step(torch.zeros(N, 12))
    moved = int((env.terrain_cols != before).sum())
    assert moved == 0 if p == 0.0 else moved > 0


def test_a_checkpoint_keeps_the_actor_inputs_it_was_trained_on():
    cfg = envs_config.compose("evaluate", ["checkpoint=x"])
    assert list(cfg.runner.obs_groups.actor) == ["policy", "privileged"]
    old = {"infos": {"obs_groups": {"actor": ["policy"], "critic": ["critic"]}}}
    adopted = adopt_checkpoint_layout(cfg, old)
    assert list(adopted.runner.obs_groups.actor) == ["policy"]
    assert list(cfg.runner.obs_groups.actor) == ["policy", "privileged"]           # the caller's cfg is untouched
    same = {"infos": {"obs_groups": OmegaConf.to_container(cfg.runner.obs_groups)}}
    assert adopt_checkpoint_layout(cfg, same) is cfg


def test_a_checkpoint_keeps_the_network_widths_it_was_trained_with():
    # experiment=smoke's small networks against a checkpoint of other widths (e.g. the shipped generalist's)
    cfg = envs_config.compose("evaluate", ["checkpoint=x", "experiment=smoke"])
    assert list(cfg.algo.actor.hidden_dims) == [32, 32]
    mlp = lambda *w: {f"mlp.{2 * i}.weight": torch.zeros(o, n) for i, (n, o) in enumerate(zip(w, w[1:]))}  # noqa: E731
    ckpt = {"actor_state_dict": {**mlp(10, 64, 48, 12), "obs_normalizer._mean": torch.zeros(1, 10)},
            "critic_state_dict": mlp(20, 32, 32, 1)}
    adopted = adopt_checkpoint_layout(cfg, ckpt)
    assert list(adopted.algo.actor.hidden_dims) == [64, 48] and list(adopted.algo.critic.hidden_dims) == [32, 32]
    assert list(cfg.algo.actor.hidden_dims) == [32, 32]                             # the caller's cfg is untouched


def test_the_actor_reads_the_groups_runner_obs_groups_names():
    """runner.obs_groups.actor: [policy, privileged] (the paper's s_t, default) feeds e'_t and e_t to the actor,
    [policy] only proprioception, scan and history; the critic reads [critic] either way."""
    cfg = envs_config.compose("pretrain", ["experiment=smoke", f"env.num_envs={N}"])
    env = ParkourEnv(cfg, "cpu")
    obs = env.get_observations()
    sizes = {}
    for actor in (["policy", "privileged"], ["policy"]):
        c = OmegaConf.merge(cfg, {"runner": {"obs_groups": {"actor": actor}}})
        runner = build_runner(env, c, None)
        first = next(m for m in runner.alg.actor.modules() if isinstance(m, torch.nn.Linear))
        sizes[tuple(actor)] = first.in_features
        assert runner.meta["obs_groups"]["actor"] == actor
    assert sizes[("policy",)] == obs["policy"].shape[-1]
    assert sizes[("policy", "privileged")] == obs["policy"].shape[-1] + obs["privileged"].shape[-1]


def base_height(env, st):
    """(z_base - 0.3)^2: the trunk's height off 0.3 m (docs/extending.md's example of a new reward term)."""
    return (st.pos[:, 2] - 0.3).square()


def test_a_new_reward_term_is_one_function_and_one_weight(monkeypatch):
    monkeypatch.setitem(R.TERMS, "base_height", base_height)
    with pytest.raises(ValueError, match=r"no weight for the reward term\(s\) \['base_height'\]"):
        ParkourEnv(compose(), "cpu")                                          # the function alone: refused
    with pytest.raises(ValueError, match=r"unknown reward term\(s\) \['base_heigth'\]"):
        ParkourEnv(compose(rewards={"scales": {"base_height": -1.0, "base_heigth": -1.0}}), "cpu")  # a typo
    env = ParkourEnv(compose(rewards={"scales": {"base_height": -1.0}}), "cpu")
    assert env.reward_terms[-1] == "base_height"
    zero = torch.zeros(N, env.num_actions)
    env.step(zero)
    st = read_state(env)
    total, w = R.compute(env, st)
    assert torch.allclose(w["base_height"], -1.0 * env.dt * (st.pos[:, 2] - 0.3).square())
    assert (w["base_height"] < 0).all()
    assert torch.allclose(total, torch.stack(list(w.values())).sum(0).clamp(min=0.0))   # EP's only_positive
    env.reset_eval_stats()
    env.episode_length_buf[:] = env.max_episode_length - 1                   # every episode ends in this step
    _, _, _, extras = env.step(zero)
    assert extras["log"]["rew_base_height"].item() < 0                        # logged, and in the evaluation stats
    assert (env.episode_stats()["rew_base_height"] < 0).all()
