"""Each reward term against a hand computation on constructed states (numbers worked out by hand in the comments)."""

import math
from pathlib import Path
from types import SimpleNamespace as ns

import pytest
import torch

from tests.conf import group
from envs import observations as O
from envs import rewards as R

ROOT = Path(__file__).resolve().parents[1]


def t(*rows):
    return torch.tensor(rows, dtype=torch.float32)


def env(**fields):
    """A stand-in for the env a term reads (only the attributes it reads), with the default reward recipe's
    settings (conf/env/rewards/) as reward_cfg."""
    rewards = group("env/default").rewards
    settings = {k: rewards[k] for k in ("goal_tracking_normalized", "clearance_above_level", "collision_threshold",
                                        "stumble_ratio")}
    return ns(**{"reward_cfg": ns(**{**settings, **fields.pop("reward_cfg", {})}), **fields})


def st(**fields):
    """A stand-in for the step's state (envs.task_terms.StepState): only the fields a term reads."""
    return ns(**fields)


def test_goal_tracking_projects_and_caps():
    # goal straight ahead along +x: v = (0.5, 0.3) -> <v, d> = 0.5 < cmd 0.8
    # goal along +y, v = (0.5, 1.0) -> 1.0 capped at cmd 0.6 ; goal behind (-x), v = (0.4, 0) -> -0.4
    v = t([0.5, 0.3, 0.1], [0.5, 1.0, 0.0], [0.4, 0.0, 0.0])
    x = t([1.0, 1.0], [0.0, 0.0], [2.0, 0.0])
    p = t([3.0, 1.0], [0.0, 5.0], [0.0, 0.0])
    plain = {"goal_tracking_normalized": False}
    r = R.goal_tracking(env(v_cmd=t(0.8, 0.6, 0.5), reward_cfg=plain), st(lin_vel_w=v, pos=x, goal_xy=p))
    assert torch.allclose(r, t(0.5, 0.6, -0.4))
    # diagonal goal: d = (1,1)/sqrt2, v = (1, 0) -> 1/sqrt2
    assert R.goal_tracking(env(v_cmd=t(5.0), reward_cfg=plain),
                           st(lin_vel_w=t([1.0, 0.0, 0.0]), pos=t([0.0, 0.0]), goal_xy=t([2.0, 2.0]))).item() == \
        pytest.approx(1 / math.sqrt(2), rel=1e-6)


def test_clearance_counts_feet_in_contact_on_edges():
    contact = torch.tensor([[True, True, False, True], [False, False, False, False]])
    edge = torch.tensor([[True, False, True, True], [True, True, True, True]])
    e = env(sampler=ns(on_edge=lambda xy: edge), sim=ns(foot_pos=torch.zeros(2, 4, 3)),
            terrain_levels=torch.tensor([4, 4]))                       # above clearance_above_level = 3
    assert torch.equal(R.clearance(e, st(contact=contact)), t(2.0, 0.0))
    e.terrain_levels = torch.tensor([3, 4])                            # EP: off on the first levels
    assert torch.equal(R.clearance(e, st(contact=contact)), t(0.0, 0.0))


def test_yaw_tracking_wraps():
    # error 0.5 -> exp(-0.5); yaw 3.0 vs target -3.0: error wraps to 2pi - 6 = 0.2832
    r = R.yaw_tracking(env(), st(yaw=t(0.0, 3.0), target_yaw=t(0.5, -3.0)))
    assert torch.allclose(r, t(math.exp(-0.5), math.exp(-(2 * math.pi - 6.0))), atol=1e-6)


def test_velocity_terms():
    assert torch.allclose(R.lin_vel_z(env(), st(lin_vel_b=t([1.0, 2.0, -0.5]))), t(0.25))
    assert torch.allclose(R.ang_vel_xy(env(), st(ang_vel_b=t([1.0, -2.0, 7.0]))), t(5.0))


def test_action_rate_is_a_norm():
    a, b = torch.zeros(1, 12), torch.zeros(1, 12)
    a[0, 0], a[0, 5] = 3.0, 4.0
    assert torch.allclose(R.action_rate(env(actions=a, last_actions=b), st()), t(5.0))


def test_joint_terms():
    q0 = torch.zeros(12)
    q = torch.zeros(1, 12)
    q[0, 0], q[0, 1], q[0, 3] = 0.2, 1.0, -0.3      # hips are 0, 3, 6, 9
    hips = torch.tensor([0, 3, 6, 9])
    e = env(sim=ns(joint_pos=q), q0=q0, hip_idx=hips)
    assert R.hip_position(e, st()).item() == pytest.approx(0.04 + 0.09)
    assert R.joint_cosmetic(e, st()).item() == pytest.approx(0.04 + 1.0 + 0.09)
    qd, qd_prev = torch.zeros(1, 12), torch.zeros(1, 12)
    qd[0, 2] = 0.1                                    # (0.1 / 0.02)^2 = 25
    assert R.joint_acceleration(env(sim=ns(joint_vel=qd), last_joint_vel=qd_prev, dt=0.02), st()).item() == \
        pytest.approx(25.0)


def test_torque_terms():
    tau, prev = torch.zeros(1, 12), torch.zeros(1, 12)
    tau[0, :2] = torch.tensor([3.0, -4.0])
    prev[0, 0] = 1.0
    e = env(sim=ns(torques=tau), last_torques=prev)
    assert R.torque_penalty(e, st()).item() == pytest.approx(25.0)
    assert R.torque_change(e, st()).item() == pytest.approx(4.0 + 16.0)


def test_orientation_from_quaternion():
    # upright: gravity (0, 0, -1) in the base -> 0. Rolled by 0.3 rad about x: g_b = (0, -sin .3, -cos .3) -> sin^2 .3
    up = t([0.0, 0.0, 0.0, 1.0])
    rolled = t([math.sin(0.15), 0.0, 0.0, math.cos(0.15)])
    g = O.projected_gravity(torch.cat([up, rolled]))
    assert torch.allclose(g[1], t(0.0, -math.sin(0.3), -math.cos(0.3)), atol=1e-6)
    assert torch.allclose(R.orientation(env(), st(gravity_b=g)), t(0.0, math.sin(0.3) ** 2), atol=1e-6)
    roll, pitch, yaw = O.euler_xyz(rolled)
    assert roll.item() == pytest.approx(0.3, abs=1e-6) and abs(pitch.item()) < 1e-6


def test_collision_and_stumble():
    f = torch.zeros(2, 3, 3)
    f[0, 0] = torch.tensor([0.0, 0.0, 0.05])          # below 0.1 N
    f[0, 1] = torch.tensor([0.2, 0.0, 0.0])
    f[1, :, 2] = 1.0
    assert torch.equal(R.collision(env(sim=ns(body_contact_force=f), reward_cfg={"collision_threshold": 0.1}), st()),
                       t(1.0, 3.0))
    feet = torch.zeros(2, 4, 3)
    feet[0, 2] = torch.tensor([5.0, 0.0, 1.0])        # 5 > 4 * 1: stumble
    feet[1, 1] = torch.tensor([3.0, 0.0, 1.0])        # 3 < 4: no
    assert torch.equal(R.feet_stumble(env(reward_cfg={"stumble_ratio": 4.0}), st(foot_force=feet)), t(1.0, 0.0))


def test_weights_times_dt_and_positive_clip():
    scales = group("env/default", ["rewards=paper"]).rewards.scales
    raw = {"goal_tracking": t(0.5, 0.0), "torque_penalty": t(100.0, 100.0), "collision": t(9.0, 9.0)}
    w = R.weighted_terms(raw, scales, 0.02)
    assert "collision" not in w                       # weight 0 by default: off
    assert torch.allclose(w["goal_tracking"], t(1.5 * 0.02 * 0.5, 0.0))
    assert torch.allclose(w["torque_penalty"], t(-1e-5 * 0.02 * 100.0, -1e-5 * 0.02 * 100.0))
    tot = R.total(w, True, 2, "cpu")
    assert torch.allclose(tot, t(0.015 - 2e-5, 0.0))  # second env negative -> clipped at 0
    assert R.total(w, False, 2, "cpu")[1].item() == pytest.approx(-2e-5)


def test_paper_weights_in_config():
    s = group("env/default", ["rewards=paper"]).rewards.scales
    paper = {"goal_tracking": 1.5, "clearance": -1.0, "yaw_tracking": 0.5, "lin_vel_z": -1.0, "ang_vel_xy": -0.05,
             "action_rate": -0.1, "hip_position": -0.5, "joint_acceleration": -2.5e-7, "joint_cosmetic": -0.04,
             "torque_change": -1e-7, "torque_penalty": -1e-5, "orientation": -1.0}
    for k, v in paper.items():
        assert float(s[k]) == pytest.approx(v)
    assert set(R.TERMS) == set(s.keys())
