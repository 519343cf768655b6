"""``python -m codesign.experiments.jump_ladder --checkpoint PATH --xi 1 1 1 1 --xi 0.8 0.8 1.3 1.3``

The jump ladder (paper Tab. IV): per morphology ξ, the widest gap (task=long_jump) and the highest platform
(task=high_jump) the policy clears in >= 80 % of its attempts, plus mean return and goals reached on each task.

``--attempts`` robots (env.num_envs) of that ξ each run one deterministic episode (parkour.api.evaluate) on fixed
tiles spread over every difficulty level (the curriculum is off, conf/experiments/jump_ladder.yaml). The tasks'
tiles are ladders: obstacle k of level i has difficulty (i + k/n_obs)/(rows-1), so every obstacle value (gap width,
platform height; the env's tile_value metadata) is a rung. An episode attempts a rung when it got past every
obstacle before it (the env's per-episode obstacles_cleared) and then cleared it, fell, or timed out in front of it
(timeout_is_failure, the default; false: a time-out is no attempt). Each rung also counts its failures by kind:
fell, parked (stood in front of it) and other time-outs. A rung is cleared when cleared/attempted >= threshold with at least
min_attempts attempts; the reported value is the highest such rung (0 if none). Written to --out-dir: ladder.md,
ladder.json and rungs.csv (every rung's counts). Trailing key=value arguments are Hydra overrides of
conf/evaluate.yaml.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from codesign.experiments import common as C
from codesign.experiments import stats as S
from codesign.offline import policy as policies
from envs import terrain as T
from envs.errors import UserError
from envs.morphology import validate_xi_batch
from parkour.runlog import write_csv

SUMMARY_KEYS = ("mean_return", "stderr", "goals_reached", "goal_fraction", "fall_rate", "mean_episode_length",
                "obstacles_cleared", "farthest_gap", "highest_platform", "episodes")


def episode_ladder(env, kind: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(values (E, K), cleared (E,), fell (E,), parked (E,)) of every robot's first finished episode since the
    last reset_eval_stats(): the obstacle values of its tile (0 where the tile is of another type than ``kind``)."""
    st = env.episode_stats(reduce="first")
    lv = st["level"].round().long()
    col = env.terrain_cols
    vals = env.tile_value[lv, col]
    same = env.tile_type[lv, col] == T.TYPE_ID[kind]
    vals = vals * same[:, None]
    return (vals.cpu().numpy(), st["obstacles_cleared"].round().cpu().numpy(), st["fell"].cpu().numpy() > 0.5,
            st["parked"].cpu().numpy() > 0.5)


def evaluate_task(checkpoint: str, xis: np.ndarray, task: str, kind: str, overrides: list[str], attempts: int,
                  settings: dict, log=print) -> list[dict]:
    job = settings["job"]
    ov = list(settings["overrides"] or []) + list(overrides) + [f"task={task}", f"env.num_envs={attempts}"]
    cfg = C.config_for(job, ov, checkpoint)
    xis = validate_xi_batch(xis, tuple(cfg.morphology.bounds))  # before the (slow) env build
    env = C.build_env(cfg, xis[0])
    snap = C.EnvSnapshot(env)
    out = []
    for xi in xis:
        snap.restore(env)
        ev = policies.evaluate(cfg, xi, checkpoint, env=env)
        vals, cleared, fell, parked = episode_ladder(env, kind)
        rungs = S.ladder_rates(vals, cleared, fell, bool(settings["timeout_is_failure"]),
                               int(settings["value_decimals"]), parked=parked)
        thr, nmin = float(settings["threshold"]), int(settings["min_attempts"])
        res = {"task": task, "kind": kind, "xi": [float(v) for v in xi], "attempts": int(env.num_envs),
               "best": S.best_cleared(rungs, thr, nmin, "rate"),
               "best_from_tile_start": S.best_cleared(rungs, thr, nmin, "rate_tile"),
               "rungs": rungs, **{k: ev[k] for k in SUMMARY_KEYS}}
        out.append(res)
        log(f"[jump_ladder] {task} ξ={np.round(xi, 3).tolist()}: {kind} {res['best']:.2f} m cleared in >= "
            f"{thr:.0%} of attempts; return {ev['mean_return']:.3f}, goals {ev['goals_reached']:.2f}")
    return out


def markdown(results: dict, settings: dict, attempts: int, checkpoint: str) -> str:
    tasks = list(results)
    n = len(results[tasks[0]])
    name = {"gap": "widest gap", "platform": "highest platform"}
    head = ["ξ"]
    for t in tasks:
        kind = results[t][0]["kind"]
        head += [f"{t}: {name.get(kind, kind)} (m)", f"{t}: return", f"{t}: goals reached"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i in range(n):
        xi = results[tasks[0]][i]["xi"]
        cells = ["[" + ", ".join(f"{v:.2f}" for v in xi) + "]"]
        for t in tasks:
            r = results[t][i]
            cells += [f"{r['best']:.2f}", f"{C.fmt(r['mean_return'])} ± {C.fmt(r['stderr'])}",
                      f"{r['goals_reached']:.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    note = (f"\nCleared = success in ≥ {float(settings['threshold']):.0%} of the attempts at that obstacle "
            f"(≥ {int(settings['min_attempts'])} attempts), {attempts} robots (one episode each) per ξ and task; "
            f"policy {checkpoint}.\n")
    return "**Jump ladder** (paper Tab. IV)\n\n" + "\n".join(lines) + "\n" + note


def run(checkpoint: str, xis: np.ndarray, attempts: int, overrides: list[str], out_dir: Path, settings: dict,
        tasks: dict | None = None, log=print) -> dict:
    tasks = dict(tasks or settings["tasks"])
    results = {t: evaluate_task(checkpoint, xis, t, kind, overrides, attempts, settings, log)
               for t, kind in tasks.items()}
    out_dir = Path(out_dir)
    table = markdown(results, settings, attempts, checkpoint)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "ladder.md").write_text(table)
    rows = [[t, *r["xi"], g["value"], g["tiles"], g["reached"], g["cleared"], g["fell"], g["parked"],
             g["timed_out"], g["rate"], g["rate_tile"]]
            for t, rs in results.items() for r in rs for g in r["rungs"]]
    write_csv(out_dir / "rungs.csv", ["task", "xi0", "xi1", "xi2", "xi3", "value_m", "tiles", "attempted",
                                      "cleared", "fell", "parked", "timed_out", "rate", "rate_from_tile_start"],
              rows)
    doc = {"checkpoint": str(checkpoint), "attempts": attempts, "overrides": list(overrides),
           "settings": {k: settings[k] for k in ("threshold", "min_attempts", "timeout_is_failure", "overrides")},
           "results": results}
    C.write_json(out_dir / "ladder.json", doc)
    log(table)
    log(f"[jump_ladder] wrote {out_dir}/ladder.md, ladder.json, rungs.csv")
    return doc


def main(argv: list[str] | None = None) -> int:
    settings = C.load_settings("jump_ladder")
    ap = argparse.ArgumentParser(prog="python -m codesign.experiments.jump_ladder",
                                 description=__doc__.split("\n\n")[1], formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--checkpoint", required=True, help="the policy (model_<it>.pt)")
    ap.add_argument("--xi", nargs=4, type=float, action="append", metavar=("FT", "FS", "HT", "HS"),
                    help="a morphology (repeat); default conf/experiments/jump_ladder.yaml's default_xi")
    ap.add_argument("--attempts", type=int, default=int(settings["attempts"]), help="robots per ξ and task")
    ap.add_argument("--task", action="append", choices=sorted(settings["tasks"]),
                    help="only these tasks (repeat); default all of conf/experiments/jump_ladder.yaml")
    ap.add_argument("--out-dir", type=Path, default=Path(settings["out_dir"]))
    ap.add_argument("overrides", nargs="*", metavar="key=value", help="Hydra overrides of conf/evaluate.yaml")
    a = ap.parse_intermixed_args(argv)
    if a.attempts < 1:
        ap.error("--attempts must be >= 1")
    xis = np.array(a.xi if a.xi else settings["default_xi"], dtype=float)
    tasks = {t: settings["tasks"][t] for t in a.task} if a.task else None

    try:
        run(a.checkpoint, xis, a.attempts, C.parse_overrides(a.overrides), a.out_dir, settings, tasks)
    except UserError as e:
        print(f"jump_ladder: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
