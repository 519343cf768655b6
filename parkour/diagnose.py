"""``python -m parkour.diagnose CHECKPOINT [key=value ...]``: what a policy does, per tile type (conf/diagnose.yaml).

Prints (and writes to diagnose.json) two tables: the curriculum the policy's training left, from the robots saved
in the checkpoint (their level per tile type: a type stuck at level 0 is a type the policy never learnt), and an
evaluation of one deterministic episode per robot on fixed tiles: obstacles cleared, the success rate per attempted
obstacle, how the episodes ended (fell, parked in front of an obstacle, other time-outs), how high the swing feet
rise (FootLift) and the reward terms per second. Runs on the CPU; bad input is one line and exit 2, as for the other
jobs.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from envs import terrain as T
from envs.config import compose
from envs.errors import UserError, one_line
from parkour import api, jobs
from parkour.checkpoints import precheck_algo, read_checkpoint
from parkour.fileio import atomic_write_json
from parkour.job_config import configure_torch, seed_everything, validate_job_config, validate_morphology
from parkour.runner import inference_policy

USAGE = "usage: python -m parkour.diagnose CHECKPOINT [key=value ...]   (overrides of conf/diagnose.yaml)"
TILE_MODES = ("spread", "training", "level")


def place(tile_type: np.ndarray, n: int, mode: str, level: int, types, saved: dict | None, seed: int):
    """(levels, cols) of n robots on a terrain of tile types (R, C) per ``mode`` (conf/diagnose.yaml)."""
    R, C = tile_type.shape
    names = [T.TILE_TYPES[t] for t in sorted(set(tile_type[0].tolist()))]
    if types:
        unknown = sorted(set(types) - set(names))
        if unknown:
            raise UserError(f"diagnose.types: {unknown} not on this task's terrain (it has {names})")
        names = [t for t in names if t in types]
    if mode == "training":
        if not saved:
            raise UserError("diagnose.tiles=training: the checkpoint holds no curriculum state")
        lv, col = np.asarray(saved["terrain_levels"]), np.asarray(saved["terrain_cols"])
        if lv.max() >= R or col.max() >= C:
            raise UserError("diagnose.tiles=training: the checkpoint's terrain is larger than this task's")
        trained = saved.get("tile_type")
        if trained is not None and not np.array_equal(np.asarray(trained), tile_type):
            raise UserError("diagnose.tiles=training: the checkpoint trained on another terrain (its tile types "
                            "per level and column differ): pass the task overrides it was trained with")
        keep = np.isin(tile_type[lv, col], [T.TYPE_ID[t] for t in names])
        pick = np.random.default_rng(seed).choice(np.flatnonzero(keep), size=n, replace=keep.sum() < n)
        return lv[pick], col[pick]
    if not 0 <= level < R:
        raise UserError(f"diagnose.level={level}: the terrain has levels 0..{R - 1}")
    lv, col = np.zeros(n, np.int64), np.zeros(n, np.int64)
    for r in range(n):
        t = names[r % len(names)]
        q = r // len(names)
        cols = np.flatnonzero(tile_type[0] == T.TYPE_ID[t])
        lv[r] = q % R if mode == "spread" else level
        col[r] = cols[(q // R if mode == "spread" else q) % len(cols)]
    return lv, col


def training_curriculum(ckpt: dict, tile_type: np.ndarray) -> dict:
    """Per tile type: the checkpoint's saved robots, their mean level and the count per level. The types are those
    of the terrain the robots trained on (saved with them), else of this task's terrain (``tile_type``)."""
    st = ckpt.get("env_state") or {}
    if "terrain_levels" not in st:
        return {}
    lv, col = np.asarray(st["terrain_levels"]), np.asarray(st["terrain_cols"])
    tile_type = np.asarray(st["tile_type"]) if st.get("tile_type") is not None else tile_type
    if lv.max() >= tile_type.shape[0] or col.max() >= tile_type.shape[1]:
        return {}
    kind = tile_type[lv, col]
    out = {}
    for t in sorted(set(kind.tolist())):
        m = kind == t
        out[T.TILE_TYPES[t]] = {"robots": int(m.sum()), "mean_level": float(lv[m].mean()),
                                "per_level": np.bincount(lv[m], minlength=tile_type.shape[0]).tolist()}
    return out


class FootLift:
    """A policy wrapper that records, every step of each robot's first episode, how high its feet are above the
    terrain under them (pits, where the terrain is more than ``pit`` below the robot's start, left out). ``lift``:
    per tile type the 95th minus the 5th percentile of those heights [m], i.e. how far the swing feet rise above
    where they stand. A gait whose feet rise less than the first obstacle is high walks into its face."""

    def __init__(self, env, policy, pit: float = 0.05):
        self.env, self.policy, self.pit = env, policy, pit
        self.ended = torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)
        self.last_len = env.episode_length_buf.clone()
        self.ground = env.sampler.heights(env.sim.base_pos[:, None, :2])[:, 0]
        self.heights, self.valid = [], []

    def __call__(self, obs):
        e = self.env
        self.ended |= e.episode_length_buf < self.last_len       # a reset since the last step: that episode is over
        self.last_len = e.episode_length_buf.clone()
        feet = e.sim.foot_pos
        under = e.sampler.heights(feet[..., :2])
        self.heights.append((feet[..., 2] - under).cpu())
        self.valid.append(((under > self.ground[:, None] - self.pit) & ~self.ended[:, None]).cpu())
        return self.policy(obs)

    def lift(self, kind: np.ndarray) -> dict:
        """{tile type id: lift [m]} for the robots on each type (kind: (N,) their tile type ids)."""
        h, ok = torch.stack(self.heights).numpy(), torch.stack(self.valid).numpy()    # (T, N, 4)
        out = {}
        for t in sorted(set(kind.tolist())):
            v = h[:, kind == t][ok[:, kind == t]]
            out[t] = float(np.percentile(v, 95) - np.percentile(v, 5)) if v.size else float("nan")
        return out


def report(doc: dict) -> str:
    lines = [f"checkpoint {doc['checkpoint']}: iteration {doc['iteration']}, algo {doc['algo']}, "
             f"actor observes {doc['actor_obs']}"]
    if doc["training_curriculum"]:
        lines.append("training curriculum (the checkpoint's robots): type, robots, mean level, robots per level")
        for t, r in doc["training_curriculum"].items():
            lines.append(f"  {t:<9}{r['robots']:>6}{r['mean_level']:>7.2f}   {r['per_level']}")
    ev = doc["evaluation"]
    lines.append(f"evaluation: {ev['num_envs']} robots, ξ={ev['xi']}, tiles={doc['tiles']}, one episode each "
                 f"({ev['steps']} steps): mean return {ev['mean_return']:.3f}")
    lines.append(f"  {'type':<9}{'robots':>7}{'level':>7}{'cleared':>9}{'success':>9}{'fell':>7}{'parked':>8}"
                 f"{'t-out':>7}{'return':>8}{'foot lift':>11}")
    for t, r in ev["per_type"].items():
        lines.append(f"  {t:<9}{r['episodes']:>7}{r['mean_level']:>7.2f}{r['obstacles_cleared']:>9.2f}"
                     f"{r['success_per_attempt']:>9.0%}{r['fell']:>7.0%}{r['parked']:>8.0%}{r['timed_out']:>7.0%}"
                     f"{r['mean_return']:>8.2f}{r.get('foot_lift', float('nan')):>9.3f} m")
    terms = {}
    for r in ev["per_type"].values():
        for k, v in r["reward_per_s"].items():
            terms[k] = terms.get(k, 0.0) + v * r["episodes"] / ev["num_envs"]
    lines.append("  reward per second: " + ", ".join(f"{k} {v:+.3f}" for k, v in terms.items()))
    return "\n".join(lines)


def diagnose(cfg, checkpoint: str) -> dict:
    """The diagnosis (module docstring) of ``checkpoint`` under the composed conf/diagnose.yaml ``cfg``."""
    ckpt = read_checkpoint(checkpoint)
    precheck_algo(ckpt, checkpoint, cfg)
    mode = str(cfg.diagnose.tiles)
    if mode not in TILE_MODES:
        raise UserError(f"diagnose.tiles={mode!r}: expected one of {', '.join(TILE_MODES)}")
    xi = validate_morphology(cfg, required=True)
    configure_torch(cfg)
    seed_everything(int(cfg.seed))
    env = jobs.build_evaluation_env(cfg)
    tile_type = env.tile_type.cpu().numpy()
    types = OmegaConf.to_container(cfg.diagnose.types) if cfg.diagnose.types is not None else None
    lv, col = place(tile_type, env.num_envs, mode, int(cfg.diagnose.level), types, ckpt.get("env_state"),
                    int(cfg.seed))
    env.load_curriculum_state({"terrain_levels": torch.as_tensor(lv), "terrain_cols": torch.as_tensor(col)})
    # the checkpoint read above is the policy (api.evaluate would read it again)
    probe = {}

    def make_policy(e):
        probe["feet"] = FootLift(e, inference_policy(e, cfg, ckpt, checkpoint))
        return probe["feet"]

    ev = api.evaluate(cfg, xi, checkpoint, env=env, make_policy=make_policy)
    ev.pop("returns", None)
    for t, lift in probe["feet"].lift(tile_type[lv, col]).items():
        if T.TILE_TYPES[t] in ev["per_type"]:
            ev["per_type"][T.TILE_TYPES[t]]["foot_lift"] = lift
    info = ckpt.get("infos") or {}
    doc = {"checkpoint": str(checkpoint), "iteration": ckpt.get("iter"), "algo": info.get("algo"),
           "actor_obs": (info.get("obs_groups") or {}).get("actor", ["policy"]), "tiles": mode,
           "training_curriculum": training_curriculum(ckpt, tile_type), "evaluation": ev}
    return doc


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else list(argv)
    if any(a in ("-h", "--help") for a in args) or not args or "=" in args[0]:
        print(USAGE, file=sys.stderr if not any(a in ("-h", "--help") for a in args) else sys.stdout)
        return 0 if any(a in ("-h", "--help") for a in args) else 2

    checkpoint, overrides = args[0], args[1:]
    try:
        cfg, run_dir = compose("diagnose", overrides, run_dir=True)
        validate_job_config(cfg)
        target = Path(cfg.diagnose.out_json) if cfg.diagnose.out_json else run_dir / "diagnose.json"
        jobs.claim_run_dir(run_dir, resume=False)
        if target.exists():
            raise UserError(f"diagnose.out_json={target} exists: name a new file")
        doc = diagnose(cfg, checkpoint)
        target.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(target, doc, indent=1)
    except UserError as e:
        print(f"diagnose: error: {one_line(e)}", file=sys.stderr)
        return 2
    print(report(doc))
    print(f"[diagnose] wrote {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
