"""``python -m codesign.experiments.levels RUN_DIR [RUN_DIR ...] --labels A A B B [--at 200 400] [--window 20]
[--out table.md] [--csv table.csv]``

Pre-training recipes (e.g. Fig. 4's regularization arms) compared on what their robots learnt at matched
iterations; runs with the same label are seeds of one arm. At each mark N of --at (N iterations done, as the
runner prints "it N/total") each run's progress.jsonl is averaged over its last --window iterations up to N: the
curriculum level of each tile type, the fraction of parked robots, the mean reward, and parkour.ablate's score (the
mean level over the types minus parked_weight of conf/experiments/ablate.yaml x the parked fraction). Per arm: the
mean over its seeds ± their standard error (no ± with one seed); "seeds" counts the seeds that reached the mark, and
a cell no seed has a value for reads "–".
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from codesign.experiments import common as C
from codesign.experiments import stats as S
from parkour.runlog import progress_file, progress_rows, window_mean, write_csv

DASH = "–"


def at_mark(rows: list[dict], mark: int, window: int, types, parked_weight: float) -> dict | None:
    """One run's values after ``mark`` iterations (0-based ``it`` up to mark-1); None if it has not got there."""
    if not rows or int(rows[-1]["it"]) + 1 < mark:
        return None
    mean = lambda key: window_mean(rows, key, mark - 1, window)  # noqa: E731
    v = {t: mean(f"episode/level/{t}") for t in types}
    v["parked"] = mean("episode/parked")
    v["return"] = mean("mean_reward")
    v["score"] = sum(v[t] for t in types) / len(types) - parked_weight * v["parked"]
    return v


def summarize(labels, runs, marks, window: int, types, parked_weight: float) -> list[dict]:
    """One row per (mark, arm), arms in the order of their first run: {arm, seeds, runs, iteration,
    values: {column: [per-seed values of the seeds that reached the mark]}}."""
    arms = C.group_by_label(labels, runs)
    cols = [*types, "parked", "return", "score"]
    out = []
    for mark in marks:
        for arm, seeds in arms.items():
            got = [v for v in (at_mark(r, mark, window, types, parked_weight) for r in seeds) if v is not None]
            out.append({"arm": arm, "seeds": len(got), "runs": len(seeds), "iteration": mark,
                        "values": {c: [v[c] for v in got] for c in cols}})
    return out


def mean_se(values) -> tuple[float, float]:
    """Mean and standard error of the finite values; the error is nan below two (one seed has no spread)."""
    mean, se = S.mean_stderr(values)
    return mean, se if sum(math.isfinite(x) for x in values) > 1 else math.nan


def cell(values, digits: int = 2, scale: float = 1.0) -> str:
    mean, se = mean_se([x * scale for x in values])
    if not math.isfinite(mean):
        return DASH
    return f"{mean:.{digits}f}" if not math.isfinite(se) else f"{mean:.{digits}f} ± {se:.{digits}f}"


def markdown(table: list[dict], types, window: int) -> str:
    head = ["arm", "seeds", "iteration", *types, "parked %", "return", "score"]
    lines = [f"Mean over the last {window} iterations up to each mark; ± the standard error over seeds.", "",
             "| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in table:
        v = r["values"]
        seeds = f"{r['seeds']}" if r["seeds"] == r["runs"] else f"{r['seeds']} of {r['runs']}"
        cells = [r["arm"], seeds, str(r["iteration"]), *[cell(v[t]) for t in types], cell(v["parked"], 1, 100.0),
                 cell(v["return"]), cell(v["score"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def csv_rows(table: list[dict], types) -> tuple[list[str], list[list]]:
    cols = [*types, "parked", "return", "score"]
    header = ["arm", "seeds", "runs", "iteration", *[f"{c}{s}" for c in cols for s in ("", "_se")]]
    rows = []
    for r in table:
        stats = [mean_se(r["values"][c]) for c in cols]
        rows.append([r["arm"], r["seeds"], r["runs"], r["iteration"], *[x for ms in stats for x in ms]])
    return header, rows


def main(argv: list[str] | None = None) -> int:
    st = C.load_settings("levels")
    parked_weight = float(C.load_settings("ablate")["parked_weight"])
    ap = argparse.ArgumentParser(prog="python -m codesign.experiments.levels", description=__doc__.split("\n\n")[1],
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("run_dirs", nargs="+", type=Path, metavar="RUN_DIR")
    ap.add_argument("--labels", nargs="+", help="the arm of each run; repeated labels are seeds of one arm "
                                                "(default: the run dir names)")
    ap.add_argument("--at", nargs="+", type=int, default=list(st["at"]), metavar="N", help="marks: iterations done")
    ap.add_argument("--window", type=int, default=int(st["window"]), help="iterations averaged up to each mark")
    ap.add_argument("--out", type=Path, help="markdown table")
    ap.add_argument("--csv", type=Path, help="the table as CSV (mean and standard error columns)")
    a = ap.parse_intermixed_args(argv)
    labels = a.labels or [p.name for p in a.run_dirs]
    if len(labels) != len(a.run_dirs):
        raise SystemExit(f"error: {len(a.run_dirs)} run dirs but {len(labels)} labels (one label per run)")
    if a.window < 1 or any(m < 1 for m in a.at):
        raise SystemExit("error: --window and every --at mark must be >= 1")
    missing = [str(d) for d in a.run_dirs if progress_file(d) is None]
    if missing:
        raise SystemExit(f"error: no progress.jsonl in {', '.join(missing)}")
    types = list(st["types"])
    table = summarize(labels, [progress_rows(d) for d in a.run_dirs], a.at, a.window, types, parked_weight)
    text = markdown(table, types, a.window)
    print(text, end="")
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text)
        print(f"[levels] {a.out}")
    if a.csv:
        write_csv(a.csv, *csv_rows(table, types))
        print(f"[levels] {a.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
