"""``python -m parkour.ablate --out DIR --variant NAME "OVERRIDES" [--variant ...] [--common "OVERRIDES"]``

Pre-training recipes side by side on one machine (e.g. one GPU), each a ``parkour.pretrain`` run in DIR/NAME with
the common overrides plus its own. After ``--select-after-s`` seconds (or once every run has logged
``--select-at-iteration`` iterations) each run is scored on what its robots learnt, from its progress.jsonl: the
mean curriculum level over the obstacle types minus ``parked_weight`` x the fraction of parked robots, averaged over
the last ``window`` iterations up to the slowest run's latest (conf/experiments/ablate.yaml). DIR/selection.json
holds the scores; the other runs are stopped (SIGTERM: each saves its last iteration), and the best one trains on
to its runner.max_iterations (``--keep-all``: all of them do), or until ``--stop-all-after-s``. A stopped run
continues with ``python -m parkour.pretrain resume=true hydra.run.dir=DIR/NAME``. Ctrl-C stops every run the same
way.
"""

from __future__ import annotations

import argparse
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

from envs.config import compose
from envs.errors import UserError
from parkour.fileio import atomic_write_json
from parkour.job_config import check_values
from parkour.runlog import progress_file, progress_rows


def read_rows(run_dir: Path) -> list[dict]:
    """A run's progress rows so far ([] before its first iteration)."""
    return progress_rows(run_dir) if progress_file(run_dir) is not None else []


def score(rows_by_run: dict, types, parked_weight: float, window: int) -> dict:
    """{name: {score, iterations, scored: [first, last], level: {type: mean}, parked}} (module docstring)."""
    alive = {n: r for n, r in rows_by_run.items() if r}
    if not alive:
        return {}
    upto = min(r[-1]["it"] for r in alive.values())
    out = {}
    for name, rows in alive.items():
        last = [x for x in rows if upto - window < x["it"] <= upto]
        mean = lambda k: sum(float(x.get(k) or 0.0) for x in last) / len(last)  # noqa: E731
        level = {t: mean(f"episode/level/{t}") for t in types}
        parked = mean("episode/parked")
        out[name] = {"score": sum(level.values()) / len(types) - parked_weight * parked,
                     "iterations": rows[-1]["it"] + 1, "scored": [last[0]["it"], last[-1]["it"]], "level": level,
                     "parked": parked, "mean_reward": mean("mean_reward")}
    return out


def table(scores: dict) -> str:
    lines = []
    for name, s in sorted(scores.items(), key=lambda kv: -kv[1]["score"]):
        lv = " ".join(f"{t} {v:.2f}" for t, v in s["level"].items())
        lines.append(f"  {name:<14} score {s['score']:7.3f} | levels {lv} | parked {s['parked']:.1%} | "
                     f"its {s['iterations']} (scored {s['scored'][0]}-{s['scored'][1]})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    st = compose("experiments/ablate")
    try:
        check_values(st, prefix="experiments.ablate")
    except UserError as e:
        raise SystemExit(f"error: conf/experiments/ablate.yaml: {e}") from None
    ap = argparse.ArgumentParser(prog="python -m parkour.ablate", description=__doc__.split("\n\n")[1],
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=Path, required=True, help="one run dir per variant under it")
    ap.add_argument("--variant", nargs=2, action="append", metavar=("NAME", "OVERRIDES"), required=True,
                    help='a recipe: its name and its pretrain overrides in one string ("" for the defaults)')
    ap.add_argument("--common", default="", help="pretrain overrides of every variant, in one string")
    ap.add_argument("--select-after-s", type=float, default=float(st.select_after_s))
    ap.add_argument("--select-at-iteration", type=int, default=None)
    ap.add_argument("--keep-all", action="store_true", help="score, but stop none")
    ap.add_argument("--stop-all-after-s", type=float, default=None,
                    help="stop every run this long after the start (a wall-time limit; resume=true continues)")
    a = ap.parse_args(argv)
    names = [n for n, _ in a.variant]
    if len(set(names)) != len(names) or any(not n.replace("_", "").replace("-", "").isalnum() for n in names):
        print("parkour.ablate: error: variant names must be distinct words", file=sys.stderr)
        return 2
    if a.out.exists() and any(a.out.iterdir()):
        print(f"parkour.ablate: error: {a.out} exists and is not empty", file=sys.stderr)
        return 2
    a.out.mkdir(parents=True, exist_ok=True)
    procs = {}
    for name, ov in a.variant:
        cmd = [sys.executable, "-m", "parkour.pretrain", *shlex.split(a.common), *shlex.split(ov),
               f"hydra.run.dir={a.out / name}"]
        log = open(a.out / f"{name}.log", "w")
        procs[name] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        print(f"[ablate] {name}: {' '.join(cmd[3:])}", flush=True)

    def stop(which) -> None:
        for n in which:
            if procs[n].poll() is None:
                procs[n].send_signal(signal.SIGTERM)
        for n in which:
            procs[n].wait()

    types, pw, window = list(st.score_types), float(st.parked_weight), int(st.window)
    t0 = time.monotonic()
    try:
        while True:
            time.sleep(float(st.poll_s))
            rows = {n: read_rows(a.out / n) for n in names}
            done = all(p.poll() is not None for p in procs.values())
            if a.select_at_iteration is not None:
                ready = all(r and r[-1]["it"] + 1 >= a.select_at_iteration for r in rows.values())
            else:
                ready = time.monotonic() - t0 >= a.select_after_s
            if ready or done:
                break
        scores = score(rows, types, pw, window)
        if not scores:
            print("parkour.ablate: error: no run logged an iteration (see the logs in the out dir)", file=sys.stderr)
            stop(names)
            return 1
        best = max(scores, key=lambda n: scores[n]["score"])
        atomic_write_json(a.out / "selection.json", {"best": best, "scores": scores, "settings": {
            "types": types, "parked_weight": pw, "window": window}, "variants": dict(a.variant), "common": a.common},
            indent=1)
        print(f"[ablate] scores after {time.monotonic() - t0:.0f} s (best: {best}):\n{table(scores)}", flush=True)
        if not a.keep_all:
            stop([n for n in names if n != best])
        while any(p.poll() is None for p in procs.values()):
            if a.stop_all_after_s is not None and time.monotonic() - t0 >= a.stop_all_after_s:
                stop(names)
                print(f"[ablate] stopped every run after {a.stop_all_after_s:.0f} s", flush=True)
                break
            time.sleep(float(st.poll_s))
    except KeyboardInterrupt:
        stop(names)
        print("parkour.ablate: interrupted; every run saved its last iteration (resume=true continues it)",
              file=sys.stderr)
        return 130
    bad = [n for n, p in procs.items() if p.returncode not in (0, 130)]
    if bad:
        print(f"parkour.ablate: error: {', '.join(bad)} failed (see {a.out}/<name>.log)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
