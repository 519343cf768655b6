"""Stand test: one simulation holding one robot per --xi on flat ground, default pose held under PD for S seconds.

    python -m envs.stand --device cpu --seconds 2 --xi 1 1 1 1 --xi 0.6 0.6 1.4 1.4

Prints one JSON line per robot: {"xi": [...], "base_height": h, "fell": false, ...}; extra keys give the analytic
height of the nominal pose (rigid joints), the height predicted from the measured joint angles, pitch, how many feet
touch the ground and which trunk/thigh/calf boxes do. A quick sanity check after touching the template or the
simulation settings.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np
from omegaconf import OmegaConf

from envs import morphology as morph
from envs.config import compose, device_error
from envs.errors import UserError

FELL_TILT = 1.0  # [rad] roll or pitch beyond this counts as fallen
FELL_HEIGHT = 0.5  # base below this fraction of the nominal standing height counts as fallen
# A trunk or thigh box on the ground is not standing, however small the tilt: (1.4, 0.6, 1.4, 1.4) ends on its front
# thighs at 56.9° of pitch, under FELL_TILT. A calf on the ground is kneeling, which still holds the trunk up.


def fallen(height: float, nominal: float, roll: float, pitch: float, contacts=()) -> bool:
    """Whether a robot held at its default pose has fallen: non-finite or low base, large tilt, or a trunk or
    thigh box touching the ground (``contacts``: names of the bodies other than feet that touch it)."""
    if not np.isfinite(height) or height < FELL_HEIGHT * nominal or max(abs(roll), abs(pitch)) > FELL_TILT:
        return True
    return any(name == "trunk" or name.endswith("_thigh") for name in contacts)


def roll_pitch(quat_xyzw: np.ndarray) -> tuple[float, float]:
    x, y, z, w = (float(v) for v in quat_xyzw)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    return roll, pitch


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m envs.stand", description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--xi", nargs="+", action="append", required=True, metavar="S",
                    help="four scale factors (" + " ".join(morph.XI_NAMES) + "); repeat for more robots")
    ap.add_argument("--bounds", nargs=2, type=float, default=None, metavar=("LOW", "HIGH"),
                    help="the range each scale factor must lie in (default: morphology.bounds of conf/)")
    ap.add_argument("--config", default=None, help="sim config YAML (default: conf/sim/default.yaml)")
    args = ap.parse_args(argv)
    morphology = compose("morphology/default")
    if args.bounds is None:
        args.bounds = [float(v) for v in morphology.bounds]
    try:
        xi = np.stack([morph.validate_xi([float(v) for v in x], args.bounds) for x in args.xi])
    except ValueError as err:  # float() of a non-number, or UserError
        msg = err if isinstance(err, UserError) else "ξ must be four numbers, " + ", ".join(morph.XI_NAMES)
        print(f"error: {msg}", file=sys.stderr)
        return 2
    if not args.seconds > 0:
        print("error: --seconds must be positive", file=sys.stderr)
        return 2
    if (why := device_error(args.device)) is not None:
        print(f"error: {why}", file=sys.stderr)
        return 2

    from envs.sim import QuadrupedSim  # Warp and Newton: only once the arguments are good

    cfg = OmegaConf.load(args.config) if args.config else compose("sim/default")
    sim = QuadrupedSim(xi, cfg=cfg, device=args.device, eta=OmegaConf.to_container(morphology.eta))
    target = sim.default_joint_pos.expand(sim.num_envs, -1).clone()
    for _ in range(max(1, round(args.seconds / sim.policy_dt))):
        sim.step(target)
    pos, quat = sim.base_pos.cpu().numpy(), sim.base_quat.cpu().numpy()
    q, fz = sim.joint_pos.cpu().numpy(), sim.foot_contact_force[..., 2].cpu().numpy()
    body = getattr(sim, "body_contact_force", None)
    body = body.norm(dim=-1).cpu().numpy() if body is not None else np.zeros((sim.num_envs, 0))
    for k in range(sim.num_envs):
        nominal = morph.nominal_standing_height(xi[k])[0]
        roll, pitch = roll_pitch(quat[k])
        h = float(pos[k, 2])
        touching = [name for name, f in zip(sim.BODY_CONTACT_NAMES, body[k]) if f > 1.0]
        fell = fallen(h, nominal, roll, pitch, touching)
        print(json.dumps({
            "xi": [round(float(v), 6) for v in xi[k]],
            "base_height": round(h, 5),
            "fell": fell,
            "nominal_height": round(float(nominal), 5),
            "height_from_joint_angles": round(float(morph.nominal_standing_height(xi[k], q[k].astype(float))[0]), 5),
            "pitch_deg": round(math.degrees(pitch), 2),
            "feet_in_contact": int((fz[k] > 1.0).sum()),
            "other_contacts": touching,
        }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
