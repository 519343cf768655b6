"""``python -m codesign.experiments.curves RUN_DIR [RUN_DIR ...] --labels A B ... --out curves.png``

Reward curves against training iteration (paper Fig. 4: D-Reg / A-Reg / Normal / PPG; Fig. 5: fine-tuning vs
standard training). Each run's curve is read from its progress.jsonl (one row per iteration, key --metric), or, if
it has none, from its tensorboard event files (tag --tag). Printed and written as CSV (--csv, default next to
--out): per run the mean of the last K rewards and the iteration at which it starts converging, and for each
--pair A:B the % gap of A's last-K mean relative to B's (paper: fine-tuning vs standard, 2.88 % and 2.08 %).
``--export-csv DIR`` also writes every tensorboard scalar of each run to DIR/<label>.scalars.csv (wide: one row
per iteration, one column per tag; the tags rsl-rl logs against elapsed seconds to DIR/<label>.scalars.time.csv).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

from codesign.experiments import common as C
from codesign.experiments import stats as S
from parkour.runlog import export_scalars, plot, read_curve, training_seconds, write_csv


def summarize(labels, curves, last_k: int, frac: float, window: int, pairs, seconds=None) -> tuple[list, list]:
    runs = []
    seconds = seconds or [math.nan] * len(labels)
    for lab, (its, v, src), sec in zip(labels, curves, seconds):
        final = S.last_k_mean(v, last_k)
        runs.append({"label": lab, "source": src, "iterations": int(its[-1] + 1) if its.size else 0,
                     "points": int(v.size), "last_k": int(min(last_k, v.size)), "last_k_mean": final,
                     "max": float(v.max()) if v.size else math.nan,
                     "converged_at": S.convergence_iteration(its, v, final, frac, window), "train_s": sec})
    gaps = []
    for a, b in pairs:
        ra, rb = runs[a], runs[b]
        gaps.append({"run": ra["label"], "reference": rb["label"], "run_mean": ra["last_k_mean"],
                     "reference_mean": rb["last_k_mean"], "gap_pct": S.pct_gap(ra["last_k_mean"], rb["last_k_mean"]),
                     "abs_gap_pct": abs(S.pct_gap(ra["last_k_mean"], rb["last_k_mean"]))})
    return runs, gaps


def main(argv: list[str] | None = None) -> int:
    st = C.load_settings("curves")
    ap = argparse.ArgumentParser(prog="python -m codesign.experiments.curves", description=__doc__.split("\n\n")[1],
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("run_dirs", nargs="+", type=Path, metavar="RUN_DIR")
    ap.add_argument("--labels", nargs="+", help="one per run (default: the run dir names)")
    ap.add_argument("--out", type=Path, help="PNG of the curves")
    ap.add_argument("--csv", type=Path, help="summary CSV (default: --out with .csv; none without --out)")
    ap.add_argument("--pair", action="append", default=[], metavar="RUN:REF",
                    help="%% gap of RUN's last-K mean relative to REF's (labels or indices; repeat)")
    ap.add_argument("--last-k", type=int, default=int(st["last_k"]))
    ap.add_argument("--metric", default=st["metric"], help="progress.jsonl key")
    ap.add_argument("--tag", default=st["tensorboard_tag"], help="tensorboard tag (fallback)")
    ap.add_argument("--smooth", type=int, default=int(st["smooth"]), help="moving average window of the plot")
    ap.add_argument("--title")
    ap.add_argument("--export-csv", type=Path, metavar="DIR", help="write DIR/<label>.scalars.csv per run")
    a = ap.parse_intermixed_args(argv)
    labels = a.labels or [p.name for p in a.run_dirs]
    if len(labels) != len(a.run_dirs):
        ap.error(f"{len(a.run_dirs)} run dirs but {len(labels)} labels")
    if len(set(labels)) != len(labels):
        ap.error(f"labels must be distinct: {labels}")
    if a.last_k < 1:
        ap.error("--last-k must be >= 1")
    pairs = C.parse_pairs(a.pair, labels)
    curves = [read_curve(d, a.metric, a.tag) for d in a.run_dirs]
    runs, gaps = summarize(labels, curves, a.last_k, float(st["converge_frac"]), int(st["converge_window"]), pairs,
                           [training_seconds(d) for d in a.run_dirs])

    for r in runs:
        print(f"{r['label']:>20s}: {r['points']} points ({r['source']}), mean of the last {r['last_k']} "
              f"{a.metric} = {C.fmt(r['last_k_mean'], 4)}, converging from iteration {r['converged_at']}, "
              f"training time {C.fmt(r['train_s'], 1)} s")
    for g in gaps:
        print(f"{g['run']} vs {g['reference']}: {C.fmt(g['run_mean'], 4)} vs {C.fmt(g['reference_mean'], 4)} "
              f"-> gap {C.fmt(g['gap_pct'])} % (|gap| {C.fmt(g['abs_gap_pct'])} %)")
    if a.out:
        plot(labels, curves, a.out, a.smooth, a.metric, a.title)
        print(f"[curves] {a.out}")
    csv_path = a.csv or (a.out.with_suffix(".csv") if a.out else None)
    if csv_path:
        rows = [["run", r["label"], "", r["source"], r["iterations"], r["points"], r["last_k"], r["last_k_mean"],
                 "", "", r["max"], r["converged_at"], r["train_s"]] for r in runs]
        rows += [["gap", g["run"], g["reference"], "", "", "", a.last_k, g["run_mean"], g["reference_mean"],
                  g["gap_pct"], "", "", ""] for g in gaps]
        write_csv(csv_path, ["kind", "label", "reference", "source", "iterations", "points", "last_k",
                             "last_k_mean", "reference_last_k_mean", "gap_pct", "max", "converged_at", "train_s"],
                  rows)
        print(f"[curves] {csv_path}")
    if a.export_csv:
        for lab, d in zip(labels, a.run_dirs):
            if not list(Path(d).glob("events.out.tfevents.*")):
                print(f"[curves] {d}: no tensorboard event files, nothing to export", file=sys.stderr)
                continue
            p = Path(a.export_csv) / f"{re.sub(r'[^A-Za-z0-9_.-]+', '_', lab)}.scalars.csv"
            n = export_scalars(d, p)
            print(f"[curves] {p} ({n} steps)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
