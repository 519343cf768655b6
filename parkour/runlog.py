"""Reading and plotting a parkour run dir's logs: progress.jsonl, tensorboard events.

The run-dir log readers and writers that :mod:`parkour.ship` needs and that the experiment CLIs
(:mod:`codesign.experiments.curves`) build on: per-iteration metrics from progress.jsonl (or, without one, from the
tensorboard event files), the training time, every tensorboard scalar as a wide CSV, and the reward-curve plot.
"""

from __future__ import annotations

import contextlib
import csv
import gzip
import json
import math
from pathlib import Path

import numpy as np
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from parkour.fileio import atomic_open


def trim_progress(run_dir: Path, last_it: int) -> int:
    """Before a resume from the checkpoint of iteration ``last_it``: the progress.jsonl rows of later iterations
    (logged after that checkpoint by the run that was killed, and about to be trained again) move to
    progress.superseded.jsonl, so the log holds each iteration once. Returns how many rows moved."""
    path = Path(run_dir) / "progress.jsonl"
    if not path.is_file():
        return 0
    keep, later = [], []
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:  # a line cut by the kill
            later.append(line)
            continue
        (keep if int(row.get("it", -1)) <= last_it else later).append(line)
    if later:
        with open(Path(run_dir) / "progress.superseded.jsonl", "a") as f:
            f.write("".join(f"{ln}\n" for ln in later))
        with atomic_open(path) as f:
            f.write("".join(f"{ln}\n" for ln in keep))
    return len(later)


def progress_file(run_dir: Path) -> Path | None:
    """run_dir's progress log: progress.jsonl as a run writes it, else progress.jsonl.gz as a shipped or archived
    run keeps it (checkpoints/generalist, docs/records); None without either."""
    for name in ("progress.jsonl", "progress.jsonl.gz"):
        if (Path(run_dir) / name).is_file():
            return Path(run_dir) / name
    return None


def progress_rows(run_dir: Path, metric: str | None = None) -> list[dict]:
    """The rows of run_dir's progress log (progress_file; with ``metric``: those where it is not null), one per
    iteration in order: a resumed run may have appended an iteration twice (the last such row of an iteration wins),
    and a line cut by a kill mid-write is skipped."""
    path = progress_file(run_dir)
    if path is None:
        raise FileNotFoundError(f"no progress.jsonl in {run_dir}")
    text = gzip.decompress(path.read_bytes()).decode() if path.suffix == ".gz" else path.read_text()
    by_it = {}
    for line in text.splitlines():
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if "it" in row and (metric is None or row.get(metric) is not None):
            by_it[int(row["it"])] = row
    return [by_it[i] for i in sorted(by_it)]


def window_mean(rows: list[dict], key: str, upto: int, window: int) -> float:
    """Mean of ``key`` over the progress rows of iterations upto-window < it <= upto (the last ``window`` up to
    ``upto``), its null values skipped; nan if none is left."""
    v = [float(r[key]) for r in rows if upto - window < int(r["it"]) <= upto and r.get(key) is not None]
    return sum(v) / len(v) if v else math.nan


def read_progress(run_dir: Path, metric: str) -> tuple[np.ndarray, np.ndarray]:
    """(iterations, values) from run_dir/progress.jsonl; rows whose metric is null (no episode finished yet) are
    skipped."""
    rows = progress_rows(run_dir, metric)
    return (np.array([int(r["it"]) for r in rows], dtype=np.int64),
            np.array([float(r[metric]) for r in rows], dtype=np.float64))


def training_seconds(run_dir: Path) -> float:
    """Collection + learning time summed over the iterations of progress.jsonl (paper Sec. III-B compares the DR
    methods' training times); nan without a progress log."""
    if progress_file(run_dir) is None:
        return math.nan
    return float(sum(float(r.get("collect_s") or 0.0) + float(r.get("learn_s") or 0.0)
                     for r in progress_rows(run_dir)))


def _accumulator(run_dir: Path):
    ea = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})  # 0 = keep every point
    ea.Reload()
    return ea


def read_tensorboard(run_dir: Path, tag: str) -> tuple[np.ndarray, np.ndarray]:
    ea = _accumulator(run_dir)
    tags = ea.Tags().get("scalars", [])
    if tag not in tags:
        raise SystemExit(f"error: {run_dir} has no progress.jsonl and its tensorboard events have no tag {tag!r} "
                         f"(tags: {', '.join(tags[:12])}{'...' if len(tags) > 12 else ''})")
    by_step = {int(e.step): float(e.value) for e in ea.Scalars(tag)}
    its = np.array(sorted(by_step), dtype=np.int64)
    return its, np.array([by_step[i] for i in its], dtype=np.float64)


def read_curve(run_dir: Path, metric: str, tag: str) -> tuple[np.ndarray, np.ndarray, str]:
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise SystemExit(f"error: run dir not found: {run_dir}")
    log = progress_file(run_dir)
    if log is not None:
        its, v = read_progress(run_dir, metric)
        return its, v, log.name
    if not list(run_dir.glob("events.out.tfevents.*")):
        raise SystemExit(f"error: {run_dir} has neither progress.jsonl nor tensorboard event files")
    its, v = read_tensorboard(run_dir, tag)
    return its, v, "tensorboard"


def _wide(ea, tags) -> list[list]:
    table, wall = {}, {}
    for t in tags:
        for e in ea.Scalars(t):
            table.setdefault(int(e.step), {})[t] = float(e.value)
            wall.setdefault(int(e.step), float(e.wall_time))
    return [[s, wall[s], *[table[s].get(t, math.nan) for t in tags]] for s in sorted(table)]


def export_scalars(run_dir: Path, out_csv: Path) -> int:
    """Every tensorboard scalar of run_dir as a wide CSV (step, wall_time, one column per tag); returns #rows.
    rsl-rl logs its ".../time" tags against elapsed seconds, not iterations: those go to <out>.time.csv."""
    ea = _accumulator(Path(run_dir))
    tags = sorted(ea.Tags().get("scalars", []))
    by_it = [t for t in tags if not t.endswith("/time")]
    by_s = [t for t in tags if t.endswith("/time")]
    rows = _wide(ea, by_it)
    write_csv(Path(out_csv), ["step", "wall_time", *by_it], rows)
    if by_s:
        write_csv(Path(out_csv).with_suffix(".time.csv"), ["seconds", "wall_time", *by_s], _wide(ea, by_s))
    return len(rows)


# ---------------------------------------------------------------------------------------------------------- writers
def write_csv(path: Path, header: list[str], rows: list[list]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path, newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in rows:
            w.writerow(["" if (isinstance(v, float) and not math.isfinite(v)) else v for v in r])


# ---------------------------------------------------------------------------------------------------------- plotting
def moving_average(values, window: int) -> np.ndarray:
    """Trailing moving average (the first window-1 points average what exists so far); window 1 = identity."""
    v = np.asarray(values, dtype=np.float64)
    w = max(1, int(window))
    if w == 1 or v.size == 0:
        return v.copy()
    c = np.cumsum(np.insert(v, 0, 0.0))
    idx = np.arange(1, v.size + 1)
    lo = np.maximum(idx - w, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def break_at_gaps(its, *series) -> tuple[np.ndarray, ...]:
    """its and each series with a NaN inserted wherever iterations are missing (e.g. a log whose last rows were lost),
    so a plotted line stops there instead of drawing a straight segment across the gap."""
    its = np.asarray(its, dtype=np.float64)
    at = np.flatnonzero(np.diff(its) > 1) + 1
    return tuple(np.insert(np.asarray(a, dtype=np.float64), at, np.nan) for a in (its, *series))


@contextlib.contextmanager
def figure(out: Path, xlabel: str, ylabel: str, title: str | None):
    """The axes of one line plot, saved to ``out`` (PNG) with its labels, grid and legend when the block ends."""
    import matplotlib  # about 0.7 s to import: only the plots need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2), layout="constrained")
    try:
        yield ax
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        if title:
            ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend()
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=130)
    finally:
        plt.close(fig)


def plot(labels, curves, out: Path, smooth: int, ylabel: str, title: str | None) -> None:
    with figure(out, "iteration", ylabel, title) as ax:
        for lab, (its, v, _) in zip(labels, curves):
            x, y, raw = break_at_gaps(its, moving_average(v, smooth), v)
            line, = ax.plot(x, y, label=lab, lw=1.4)
            if smooth > 1:  # the raw curve faintly behind the smoothed one
                ax.plot(x, raw, color=line.get_color(), alpha=0.2, lw=0.8)
