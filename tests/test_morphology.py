"""The paper's Table I, read back from URDFs that envs.morphology writes, and its command line."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yourdfpy

from envs.errors import UserError
from tests.conf import group
from omegaconf import OmegaConf

from envs import morphology as M

ROOT = Path(__file__).resolve().parents[1]
BOUNDS = list(group("morphology/default").bounds)
XIS = [(1.0, 1.0, 1.0, 1.0), (0.6, 1.4, 1.4, 0.6), (1.4, 1.4, 0.6, 0.6), (0.83, 1.17, 1.05, 0.71)]
# Nominal figures of the template, as the foundation issue states them (independent of the parser under test).
L, M_THIGH, M_CALF, B_THIGH, B_CALF = 0.2, 1.013, 0.166, 0.03, 0.016


def _load(path):
    return yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)


@pytest.mark.parametrize("xi", XIS)
def test_table_one_read_back(tmp_path, xi):
    urdf = _load(M.write_urdf(xi, tmp_path / "r.urdf", BOUNDS))
    links, joints = urdf.link_map, urdf.joint_map
    for leg in M.LEGS:
        front = leg[0] == "F"
        s_thigh, s_calf = (xi[0], xi[1]) if front else (xi[2], xi[3])
        for part, m, b, s in (("thigh", M_THIGH, B_THIGH, s_thigh), ("calf", M_CALF, B_CALF, s_calf)):
            link = links[f"{leg}_{part}"]
            length = L * s
            assert link.inertial.mass == pytest.approx(m * s)
            np.testing.assert_allclose(link.inertial.origin[:3, 3], [0, 0, -length / 2], atol=1e-12)
            inertia = np.diag(link.inertial.inertia)
            ixx = m * s / 12 * (b**2 + length**2)
            np.testing.assert_allclose(inertia, [ixx, ixx, m * s * b**2 / 6], rtol=1e-9)
            for geom in link.visuals + link.collisions:
                np.testing.assert_allclose(geom.origin[:3, 3], [0, 0, -length / 2], atol=1e-12)
                np.testing.assert_allclose(geom.geometry.box.size, [b, b, length], rtol=1e-12)
        np.testing.assert_allclose(joints[f"{leg}_calf_joint"].origin[:3, 3], [0, 0, -L * s_thigh], atol=1e-12)
        np.testing.assert_allclose(joints[f"{leg}_foot_joint"].origin[:3, 3], [0, 0, -L * s_calf], atol=1e-12)
    # untouched parts stay nominal
    assert links["trunk"].inertial.mass == pytest.approx(4.713)
    np.testing.assert_allclose(joints["FL_hip_joint"].origin[:3, 3], [0.183, 0.047, 0])


def test_left_right_symmetry(tmp_path):
    urdf = _load(M.write_urdf((0.7, 1.3, 1.1, 0.9), tmp_path / "r.urdf", BOUNDS))
    for a, b in (("FL", "FR"), ("RL", "RR")):
        for part in ("thigh", "calf", "foot"):
            la, lb = urdf.link_map[f"{a}_{part}"], urdf.link_map[f"{b}_{part}"]
            assert la.inertial.mass == lb.inertial.mass
            np.testing.assert_array_equal(la.inertial.inertia, lb.inertial.inertia)
        for joint in ("calf", "foot"):
            np.testing.assert_array_equal(urdf.joint_map[f"{a}_{joint}_joint"].origin, urdf.joint_map[f"{b}_{joint}_joint"].origin)
        ya = urdf.joint_map[f"{a}_hip_joint"].origin[1, 3]
        yb = urdf.joint_map[f"{b}_hip_joint"].origin[1, 3]
        assert ya == -yb != 0


def test_total_mass_matches_formula(tmp_path):
    xi = (1.3, 0.7, 0.9, 1.2)
    urdf = _load(M.write_urdf(xi, tmp_path / "r.urdf", BOUNDS))
    mass = sum(link.inertial.mass for link in urdf.robot.links if link.inertial is not None)
    expected = 4.713 + 4 * (0.696 + 0.06) + 2 * (M_THIGH * (1.3 + 0.9) + M_CALF * (0.7 + 1.2))
    assert mass == pytest.approx(expected)
    assert float(M.total_mass(xi)) == pytest.approx(expected)


def test_eta_config_is_the_stated_criterion():
    """conf's η is 1 at ξ = 1 and equals ξ · M(ξ)/M(1) (equal knee sag under weight) for uniformly scaled legs."""
    coeffs = OmegaConf.to_container(group("morphology/default").eta)
    assert M.eta(1.0, coeffs) == pytest.approx(1.0, abs=1e-4)
    s = np.linspace(0.6, 1.4, 9)
    sag_equalising = s * M.total_mass(np.stack([s] * 4, axis=-1)) / M.template().total_mass
    np.testing.assert_allclose(M.eta(s, coeffs), sag_equalising, rtol=2e-4)
    gains = M.pd_gain_scale((1.2, 0.8, 1.0, 1.4), coeffs)
    np.testing.assert_allclose(gains[:3], [1.0, M.eta(1.2, coeffs), M.eta(0.8, coeffs)])
    np.testing.assert_allclose(gains[6:9], [1.0, M.eta(1.0, coeffs), M.eta(1.4, coeffs)])


def test_hash_is_stable_and_cache_reuses(tmp_path):
    assert M.xi_hash((1, 1.2, 0.8, 1)) == M.xi_hash(np.array([1.0, 1.2, 0.8, 1.0]))
    assert M.xi_hash((1, 1.2, 0.8, 1)) != M.xi_hash((1, 1.2, 0.8, 1.01))
    p = M.cached_urdf((1, 1.2, 0.8, 1), tmp_path, BOUNDS)
    mtime = p.stat().st_mtime_ns
    assert M.cached_urdf((1.0, 1.2, 0.8, 1.0), tmp_path, BOUNDS) == p and p.stat().st_mtime_ns == mtime


@pytest.mark.parametrize("bad", [(1.5, 1, 1, 1), (1, 1, 1), (1, 1, 1, 0.59), (1, float("nan"), 1, 1)])
def test_bad_xi_raises(bad):
    with pytest.raises(UserError):
        M.validate_xi(bad, BOUNDS)


@pytest.mark.parametrize("bounds", [(1.4, 0.6), (0.1, 1.4), ("a", 1)])
def test_bad_bounds_raise(bounds):
    with pytest.raises(UserError):
        M.validate_bounds(bounds)


@pytest.mark.parametrize("args", [["1.5", "1", "1", "1"], ["1", "1", "1"], ["1", "x", "1", "1"]])
def test_cli_refuses_cleanly(tmp_path, args):
    out = tmp_path / "r.urdf"
    proc = subprocess.run([sys.executable, "-m", "envs.morphology", "--xi", *args, "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode != 0
    assert not out.exists()
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "0.6" in proc.stderr and "1.4" in proc.stderr


def test_cli_writes_and_summarises(tmp_path):
    out = tmp_path / "r.urdf"
    proc = subprocess.run([sys.executable, "-m", "envs.morphology", "--xi", "1.2", "0.8", "1", "1.4", "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.exists() and "total mass" in proc.stdout and "0.240+0.160" in proc.stdout


def test_standing_height_grows_with_leg_length():
    heights = [M.nominal_standing_height((s, s, s, s))[0] for s in (0.6, 1.0, 1.4)]
    assert heights[0] < heights[1] < heights[2]
    # per leg: (l_t cos q1 + l_s cos(q1+q2)) cos q0 - y_thigh sin|q0|; the trunk sits between front and hind legs
    h, pitch = M.nominal_standing_height((1, 1, 1, 1))
    roll, y_off = 0.1, 0.08505
    front = (0.2 * np.cos(0.8) + 0.2 * np.cos(-0.7)) * np.cos(roll) - y_off * np.sin(roll)
    hind = (0.2 * np.cos(1.0) + 0.2 * np.cos(-0.5)) * np.cos(roll) - y_off * np.sin(roll)
    assert min(front, hind) < h - 0.02 < max(front, hind)
    assert np.tan(pitch) == pytest.approx((hind - front) / (2 * 0.183 - 0.2 * (np.sin(0.8) - np.sin(1.0))
                                                             - 0.2 * (np.sin(-0.7) - np.sin(-0.5))), rel=1e-3)


def test_loads_in_newton(tmp_path):
    newton = pytest.importorskip("newton")
    xi = (1.2, 0.7, 0.9, 1.3)
    path = M.write_urdf(xi, tmp_path / "r.urdf", BOUNDS)
    builder = newton.ModelBuilder()
    builder.add_urdf(str(path), floating=True, collapse_fixed_joints=False)
    model = builder.finalize(device="cpu")
    labels = [lbl.split("/")[-1] for lbl in model.body_label]
    for leg in M.LEGS:
        for part in ("hip", "thigh", "calf", "foot"):
            assert f"{leg}_{part}" in labels
    revolute = int((model.joint_type.numpy() == int(newton.JointType.REVOLUTE)).sum())
    assert revolute == 12
    assert model.joint_dof_count == 6 + 12
    assert float(model.body_mass.numpy().sum()) == pytest.approx(float(M.total_mass(xi)), rel=1e-5)
