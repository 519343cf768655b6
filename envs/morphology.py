"""Leg morphology ξ = (front thigh, front shank, hind thigh, hind shank) and the URDF it produces.

The paper (Sec. II-B, Table I) scales the thigh and shank ("calf" in the A1 naming) of each leg pair by ξ_i; left and
right legs stay identical. Everything here is derived from the nominal template ``urdf_templates/quadruped.urdf`` so the
numbers live in one place: the template is parsed once with yourdfpy, scaled, and written back with yourdfpy.

All functions broadcast over leading batch dimensions, so the simulator can apply the same formulas to N robots at once.

Command line::

    python -m envs.morphology --xi 1.0 1.2 0.8 1.1 --out /tmp/robot.urdf
"""

from __future__ import annotations

import argparse
import copy
import functools
import hashlib
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yourdfpy

from envs.config import compose
from envs.errors import UserError

LEGS = ("FL", "FR", "RL", "RR")
XI_NAMES = ("front_thigh", "front_shank", "hind_thigh", "hind_shank")
JOINTS_PER_LEG = ("hip", "thigh", "calf")
# Scaling a link far outside this range breaks the template's geometry (feet inside the trunk, a shank longer than
# the knee's range can fold): bounds from config must stay inside it.
PHYSICAL_LIMITS = (0.3, 2.0)
TEMPLATE_PATH = Path(__file__).resolve().parents[1] / "urdf_templates" / "quadruped.urdf"


@dataclass(frozen=True)
class Template:
    """Nominal (ξ = 1) figures read from the URDF template."""

    thigh_length: float
    thigh_mass: float
    thigh_width: float
    calf_length: float
    calf_mass: float
    calf_width: float
    foot_radius: float
    foot_mass: float
    trunk_mass: float
    hip_mass: float
    hip_pos: dict  # leg -> (3,) hip joint origin in the trunk frame
    thigh_offset: dict  # leg -> (3,) thigh joint origin in the hip frame
    default_joint_pos: np.ndarray  # (12,) LEGS x JOINTS_PER_LEG
    effort: float
    velocity: float
    joint_lower: np.ndarray  # (12,)
    joint_upper: np.ndarray  # (12,)

    @property
    def total_mass(self) -> float:
        leg = self.hip_mass + self.thigh_mass + self.calf_mass + self.foot_mass
        return self.trunk_mass + len(LEGS) * leg


def joint_names() -> list[str]:
    """The 12 actuated joints in the order every array of this project uses."""
    return [f"{leg}_{j}_joint" for leg in LEGS for j in JOINTS_PER_LEG]


def default_pose() -> np.ndarray:
    """Extreme Parkour's A1 stance: hip ±0.1 (left +), thigh 0.8 front / 1.0 rear, calf −1.5 rad."""
    q = []
    for leg in LEGS:
        q += [0.1 if leg[1] == "L" else -0.1, 0.8 if leg[0] == "F" else 1.0, -1.5]
    return np.asarray(q)


@functools.lru_cache(maxsize=4)
def load_template(path: str | Path = TEMPLATE_PATH) -> yourdfpy.URDF:
    return yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)


@functools.lru_cache(maxsize=4)
def template(path: str | Path = TEMPLATE_PATH) -> Template:
    urdf = load_template(path)
    links, joints = urdf.link_map, urdf.joint_map

    def box_width(link: str) -> float:
        return float(links[link].collisions[0].geometry.box.size[0])

    def box_length(link: str) -> float:
        return float(links[link].collisions[0].geometry.box.size[2])

    names = joint_names()
    leg0 = LEGS[0]
    return Template(
        thigh_length=box_length(f"{leg0}_thigh"),
        thigh_mass=float(links[f"{leg0}_thigh"].inertial.mass),
        thigh_width=box_width(f"{leg0}_thigh"),
        calf_length=box_length(f"{leg0}_calf"),
        calf_mass=float(links[f"{leg0}_calf"].inertial.mass),
        calf_width=box_width(f"{leg0}_calf"),
        foot_radius=float(links[f"{leg0}_foot"].collisions[0].geometry.sphere.radius),
        foot_mass=float(links[f"{leg0}_foot"].inertial.mass),
        trunk_mass=float(links["trunk"].inertial.mass),
        hip_mass=float(links[f"{leg0}_hip"].inertial.mass),
        hip_pos={leg: joints[f"{leg}_hip_joint"].origin[:3, 3].copy() for leg in LEGS},
        thigh_offset={leg: joints[f"{leg}_thigh_joint"].origin[:3, 3].copy() for leg in LEGS},
        default_joint_pos=default_pose(),
        effort=float(joints[names[0]].limit.effort),
        velocity=float(joints[names[0]].limit.velocity),
        joint_lower=np.array([joints[n].limit.lower for n in names]),
        joint_upper=np.array([joints[n].limit.upper for n in names]),
    )


def validate_xi(xi, bounds) -> np.ndarray:
    """Return ξ as a float array of shape (4,), or raise UserError naming the bounds (cfg.morphology.bounds,
    or PHYSICAL_LIMITS for what the template can build)."""
    arr = _as_array(xi)
    if arr.shape != (len(XI_NAMES),):
        raise UserError(f"ξ must be four numbers {XI_NAMES}, got {arr.size}")
    return validate_xi_batch(arr[None], bounds)[0]


def validate_xi_batch(xi, bounds) -> np.ndarray:
    """ξ of N robots as a float array (N, 4), each inside ``bounds``, or raise UserError."""
    lo, hi = validate_bounds(bounds)
    arr = _as_array(xi)
    if arr.ndim != 2 or arr.shape[1] != len(XI_NAMES):
        raise UserError(f"ξ must be four numbers {XI_NAMES} per robot, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise UserError("ξ must be finite numbers")
    bad = (arr < lo - 1e-9) | (arr > hi + 1e-9)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise UserError(f"ξ {XI_NAMES[col]} = {arr[row, col]:g} is outside the bounds [{lo:g}, {hi:g}]")
    return arr


def sample_xi(rng: np.random.Generator, n: int, bounds) -> np.ndarray:
    """(n, 4) morphologies ξ ~ U(bounds)^4 drawn from ``rng`` (Spatial-DR, the experiments' random ξ)."""
    lo, hi = float(bounds[0]), float(bounds[1])
    return rng.uniform(lo, hi, size=(int(n), 4))


def validate_bounds(bounds) -> tuple[float, float]:
    try:
        lo, hi = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise UserError(f"morphology bounds must be two numbers [low, high], got {bounds!r}") from None
    plo, phi = PHYSICAL_LIMITS
    if not lo < hi:
        raise UserError(f"morphology bounds [{lo:g}, {hi:g}] are inverted or empty")
    if lo < plo or hi > phi:
        raise UserError(f"morphology bounds [{lo:g}, {hi:g}] exceed the template's physical limits [{plo:g}, {phi:g}]")
    return lo, hi


def _as_array(xi) -> np.ndarray:
    try:
        return np.asarray(list(xi) if not hasattr(xi, "shape") else xi, dtype=np.float64)
    except (TypeError, ValueError):
        raise UserError(f"ξ must be four numbers {XI_NAMES}, got {xi!r}") from None


def leg_scales(xi) -> tuple[np.ndarray, np.ndarray]:
    """Per-leg (thigh, calf) scale factors in LEGS order: front legs use ξ_0, ξ_1; hind legs ξ_2, ξ_3."""
    xi = np.asarray(xi, dtype=np.float64)
    front = [leg[0] == "F" for leg in LEGS]
    thigh = np.stack([xi[..., 0] if f else xi[..., 2] for f in front], axis=-1)
    calf = np.stack([xi[..., 1] if f else xi[..., 3] for f in front], axis=-1)
    return thigh, calf


def scaled_link(length, mass, width, scale) -> dict:
    """Table I of the paper for a box link of square cross-section hanging along −z from its joint.

    The table writes the inertia with the *nominal* mass and length, m/12 (b² + l²). A link that is ξ times longer
    and ξ times heavier has the inertia of that longer, heavier box, so we use the scaled values:
    ixx = iyy = (m ξ)/12 (b² + (l ξ)²), izz = (m ξ) b²/6. With the nominal values the simulated inertia would be
    inconsistent with the simulated mass and geometry (e.g. a 1.4 × thigh rotating as easily as the nominal one).
    """
    scale = np.asarray(scale, dtype=np.float64)
    m, l = mass * scale, length * scale
    ixx = m / 12.0 * (width**2 + l**2)
    return {
        "mass": m,
        "com_z": -l / 2.0,
        "inertia": (ixx, ixx, m * width**2 / 6.0),
        "box": (np.full_like(l, width), np.full_like(l, width), l),
        "length": l,
    }


def knee_origin_z(xi, tpl: Template | None = None) -> np.ndarray:
    """Calf joint origin z in the thigh frame, per leg: z_knee · ξ_thigh."""
    tpl = tpl or template()
    return -tpl.thigh_length * leg_scales(xi)[0]


def foot_origin_z(xi, tpl: Template | None = None) -> np.ndarray:
    """Foot ("ankle") joint origin z in the calf frame, per leg: z_ankle · ξ_shank."""
    tpl = tpl or template()
    return -tpl.calf_length * leg_scales(xi)[1]


def eta(scale, coeffs) -> np.ndarray:
    """PD correction of paper eq. (1): η = a ξ³ + b ξ² + c ξ + d, coefficients {a, b, c, d} (cfg.morphology.eta)."""
    c = dict(coeffs)
    s = np.asarray(scale, dtype=np.float64)
    return ((c["a"] * s + c["b"]) * s + c["c"]) * s + c["d"]


def pd_gain_scale(xi, coeffs) -> np.ndarray:
    """(…, 12) multiplier on Kp and Kd: 1 on hip abduction, η(ξ_thigh) on HipY (thigh), η(ξ_shank) on the knee;
    ``coeffs``: η's {a, b, c, d} (cfg.morphology.eta)."""
    thigh, calf = leg_scales(xi)
    per_leg = np.stack([np.ones_like(thigh), eta(thigh, coeffs), eta(calf, coeffs)], axis=-1)
    return per_leg.reshape(*per_leg.shape[:-2], 12)


def total_mass(xi, tpl: Template | None = None) -> np.ndarray:
    tpl = tpl or template()
    thigh, calf = leg_scales(xi)
    fixed = tpl.trunk_mass + len(LEGS) * (tpl.hip_mass + tpl.foot_mass)
    return fixed + (tpl.thigh_mass * thigh + tpl.calf_mass * calf).sum(axis=-1)


def _rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def foot_positions(xi, q=None, tpl: Template | None = None) -> np.ndarray:
    """(4, 3) foot-sphere centres in the trunk frame for one ξ and joint pose q (12,) (forward kinematics)."""
    tpl = tpl or template()
    q = default_pose() if q is None else np.asarray(q, dtype=np.float64)
    knee, ankle = knee_origin_z(xi, tpl), foot_origin_z(xi, tpl)
    out = []
    for i, leg in enumerate(LEGS):
        q0, q1, q2 = q[3 * i : 3 * i + 3]
        calf = _rot_y(q2) @ np.array([0.0, 0.0, ankle[i]])
        thigh = _rot_y(q1) @ (np.array([0.0, 0.0, knee[i]]) + calf)
        out.append(tpl.hip_pos[leg] + _rot_x(q0) @ (tpl.thigh_offset[leg] + thigh))
    return np.array(out)


def nominal_standing_height(xi, q=None, tpl: Template | None = None) -> tuple[float, float]:
    """Trunk height and pitch [rad] of a rigidly held pose standing on four feet on flat ground (z = 0).

    Pitch is the rotation about +y that brings the front and hind feet to the same height.
    """
    tpl = tpl or template()
    feet = foot_positions(validate_xi(xi, PHYSICAL_LIMITS), q, tpl)
    front = feet[[i for i, leg in enumerate(LEGS) if leg[0] == "F"]].mean(axis=0)
    hind = feet[[i for i, leg in enumerate(LEGS) if leg[0] == "R"]].mean(axis=0)
    # world = R_y(pitch) @ body; equal world z for both feet: -sin(p) x_f + cos(p) z_f = -sin(p) x_h + cos(p) z_h
    pitch = math.atan2(front[2] - hind[2], front[0] - hind[0])
    world_z = -math.sin(pitch) * front[0] + math.cos(pitch) * front[2]
    return tpl.foot_radius - world_z, pitch


def standing_pose(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(height, pitch) (N,) of nominal_standing_height for every row of xi (N, 4), each distinct ξ computed once.
    Robots must spawn at this pitch: front and hind legs of different lengths stand the trunk tilted (up to ~0.55
    rad in the ξ box), and a level spawn at that height pushes one pair of feet deep into the ground."""
    xi = np.asarray(xi, dtype=np.float64).reshape(-1, 4)
    uniq, inv = np.unique(np.round(xi, 6), axis=0, return_inverse=True)
    pose = np.array([nominal_standing_height(x) for x in uniq]).reshape(-1, 2)
    return pose[inv.reshape(-1), 0], pose[inv.reshape(-1), 1]


def xi_hash(xi, digits: int = 6) -> str:
    """Stable short name of a morphology: rounded ξ, hashed (same ξ → same cached URDF across runs)."""
    key = ",".join(f"{v:.{digits}f}" for v in np.asarray(xi, dtype=np.float64).ravel())
    return hashlib.sha1(key.encode()).hexdigest()[:12]


def scaled_urdf(xi, bounds, path: str | Path = TEMPLATE_PATH) -> yourdfpy.URDF:
    """The template with every thigh and calf scaled per Table I (ξ checked against ``bounds``)."""
    xi = validate_xi(xi, bounds)
    tpl = template(path)
    robot = copy.deepcopy(load_template(path).robot)
    links = {link.name: link for link in robot.links}
    joints = {joint.name: joint for joint in robot.joints}
    thigh_s, calf_s = leg_scales(xi)
    for i, leg in enumerate(LEGS):
        for part, (length, mass, width, s) in {
            "thigh": (tpl.thigh_length, tpl.thigh_mass, tpl.thigh_width, thigh_s[i]),
            "calf": (tpl.calf_length, tpl.calf_mass, tpl.calf_width, calf_s[i]),
        }.items():
            p = scaled_link(length, mass, width, s)
            link = links[f"{leg}_{part}"]
            link.inertial.mass = float(p["mass"])
            link.inertial.origin[:3, 3] = (0.0, 0.0, float(p["com_z"]))
            ixx, iyy, izz = (float(v) for v in p["inertia"])
            link.inertial.inertia = np.diag([ixx, iyy, izz])
            for geom in link.visuals + link.collisions:
                geom.origin[:3, 3] = (0.0, 0.0, float(p["com_z"]))
                geom.geometry.box.size = np.array([float(v) for v in p["box"]])
        joints[f"{leg}_calf_joint"].origin[:3, 3] = (0.0, 0.0, float(knee_origin_z(xi, tpl)[i]))
        joints[f"{leg}_foot_joint"].origin[:3, 3] = (0.0, 0.0, float(foot_origin_z(xi, tpl)[i]))
    robot.name = f"quadruped_{xi_hash(xi)}"
    return yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False)


def write_urdf(xi, out: str | Path, bounds) -> Path:
    """Validate first, then write: a bad ξ never leaves a file behind."""
    urdf = scaled_urdf(xi, bounds)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".tmp")
    urdf.write_xml_file(str(tmp))
    tmp.replace(out)
    return out


def cached_urdf(xi, cache_dir: str | Path, bounds) -> Path:
    """One URDF per distinct morphology: ``<cache_dir>/quadruped_<hash>.urdf``, built on first use."""
    path = Path(cache_dir) / f"quadruped_{xi_hash(validate_xi(xi, bounds))}.urdf"
    return path if path.exists() else write_urdf(xi, path, bounds)


def summary(xi) -> str:
    tpl = template()
    thigh, calf = leg_scales(xi)
    height, pitch = nominal_standing_height(xi)
    return (
        f"ξ={[round(float(v), 4) for v in xi]} front leg {tpl.thigh_length * thigh[0]:.3f}+{tpl.calf_length * calf[0]:.3f} m, "
        f"hind leg {tpl.thigh_length * thigh[2]:.3f}+{tpl.calf_length * calf[2]:.3f} m, total mass {float(total_mass(xi)):.3f} kg, "
        f"standing height {height:.3f} m, pitch {math.degrees(pitch):+.1f}°"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m envs.morphology", description="Write the URDF of one leg morphology ξ.")
    ap.add_argument("--xi", nargs="+", required=True, metavar="S", help="four scale factors: " + " ".join(XI_NAMES))
    ap.add_argument("--out", required=True, help="output URDF path")
    ap.add_argument("--bounds", nargs=2, type=float, default=None, metavar=("LOW", "HIGH"),
                    help="the range each scale factor must lie in (default: morphology.bounds of conf/)")
    args = ap.parse_args(argv)
    if args.bounds is None:
        args.bounds = [float(v) for v in compose("morphology/default").bounds]
    try:
        xi = validate_xi([float(v) for v in args.xi], args.bounds)
    except ValueError as err:  # float() of a non-number, or UserError
        print(f"error: {err if isinstance(err, UserError) else 'ξ must be four numbers'} "
              f"(bounds [{args.bounds[0]:g}, {args.bounds[1]:g}] for each of {', '.join(XI_NAMES)})", file=sys.stderr)
        return 2
    if Path(args.out).is_dir():
        example = Path(args.out) / "robot.urdf"
        print(f"error: --out {args.out} is a directory; pass the URDF file to write, e.g. {example}", file=sys.stderr)
        return 2
    out = write_urdf(xi, args.out, args.bounds)
    print(f"{out}: {summary(xi)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
