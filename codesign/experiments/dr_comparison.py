"""``python -m codesign.experiments.dr_comparison --checkpoint spatial=P --checkpoint temporal=P --checkpoint none=P``

The paper's Table II: every policy is evaluated with the project's fitness (parkour.api.evaluate: N robots of one ξ,
one deterministic episode each, mean undiscounted return) on the same ``--num-morphologies`` random morphologies
ξ ~ U(morphology.bounds)^4 (seeded). Reported per policy: mean ± standard error of the per-morphology fitness; the
first policy is compared with each other one by Welch's t-test (scipy.stats.ttest_ind, equal_var=False, as the
brief asks) and, because every policy sees the same ξ_i, by a paired t-test too. A label given to several
checkpoints makes them seeds of one policy (as in ``levels``): a ξ's fitness is then the mean over the seeds, and
with two or more seeds on both sides the seed means are compared by Welch's t-test as well. ``--robots-per-xi K``
runs all morphologies of a policy in one simulation instead (parkour.api.evaluate_many: K robots per ξ, K = the
terrain's rows puts each ξ once on every level), one build and one episode per policy where the default takes one
per ξ.

Written to --out-dir: table.md, per_morphology.csv, results.json, and evals.jsonl (one line per evaluation): a
rerun with the same out dir, checkpoints, morphologies and overrides skips the evaluations already there, so a
long comparison survives being cut into several commands. Trailing ``key=value`` arguments are Hydra overrides of
conf/evaluate.yaml (e.g. device=cuda:0 env.num_envs=256 task=parkour experiment=smoke).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from codesign.experiments import common as C
from codesign.experiments import stats as S
from envs.errors import UserError
from parkour import api
from parkour.runlog import write_csv


def _identity(label, ckpt, j, xi) -> tuple:
    return (label, str(ckpt), int(j), tuple(np.round(np.asarray(xi, dtype=float), 6).tolist()))


def _check_meta(out_dir: Path, meta: dict) -> None:
    """An out dir holds one comparison: refuse to mix evaluations made under other overrides into it."""
    p = out_dir / "meta.json"
    if p.is_file():
        old = json.loads(p.read_text())
        for key in ("overrides", "bounds", "num_envs", "task", "robots_per_xi"):
            if old.get(key) != meta.get(key):
                raise SystemExit(f"error: {out_dir} holds a comparison with {key}={old.get(key)!r}, this one has "
                                 f"{meta.get(key)!r}: pass another --out-dir")
    C.write_json(p, meta)


def pool_seeds(run_labels: list[str], run_fitness: list[np.ndarray]) -> tuple[list[str], dict, dict]:
    """Runs that share a label are seeds of one policy: (labels in first-seen order, per-ξ fitness averaged over
    each label's seeds, each label's per-seed mean fitness)."""
    groups = C.group_by_label(run_labels, [np.asarray(f, dtype=np.float64) for f in run_fitness])
    fitness = {lab: np.mean(np.vstack(runs), axis=0) for lab, runs in groups.items()}
    seed_means = {lab: [S.mean_stderr(f)[0] for f in runs] for lab, runs in groups.items()}
    return list(groups), fitness, seed_means


def summarize(labels: list[str], fitness: dict[str, np.ndarray], seed_means: dict | None = None) -> dict:
    """Per policy mean ± SE over the morphologies; the first policy t-tested against each other one. With
    seed_means (pool_seeds), each row also gives its seeds' means and, where both sides have two or more seeds,
    Welch's t-test over the seed means."""
    ref = labels[0]
    out = {}
    for lab in labels:
        f = fitness[lab]
        m, se = S.mean_stderr(f)
        row = {"mean": m, "stderr": se, "n": int(np.isfinite(f).sum())}
        if seed_means is not None:
            row["seeds"], row["seed_means"] = len(seed_means[lab]), list(seed_means[lab])
        if lab != ref:
            row["welch_t"], row["welch_p"] = S.welch_t(fitness[ref], f)
            row["paired_t"], row["paired_p"] = S.paired_t(fitness[ref], f)
            if seed_means is not None and min(len(seed_means[ref]), len(seed_means[lab])) >= 2:
                row["seed_welch_t"], row["seed_welch_p"] = S.welch_t(seed_means[ref], seed_means[lab])
        out[lab] = row
    return out


def markdown_table(labels: list[str], summary: dict, meta: dict, title: str) -> str:
    ref = labels[0]
    head = "| | " + " | ".join(labels) + " |\n|---|" + "---|" * len(labels) + "\n"
    cells = lambda f: " | ".join(f(summary[lab], lab) for lab in labels)  # noqa: E731
    rows = [
        ("Mean value ± SE", lambda r, lab: f"{C.fmt(r['mean'])} ± {C.fmt(r['stderr'])}"),
        (f"P-value vs {ref} (Welch)", lambda r, lab: "—" if lab == ref else C.fmt_p(r["welch_p"])),
        (f"t vs {ref} (Welch)", lambda r, lab: "—" if lab == ref else C.fmt(r["welch_t"])),
        (f"P-value vs {ref} (paired)", lambda r, lab: "—" if lab == ref else C.fmt_p(r["paired_p"])),
        ("morphologies", lambda r, lab: str(r["n"])),
    ]
    seeded = any(summary[lab].get("seeds", 1) > 1 for lab in labels)
    if seeded:
        rows += [
            ("seeds", lambda r, lab: str(r["seeds"])),
            ("Mean value per seed", lambda r, lab: ", ".join(C.fmt(v) for v in r["seed_means"])),
            (f"P-value vs {ref} (Welch over the seed means)",
             lambda r, lab: "—" if lab == ref or "seed_welch_p" not in r else C.fmt_p(r["seed_welch_p"])),
        ]
    body = "".join(f"| {name} | {cells(f)} |\n" for name, f in rows)
    note = (f"\nFitness = mean undiscounted return of {meta['num_envs']} robots per ξ (task={meta['task']}), "
            f"{meta['num_morphologies']} morphologies ξ ~ U{tuple(meta['bounds'])}^4 (seed {meta['xi_seed']})"
            + ("; a policy with several seeds: per ξ the mean over its seeds" if seeded else "")
            + f"; two-sided tests, α = {meta['alpha']}.\n")
    return f"**{title}**\n\n" + head + body + note


def _column(checkpoints: list[tuple[str, str]], i: int) -> str:
    """A run's name in the CSV and timings: its label, numbered (label_1, label_2, ...) where seeds share it."""
    lab = checkpoints[i][0]
    same = [k for k, (other, _) in enumerate(checkpoints) if other == lab]
    return lab if len(same) == 1 else f"{lab}_{same.index(i) + 1}"


def _record(lab, ck, j, xi, ev: dict) -> dict:
    return {"label": lab, "checkpoint": str(ck), "index": j, "xi": [float(v) for v in xi],
            **{k: ev[k] for k in ("mean_return", "stderr", "goals_reached", "goal_fraction", "fall_rate",
                                  "mean_episode_length", "episodes", "wall_s") if k in ev}}


def _batched(cfg, xis, ck, robots_per_xi: int) -> list[dict]:
    """Every ξ of one policy in one simulation (parkour.api.evaluate_many): one record per ξ."""
    ev = api.evaluate_many(cfg, xis, ck, robots_per_xi)
    return [{"mean_return": ev["fitness"][j], "stderr": ev["stderr"][j], "goals_reached": ev["goals_reached"][j],
             "fall_rate": ev["fall_rate"][j], "episodes": ev["robots_per_xi"], "wall_s": ev["wall_s"] / len(xis)}
            for j in range(len(xis))]


def run(checkpoints: list[tuple[str, str]], num_morphologies: int, overrides: list[str], out_dir: Path,
        xi_seed: int, settings: dict, log=print, robots_per_xi: int | None = None, title: str | None = None) -> dict:
    """robots_per_xi None: one evaluation of env.num_envs robots per ξ (api.evaluate); K: every ξ of a policy in
    one simulation, K robots each (api.evaluate_many)."""
    out_dir = Path(out_dir)
    job = settings["job"]
    ov = list(settings["overrides"] or []) + list(overrides)
    cfgs = [C.config_for(job, ov, ck) for _, ck in checkpoints]
    base = cfgs[0]
    bounds = [float(v) for v in base.morphology.bounds]
    xis = C.sample_xi(num_morphologies, bounds, xi_seed)
    per_xi = int(base.env.num_envs) if robots_per_xi is None else int(robots_per_xi)
    meta = {"overrides": ov, "bounds": bounds, "num_envs": per_xi, "task": str(base.task.name),
            "robots_per_xi": robots_per_xi,
            "num_morphologies": int(num_morphologies), "xi_seed": int(xi_seed),
            "alpha": float(settings["alpha"]), "checkpoints": [list(c) for c in checkpoints], "xi": xis.tolist()}
    out_dir.mkdir(parents=True, exist_ok=True)
    _check_meta(out_dir, meta)
    evals_path = out_dir / "evals.jsonl"
    done = C.read_done(evals_path, lambda r: _identity(r["label"], r["checkpoint"], r["index"], r["xi"]))

    env = snap = None
    fitness = [np.full(num_morphologies, np.nan) for _ in checkpoints]
    rows = [[None] * num_morphologies for _ in checkpoints]
    timing = {}
    columns = [_column(checkpoints, i) for i in range(len(checkpoints))]
    for i, (lab, ck) in enumerate(checkpoints):
        t0, n_new = time.perf_counter(), 0
        if robots_per_xi is not None and any(_identity(lab, ck, j, xi) not in done for j, xi in enumerate(xis)):
            with open(evals_path, "a") as f:
                for j, ev in enumerate(_batched(cfgs[i], xis, ck, robots_per_xi)):
                    rec = _record(lab, ck, j, xis[j], ev)
                    f.write(json.dumps(C.jsonable(rec)) + "\n")
                    done[_identity(lab, ck, j, xis[j])] = rec
            n_new = len(xis)
            log(f"[dr_comparison] {lab}: {len(xis)} ξ x {robots_per_xi} robots in one simulation, mean fitness "
                f"{np.mean([done[_identity(lab, ck, j, x)]['mean_return'] for j, x in enumerate(xis)]):.3f}")
        for j, xi in enumerate(xis):
            key = _identity(lab, ck, j, xi)
            if key not in done:
                if env is None:  # built lazily: a finished comparison is re-summarized without a simulator
                    env = C.build_env(base, xis[0])
                    snap = C.EnvSnapshot(env)
                snap.restore(env)
                ev = api.evaluate(cfgs[i], xi, ck, env=env)
                rec = _record(lab, ck, j, xi, ev)
                with open(evals_path, "a") as f:
                    f.write(json.dumps(C.jsonable(rec)) + "\n")
                done[key] = rec
                n_new += 1
                log(f"[dr_comparison] {lab} ξ{j} = {np.round(xi, 3).tolist()}: fitness {ev['mean_return']:.3f} "
                    f"± {ev['stderr']:.3f}")
            rows[i][j] = done[key]
            fitness[i][j] = done[key]["mean_return"]
        timing[columns[i]] = {"evaluated": n_new, "wall_s": time.perf_counter() - t0}

    labels, arm_fitness, seed_means = pool_seeds([lab for lab, _ in checkpoints], fitness)
    seeded = len(labels) < len(checkpoints)
    summary = summarize(labels, arm_fitness, seed_means if seeded else None)
    table = markdown_table(labels, summary, meta, title or settings["title"])
    (out_dir / "table.md").write_text(table)
    header = ["index", "xi_front_thigh", "xi_front_shank", "xi_hind_thigh", "xi_hind_shank"]
    for col in columns:
        header += [f"{col}_fitness", f"{col}_stderr", f"{col}_goals_reached", f"{col}_fall_rate"]
    pooled = [lab for lab in labels if lab not in columns]  # several seeds: their per-ξ mean as well
    header += [f"{lab}_fitness" for lab in pooled]
    csv_rows = []
    for j, xi in enumerate(xis):
        r = [j, *[float(v) for v in xi]]
        for i in range(len(checkpoints)):
            e = rows[i][j]
            r += [e["mean_return"], e["stderr"], e["goals_reached"], e["fall_rate"]]
        csv_rows.append(r + [float(arm_fitness[lab][j]) for lab in pooled])
    write_csv(out_dir / "per_morphology.csv", header, csv_rows)
    result = {**meta, "summary": summary, "fitness": {k: v.tolist() for k, v in arm_fitness.items()},
              "timing": timing}
    if seeded:
        result["fitness_per_run"] = {col: f.tolist() for col, f in zip(columns, fitness)}
    C.write_json(out_dir / "results.json", result)
    log(table)
    log(f"[dr_comparison] wrote {out_dir}/table.md, per_morphology.csv, results.json")
    return result


def main(argv: list[str] | None = None) -> int:
    settings = C.load_settings("dr_comparison")
    ap = argparse.ArgumentParser(prog="python -m codesign.experiments.dr_comparison",
                                 description=__doc__.split("\n\n")[1], formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--checkpoint", action="append", required=True, metavar="LABEL=PATH",
                    help="a policy to compare (repeat; the first label is the reference of the t-tests; a label "
                         "repeated with other checkpoints gives that policy's seeds)")
    ap.add_argument("--num-morphologies", type=int, default=int(settings["num_morphologies"]))
    ap.add_argument("--xi-seed", type=int, default=int(settings["xi_seed"]))
    ap.add_argument("--out-dir", type=Path, default=Path(settings["out_dir"]))
    ap.add_argument("--robots-per-xi", type=int, default=settings["robots_per_xi"],
                    help="every ξ of a policy in one simulation, this many robots each (default: one evaluation of "
                         "env.num_envs robots per ξ)")
    ap.add_argument("--title", default=settings["title"], help="the table's heading")
    ap.add_argument("overrides", nargs="*", metavar="key=value", help="Hydra overrides of conf/evaluate.yaml")
    a = ap.parse_intermixed_args(argv)
    cks = C.parse_labelled(a.checkpoint, repeats=True)
    if len({lab for lab, _ in cks}) < 2:
        ap.error("give at least two policies (two labels of --checkpoint LABEL=PATH) to compare")
    if a.num_morphologies < 2:
        ap.error("--num-morphologies must be >= 2 (a t-test needs two values per policy)")

    try:
        run(cks, a.num_morphologies, C.parse_overrides(a.overrides), a.out_dir, a.xi_seed, settings,
            robots_per_xi=a.robots_per_xi, title=a.title)
    except UserError as e:
        print(f"dr_comparison: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
