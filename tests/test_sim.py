"""QuadrupedSim on CPU: one simulation holding the 16 corners + the centre of ξ-space (17 robots), built once.

Every test starts from the same freshly reset state (``fresh`` fixture), so the order of the tests does not matter.
"""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from envs import morphology as morph
from envs.sim import QuadrupedSim
from tests.conf import group

CORNERS = np.array(list(itertools.product((0.6, 1.4), repeat=4)), dtype=float)
XI = np.vstack([CORNERS, np.ones((1, 4))])  # 17 robots: corners, then the centre
LOW, HIGH, CENTRE = 0, 15, 16  # rows of ξ = 0.6⁴, 1.4⁴, 1⁴
ETA = dict(group("morphology/default").eta)  # the PD correction of paper eq. (1), as the env passes it
KIN_TOL = 0.003  # [m] trunk height vs the kinematics of the measured joint angles (contact penetration ~1 mm)


@pytest.fixture(scope="module")
def sim():
    return QuadrupedSim(XI, cfg=group("sim/default"), device="cpu", eta=ETA)


def spawn(sim, ids):
    ids = torch.as_tensor(ids, dtype=torch.long)
    z = torch.tensor([morph.nominal_standing_height(x)[0] + 0.02 for x in sim.xi[ids].double().numpy()])
    pos = torch.zeros(len(ids), 3)
    pos[:, 2] = z
    sim.reset(ids, pos, torch.zeros(len(ids)), sim.default_joint_pos.expand(len(ids), -1))


@pytest.fixture
def fresh(sim):
    if not np.allclose(sim.xi.double().numpy(), XI, atol=1e-6):
        sim.set_morphology(XI)
    spawn(sim, range(sim.num_envs))
    return sim


def hold(sim, seconds):
    target = sim.default_joint_pos.expand(sim.num_envs, -1).clone()
    for _ in range(round(seconds / sim.policy_dt)):
        sim.step(target)


def height_from_joints(sim, k):
    return morph.nominal_standing_height(sim.xi[k].double().numpy(), sim.joint_pos[k].double().numpy())[0]


def test_graph_captured_on_cpu(sim):
    assert sim.graph_captured and sim.policy_dt == pytest.approx(0.02)


def test_standing_heights_order_with_legs_and_match_kinematics(fresh):
    sim = fresh
    hold(sim, 2.0)
    h = sim.base_pos[:, 2].double().numpy()
    assert h[LOW] < h[CENTRE] < h[HIGH]
    four_feet = (sim.foot_contact_force[..., 2] > 1.0).sum(dim=1).numpy() == 4
    assert four_feet[[LOW, CENTRE, HIGH]].all()
    # Kp = 40 sags the pose by 1-4 cm (the nominal height assumes rigid joints), so compare the trunk height with the
    # kinematics of the joint angles actually held; robots kneeling on a knee (not four feet down) are skipped.
    errors = {k: h[k] - height_from_joints(sim, k) for k in np.flatnonzero(four_feet)}
    assert len(errors) >= 12
    worst = max(abs(e) for e in errors.values())
    assert worst < KIN_TOL, errors
    # robots not on four feet rest on a trunk/thigh/calf box: the body contact sensor (feet excluded) sees it
    body = sim.body_contact_force.norm(dim=-1).max(dim=1).values.numpy()
    assert np.all(body[~four_feet] > 1.0) and np.all(body[[LOW, CENTRE, HIGH]] == 0.0), body
    nominal = np.array([morph.nominal_standing_height(x)[0] for x in XI])
    sag = nominal[[LOW, CENTRE, HIGH]] - h[[LOW, CENTRE, HIGH]]
    assert np.all((sag > 0) & (sag < 0.06)), sag


def test_contact_forces_carry_the_weight(fresh):
    sim = fresh
    hold(sim, 2.0)
    weight = morph.total_mass(XI[CENTRE]) * 9.81
    f = sim.foot_contact_force[CENTRE].double().numpy()
    assert f[:, 2].sum() == pytest.approx(weight, rel=0.03)
    assert np.allclose(sim.foot_pos[CENTRE, :, 2].numpy(), morph.template().foot_radius, atol=0.003)


def _merged_calf(urdf, leg):
    """Calf + foot (fixed joint) as one body, by hand from the URDF: mass, CoM z, Ixx, Izz about the merged CoM."""
    calf, foot = urdf.link_map[f"{leg}_calf"].inertial, urdf.link_map[f"{leg}_foot"].inertial
    zc, zf = calf.origin[2, 3], urdf.joint_map[f"{leg}_foot_joint"].origin[2, 3] + foot.origin[2, 3]
    m = calf.mass + foot.mass
    z = (calf.mass * zc + foot.mass * zf) / m
    ixx = calf.inertia[0, 0] + calf.mass * (zc - z) ** 2 + foot.inertia[0, 0] + foot.mass * (zf - z) ** 2
    return m, z, ixx, calf.inertia[2, 2] + foot.inertia[2, 2]


def check_solver_matches_urdf(sim, worlds):
    mj, lay = sim.mujoco_arrays(), sim.layout
    for w in worlds:
        xi = sim.xi[w].double().numpy()
        urdf = morph.scaled_urdf(xi, morph.PHYSICAL_LIMITS)
        for i, leg in enumerate(morph.LEGS):
            th, tb = urdf.link_map[f"{leg}_thigh"].inertial, lay.thigh[i]
            assert mj["body_mass"][w, tb] == pytest.approx(th.mass, rel=1e-5)
            assert mj["body_ipos"][w, tb, 2] == pytest.approx(th.origin[2, 3], abs=1e-6)
            assert np.sort(mj["body_inertia"][w, tb]) == pytest.approx(np.sort(np.diag(th.inertia)), rel=1e-4)
            m, z, ixx, izz = _merged_calf(urdf, leg)
            cb = lay.calf[i]
            assert mj["body_mass"][w, cb] == pytest.approx(m, rel=1e-5)
            assert mj["body_ipos"][w, cb, 2] == pytest.approx(z, abs=1e-6)
            assert np.sort(mj["body_inertia"][w, cb]) == pytest.approx(np.sort([ixx, ixx, izz]), rel=1e-4)
            knee = urdf.joint_map[f"{leg}_calf_joint"].origin[:3, 3]
            assert mj["body_pos"][w, cb] == pytest.approx(knee, abs=1e-6)
            for boxes, link in ((lay.thigh_boxes[i], "thigh"), (lay.calf_boxes[i], "calf")):
                col = urdf.link_map[f"{leg}_{link}"].collisions[0]
                sizes = [mj["geom_size"][w, s - lay.shape_start] for s in boxes]
                size = next(s for s in sizes if np.isfinite(s).all())  # the colliding box (MuJoCo skips visuals)
                assert size == pytest.approx(col.geometry.box.size / 2, abs=1e-6)
                pos = next(p for p in (mj["geom_pos"][w, s - lay.shape_start] for s in boxes) if np.isfinite(p).all())
                assert pos == pytest.approx(col.origin[:3, 3], abs=1e-6)
            foot = mj["geom_pos"][w, lay.foot_collider[i] - lay.shape_start]
            assert foot == pytest.approx(urdf.joint_map[f"{leg}_foot_joint"].origin[:3, 3], abs=1e-6)
        # derived constant: MuJoCo-Warp's subtree mass of the trunk = the whole robot, recomputed per world
        assert mj["body_subtreemass"][w, lay.trunk] == pytest.approx(morph.total_mass(xi), rel=1e-5)


def test_solver_sees_each_worlds_urdf_values(sim):
    check_solver_matches_urdf(sim, range(sim.num_envs))


def test_set_morphology_in_place_changes_standing_height(fresh):
    sim = fresh
    solver, model = sim.solver, sim.model
    hold(sim, 1.5)
    before = sim.base_pos[CENTRE, 2].item()
    sim.set_morphology(np.full(4, 1.3), env_ids=[CENTRE])
    assert sim.solver is solver and sim.model is model  # no rebuild
    check_solver_matches_urdf(sim, [CENTRE, LOW])
    spawn(sim, [CENTRE])
    hold(sim, 1.5)
    after = sim.base_pos[CENTRE, 2].item()
    expected_rise = morph.nominal_standing_height(np.full(4, 1.3))[0] - morph.nominal_standing_height(np.ones(4))[0]
    assert after - before > 0.5 * expected_rise
    assert after == pytest.approx(height_from_joints(sim, CENTRE), abs=KIN_TOL)


def test_reset_touches_only_reset_worlds(fresh):
    sim = fresh
    gen = torch.Generator().manual_seed(0)
    for _ in range(10):
        sim.step(sim.default_joint_pos + 0.25 * (2 * torch.rand(sim.num_envs, 12, generator=gen) - 1))
    jq = sim._jq().clone()
    jqd = sim._jqd().clone()
    views = {k: getattr(sim, k).clone() for k in ("base_pos", "base_lin_vel", "joint_pos", "joint_vel", "foot_pos")}
    ids = torch.tensor([2, 9])
    pos = torch.tensor([[1.0, -2.0, 0.5], [3.0, 4.0, 0.6]])
    yaw = torch.tensor([0.3, -1.0])
    q = sim.default_joint_pos + torch.tensor([0.05, -0.05, 0.1] * 4)
    sim.reset(ids, pos, yaw, q.expand(2, -1))
    keep = torch.ones(sim.num_envs, dtype=torch.bool)
    keep[ids] = False
    assert torch.equal(sim._jq()[keep], jq[keep]) and torch.equal(sim._jqd()[keep], jqd[keep])
    for k, v in views.items():
        assert torch.equal(getattr(sim, k)[keep], v[keep]), k
    assert torch.allclose(sim.base_pos[ids], pos)
    assert torch.allclose(sim.joint_pos[ids], q.expand(2, -1))
    assert torch.count_nonzero(sim.joint_vel[ids]) == 0 and torch.count_nonzero(sim.base_lin_vel[ids]) == 0
    x, y, z, w = sim.base_quat[ids].T
    assert torch.allclose(torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)), yaw, atol=1e-6)
    # forward kinematics was redone for the reset worlds: feet hang below the new base position
    assert torch.all(sim.foot_pos[ids, :, 2] < pos[:, 2:3])
    assert torch.all((sim.foot_pos[ids, :, :2] - pos[:, None, :2]).norm(dim=-1) < 0.6)


def test_no_nan_at_corners_and_centre_under_random_actions(fresh):
    """10 s of simulated time (500 policy steps, 2000 physics steps) for all 17 robots, fresh random targets every
    step (±0.25 rad around the default pose, EP's action scale for |a| ≤ 1); fallen robots are left lying."""
    sim = fresh
    gen = torch.Generator().manual_seed(1)
    for _ in range(round(10.0 / sim.policy_dt)):
        sim.step(sim.default_joint_pos + 0.25 * (2 * torch.rand(sim.num_envs, 12, generator=gen) - 1))
    for name in ("base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "joint_pos", "joint_vel", "torques",
                 "foot_pos", "foot_contact_force"):
        assert torch.isfinite(getattr(sim, name)).all(), name
    assert sim.base_pos[:, 2].max() < 2.0 and sim.base_pos[:, :2].abs().max() < 5.0
    assert sim.torques.abs().max() <= morph.template().effort + 1e-4


def test_pd_torque_and_domain_randomisation(fresh):
    sim = fresh
    ids = [CENTRE]
    sim.set_dynamics(ids, friction=[0.7], added_mass=[2.0], com_offset=[[0.02, 0.0, 0.0]], motor_strength=[0.9])
    try:
        target = sim.default_joint_pos.expand(sim.num_envs, -1).clone()
        target[CENTRE, 1] += 0.3
        q, qd = sim.joint_pos[CENTRE].clone(), sim.joint_vel[CENTRE].clone()
        sim.step(target)
        mj, lay = sim.mujoco_arrays(), sim.layout
        assert mj["body_mass"][CENTRE, lay.trunk] == pytest.approx(morph.template().trunk_mass + 2.0, rel=1e-5)
        assert mj["body_subtreemass"][CENTRE, lay.trunk] == pytest.approx(morph.total_mass(np.ones(4)) + 2.0, rel=1e-5)
        assert mj["geom_friction"][CENTRE, lay.foot_collider - lay.shape_start, 0] == pytest.approx(0.7)
        # the torque of the last substep is bounded by the PD law at this step's start with the gains of this world
        first = sim.motor_strength[CENTRE] * sim.pd_scale[CENTRE] * (sim.kp * (target[CENTRE] - q) - sim.kd * qd)
        assert torch.sign(sim.torques[CENTRE, 1]) == torch.sign(first[1])
        sim.push([CENTRE], [[0.5, 0.0]])
        assert sim.base_lin_vel[CENTRE, 0].item() > 0.3
    finally:
        sim.set_dynamics(ids, friction=[sim.cfg.friction], added_mass=[0.0], com_offset=[[0.0, 0.0, 0.0]],
                         motor_strength=[1.0])
    assert sim.added_mass[CENTRE] == 0 and math.isclose(sim.friction[CENTRE].item(), sim.cfg.friction)


def test_graph_replay_matches_eager_stepping(fresh):
    """The captured CPU graph and eager stepping give the same trajectory (worlds are independent, so a 2-world
    eager simulation of two of the module's morphologies must follow the same path)."""
    cfg = group("sim/default")
    cfg.graph = False
    rows = [LOW, CENTRE]
    eager = QuadrupedSim(XI[rows], cfg=cfg, device="cpu", eta=ETA)
    assert not eager.graph_captured
    spawn(eager, range(2))
    gen = torch.Generator().manual_seed(2)
    for _ in range(25):
        target = fresh.default_joint_pos + 0.1 * (2 * torch.rand(fresh.num_envs, 12, generator=gen) - 1)
        fresh.step(target)
        eager.step(target[rows])
    assert torch.allclose(eager.base_pos, fresh.base_pos[rows], atol=1e-4)
    assert torch.allclose(eager.joint_pos, fresh.joint_pos[rows], atol=1e-3)


@pytest.mark.parametrize("block", [None, [0.55, 0.5]])
def test_heightfield_terrain_supports_robots_at_its_heights(block):
    """Shared static heightfield, heights[row=y, col=x] with heights[0, 0] at origin_xy: flat at 0, a 0.3 m platform
    for x >= 0.5 on the +y side only, a 0.5 m pit for x < -1. Robots stand on each part at the terrain's height,
    also when the field is built as blocks (sim.hfield_block; 0.55 m: the last block column is narrower)."""
    res, x0, y0 = 0.05, -2.0, -1.0
    xs, ys = x0 + res * np.arange(81), y0 + res * np.arange(41)
    heights = np.zeros((41, 81))
    heights[np.ix_(ys >= 0.0, xs >= 0.5)] = 0.3
    heights[:, xs < -1.0] = -0.5
    xy = np.array([[0.0, 0.0], [1.2, 0.5], [1.2, -0.5], [-1.5, 0.0]])
    ground = np.array([0.0, 0.3, 0.0, -0.5])
    xi = np.ones((4, 4))
    h0 = morph.nominal_standing_height(xi[0])[0]
    spawn_pos = np.column_stack([xy, ground + h0 + 0.02])
    cfg = group("sim/default")
    cfg.hfield_block = block
    sim = QuadrupedSim(xi, cfg=cfg, device="cpu", eta=ETA, heights=heights, resolution=res, origin_xy=(x0, y0),
                       spawn_pos=spawn_pos)
    if block is not None:  # 80 x 40 cells in blocks of 11 x 10: 8 x 4 heightfields
        assert int((sim.solver.mjw_model.geom_type.numpy() == 1).sum()) == 32  # mjGEOM_HFIELD
    hold(sim, 1.5)
    radius = morph.template().foot_radius
    assert np.allclose(sim.foot_pos[..., 2].numpy(), ground[:, None] + radius, atol=0.003)
    above = sim.base_pos[:, 2].double().numpy() - ground
    assert np.allclose(above, [height_from_joints(sim, k) for k in range(4)], atol=KIN_TOL)
    assert (sim.foot_contact_force[..., 2] > 1.0).all()


def test_spawn_tilts_the_trunk_so_all_four_feet_touch_flat_ground(fresh):
    """Front and hind legs of different lengths stand the trunk pitched: a level spawn at the standing height would
    put one pair of feet centimetres inside the ground (the contact then explodes)."""
    pitch = morph.standing_pose(XI)[1]
    assert pitch.max() - pitch.min() > 0.5  # the corners really need different tilts
    np.testing.assert_allclose(fresh.stand_pitch.numpy(), pitch, atol=1e-6)
    feet_z = fresh.foot_pos[:, :, 2].double().numpy()  # spawned 2 cm above the standing height
    np.testing.assert_allclose(feet_z, morph.template().foot_radius + 0.02, atol=0.003)
    hold(fresh, 1.0)
    assert np.isfinite(fresh.joint_vel.numpy()).all() and fresh.joint_vel.abs().max() < 5.0  # settled, no blow-up


_LIMIT_PRINTS = """
import sys, numpy as np, torch
from envs.config import compose
from envs.sim import QuadrupedSim
c = compose("sim/default")
c.iterations, c.ls_iterations, c.graph = 1, 1, False  # a budget every world exhausts on every substep
c.solver_limit_warnings = sys.argv[1] == "true"
sim = QuadrupedSim(np.ones((2, 4)), cfg=c, device="cpu", eta=dict(compose("morphology/default").eta))
for _ in range(3):
    sim.step(torch.zeros(2, 12))
"""


@pytest.mark.parametrize("warnings_on", [True, False])
def test_solver_limit_warnings_false_silences_the_in_kernel_prints(warnings_on):
    # MuJoCo-Warp prints from inside its kernels (C stdout), which only a separate process captures reliably.
    out = subprocess.run([sys.executable, "-c", _LIMIT_PRINTS, str(warnings_on).lower()], capture_output=True,
                         text=True, timeout=600, cwd=Path(__file__).resolve().parents[1])
    assert out.returncode == 0, out.stderr[-2000:]
    prints = out.stdout.count("iterations limit reached")
    assert (prints > 0) if warnings_on else (prints == 0), f"{prints} limit prints with warnings_on={warnings_on}"


def test_worlds_that_use_the_whole_solver_budget_are_counted_without_a_print(sim, fresh, capfd):
    # The default budget (10 iterations, 10 line-search iterations) suffices for robots holding their stance ...
    assert sim.take_solver_limit_worlds() == 0
    hold(sim, 0.5)
    assert sim.take_solver_limit_worlds() == 0
    # ... one of each exhausts it in every world on every substep: counted per world, the count starts again after
    # each read, and MuJoCo-Warp's in-kernel print stays off (sim.solver_limit_warnings follows `verbose`: false)
    c = group("sim/default")
    c.iterations, c.ls_iterations = 1, 1
    tight = QuadrupedSim(XI[:3], cfg=c, device="cpu", eta=ETA)
    assert tight.take_solver_limit_worlds() == 0  # the build's warm-up steps are not counted
    hold(tight, 0.5)  # spawned 2 cm up: the feet land within the first steps, then the contacts need the solver
    assert tight.take_solver_limit_worlds() == 3
    assert tight.take_solver_limit_worlds() == 0
    assert "limit reached" not in capfd.readouterr().out
