"""``python -m codesign.experiments.checkpoint_returns --run ft=RUN_DIR --run std=RUN_DIR --pair ft:std``

The evaluation return of training runs at their checkpoints (paper Fig. 5: fine-tuning against standard training).
Each checkpoint model_<it>.pt of a run is evaluated with the project's fitness (parkour.api.evaluate: ``robots``
robots, one deterministic episode each, on the task's fitness course) on the run's own morphology (its config's
morphology.xi, else --xi), all checkpoints of one ξ in one env put back to the same state before each evaluation
(same robots, tiles and commands). ``--start LABEL=PATH`` adds the checkpoint a run started from as its iteration 0
(a fine-tune's generalist). Reported per run and checkpoint: mean return ± standard error over the robots; per run
the first checkpoint from which on every return is within ``converge_se`` standard errors of its last one; per
``--pair A:B`` the % gap of A's last evaluation to B's and Welch's t-test between them.

Written to --out-dir: returns.csv, summary.md, returns.png, and evals.jsonl (one line per evaluation: a rerun with
the same out dir skips the checkpoints already evaluated). Trailing ``key=value`` arguments are Hydra overrides of
conf/evaluate.yaml (e.g. task=long_jump device=cuda:0).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from codesign.experiments import common as C
from codesign.experiments import stats as S
from envs.errors import UserError
from envs.parkour_env import initial_xi
from parkour import api
from parkour.checkpoints import CHECKPOINT_RE, list_checkpoints
from parkour.runlog import figure, write_csv


def run_xi(run_dir: Path, xi: list[float] | None) -> list[float]:
    """The morphology a run trained on: --xi if given, else its config.yaml's (morphology.xi, or ξ = 1 for dr=none)."""
    if xi is not None:
        return [float(v) for v in xi]
    cfg_path = Path(run_dir) / "config.yaml"
    cfg = OmegaConf.load(cfg_path) if cfg_path.is_file() else None
    if cfg is None or (OmegaConf.select(cfg, "morphology.xi") is None and OmegaConf.select(cfg, "dr.mode") != "none"):
        raise UserError(f"{run_dir}: no config.yaml with a fixed morphology (morphology.xi or dr=none): pass --xi")
    return [float(v) for v in initial_xi(cfg, 1, np.random.default_rng(0))[0]]


def checkpoints_of(run_dir: Path, start: str | None) -> list[tuple[int, str]]:
    """(iteration, path) of every model_<it>.pt in run_dir, after the run's starting checkpoint as iteration 0."""
    found = [(int(CHECKPOINT_RE.match(p.name).group(1)), str(p)) for p in list_checkpoints(run_dir)]
    if start is not None:
        if not Path(start).is_file():
            raise UserError(f"--start checkpoint not found: {start}")
        # the start is the policy before any update; the run's model_0.pt (after its first update) gives way to it
        found = [(0, start)] + [(it, p) for it, p in found if it > 0]
    if not found:
        raise UserError(f"{run_dir}: no model_<it>.pt checkpoints")
    return found


def converged_at(its: list[int], means: list[float], stderrs: list[float], k: float) -> int | None:
    """The first iteration from which on every evaluated return is within k standard errors (of the difference) of
    the last one: where the run stops changing by more than the evaluation can tell. The last checkpoint when the
    one before it still differs (a run that has not converged by its end)."""
    if not its:
        return None
    last, se_last = means[-1], stderrs[-1]
    first = len(its) - 1
    for i in range(len(its) - 2, -1, -1):
        if abs(means[i] - last) > k * float(np.hypot(stderrs[i], se_last)):
            break
        first = i
    return its[first]


def evaluate_runs(runs: list[tuple[str, list[tuple[int, str]], list[float]]], overrides: list[str], robots: int,
                  settings: dict, evals_path: Path, log=print) -> dict[str, list[dict]]:
    """Every checkpoint of every run; one env per distinct ξ, restored before each evaluation."""
    done = C.read_done(evals_path, lambda r: (r["label"], r["checkpoint"]))
    ov = list(settings["overrides"] or []) + list(overrides) + [f"env.num_envs={robots}"]
    out: dict[str, list[dict]] = {lab: [] for lab, _, _ in runs}
    envs: dict[tuple, tuple] = {}
    for lab, cks, xi in runs:
        for it, ck in cks:
            rec = done.get((lab, ck))
            if rec is None:
                cfg = C.config_for(settings["job"], ov, ck)
                key = tuple(np.round(xi, 6))
                if key not in envs:
                    env = C.build_env(cfg, xi)
                    envs[key] = (env, C.EnvSnapshot(env))
                env, snap = envs[key]
                snap.restore(env)
                ev = api.evaluate(cfg, xi, ck, env=env)
                rec = {"label": lab, "checkpoint": ck, "iteration": it, "xi": xi, "task": ev["task"],
                       "returns": ev["returns"], **{k: ev[k] for k in ("mean_return", "stderr", "obstacles_cleared",
                                                                      "fall_rate", "goals_reached", "wall_s")}}
                with open(evals_path, "a") as f:
                    f.write(json.dumps(C.jsonable(rec)) + "\n")
                log(f"[checkpoint_returns] {lab} iteration {it}: return {ev['mean_return']:.2f} ± "
                    f"{ev['stderr']:.2f} ({ev['wall_s']:.0f} s)")
            out[lab].append(rec)
    return out


def summarize(results: dict[str, list[dict]], pairs: list[tuple[int, int]], k: float) -> tuple[list, list]:
    labels = list(results)
    runs = []
    for lab in labels:
        its = [r["iteration"] for r in results[lab]]
        means = [r["mean_return"] for r in results[lab]]
        ses = [r["stderr"] for r in results[lab]]
        runs.append({"label": lab, "iterations": its, "final": results[lab][-1],
                     "converged_at": converged_at(its, means, ses, k)})
    gaps = []
    for a, b in pairs:
        fa, fb = runs[a]["final"], runs[b]["final"]
        t, p = S.welch_t(fa["returns"], fb["returns"])
        gaps.append({"run": labels[a], "reference": labels[b], "run_final": fa["mean_return"],
                     "reference_final": fb["mean_return"], "gap_pct": S.pct_gap(fa["mean_return"], fb["mean_return"]),
                     "welch_t": t, "welch_p": p})
    return runs, gaps


def markdown(results: dict[str, list[dict]], runs: list, gaps: list, robots: int, k: float) -> str:
    lines = ["| run | ξ | task | iteration: return ± SE | converged at |", "|---|---|---|---|---|"]
    for r in runs:
        rows = results[r["label"]]
        pts = "; ".join(f"{x['iteration']}: {C.fmt(x['mean_return'])} ± {C.fmt(x['stderr'])}" for x in rows)
        xi = "[" + ", ".join(f"{v:.2f}" for v in rows[0]["xi"]) + "]"
        lines.append(f"| {r['label']} | {xi} | {rows[0]['task']} | {pts} | {r['converged_at']} |")
    for g in gaps:
        lines.append(f"\n{g['run']} against {g['reference']} at their last checkpoints: {C.fmt(g['run_final'])} vs "
                     f"{C.fmt(g['reference_final'])}, gap {C.fmt(g['gap_pct'])} % (Welch p = {C.fmt_p(g['welch_p'])})")
    note = (f"\nReturn = mean undiscounted return of {robots} robots, one deterministic episode each on the task's "
            f"fitness course; converged at = the first checkpoint from which on every return is within {k:g} standard "
            f"errors of the difference to the run's last (the last checkpoint: still changing at the end).\n")
    return "**Evaluation return at checkpoints** (paper Fig. 5)\n\n" + "\n".join(lines) + "\n" + note


def plot(results: dict[str, list[dict]], out: Path, title: str | None) -> None:
    with figure(out, "training iteration", "evaluation return (± SE over robots)", title) as ax:
        for lab, rows in results.items():
            ax.errorbar([r["iteration"] for r in rows], [r["mean_return"] for r in rows],
                        yerr=[r["stderr"] for r in rows], label=lab, marker="o", ms=4, capsize=3, lw=1.4)


def main(argv: list[str] | None = None) -> int:
    settings = C.load_settings("checkpoint_returns")
    ap = argparse.ArgumentParser(prog="python -m codesign.experiments.checkpoint_returns",
                                 description=__doc__.split("\n\n")[1], formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--run", action="append", required=True, metavar="LABEL=RUN_DIR", help="a run (repeat)")
    ap.add_argument("--start", action="append", default=[], metavar="LABEL=PATH",
                    help="the checkpoint run LABEL started from, evaluated as its iteration 0")
    ap.add_argument("--xi", nargs=4, type=float, metavar=("FT", "FS", "HT", "HS"),
                    help="the morphology of every run (default: each run's config.yaml morphology.xi)")
    ap.add_argument("--pair", action="append", default=[], metavar="A:B", help="compare A's last checkpoint to B's")
    ap.add_argument("--robots", type=int, default=int(settings["robots"]))
    ap.add_argument("--title")
    ap.add_argument("--out-dir", type=Path, default=Path(settings["out_dir"]))
    ap.add_argument("overrides", nargs="*", metavar="key=value", help="Hydra overrides of conf/evaluate.yaml")
    a = ap.parse_intermixed_args(argv)
    if a.robots < 1:
        ap.error("--robots must be >= 1")
    named = C.parse_labelled(a.run, "--run")
    labels = [lab for lab, _ in named]
    starts = dict(C.parse_labelled(a.start, "--start"))
    unknown = sorted(set(starts) - set(labels))
    if unknown:
        ap.error(f"--start names no --run label: {unknown} (runs: {labels})")
    pairs = C.parse_pairs(a.pair, labels)
    try:
        runs = [(lab, checkpoints_of(Path(d), starts.get(lab)), run_xi(Path(d), a.xi)) for lab, d in named]
        a.out_dir.mkdir(parents=True, exist_ok=True)
        results = evaluate_runs(runs, C.parse_overrides(a.overrides), a.robots, settings, a.out_dir / "evals.jsonl")
    except UserError as e:
        print(f"checkpoint_returns: error: {e}", file=sys.stderr)
        return 2
    k = float(settings["converge_se"])
    run_rows, gaps = summarize(results, pairs, k)
    table = markdown(results, run_rows, gaps, a.robots, k)
    (a.out_dir / "summary.md").write_text(table)
    write_csv(a.out_dir / "returns.csv", ["run", "iteration", "mean_return", "stderr", "obstacles_cleared",
                                          "fall_rate", "goals_reached", "checkpoint"],
              [[lab, r["iteration"], r["mean_return"], r["stderr"], r["obstacles_cleared"], r["fall_rate"],
                r["goals_reached"], r["checkpoint"]] for lab, rows in results.items() for r in rows])
    plot(results, a.out_dir / "returns.png", a.title)
    print(table)
    print(f"[checkpoint_returns] wrote {a.out_dir}/summary.md, returns.csv, returns.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
