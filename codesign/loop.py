"""The co-design loop: pick ξ (Sobol, then qLogNEI), get its fitness, record it; resumable from the record alone.

The fitness is injected: any callable ``fitness(xi, trial_dir) -> dict`` (or ``fitness(xi) -> dict``) whose dict has
a finite ``fitness`` and optionally ``stderr``, ``iterations``, ``finetune_s``, ``evaluate_s``, ``checkpoint``. The
real one (codesign.fitness.ParkourFitness) fine-tunes and evaluates a policy; tests inject cheap analytic functions.
An exception from the fitness is a failed trial: recorded with its error, left out of the GP, and the loop goes on.
A dict with ``interrupted: True`` (the fine-tune was stopped by Ctrl-C / SIGTERM) stops the loop with
:class:`TrialInterrupted`; that trial is not recorded, so it stays pending and the next run re-runs it.
"""

from __future__ import annotations

import inspect
import math
import threading
import time
import traceback
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from codesign import bo
from codesign.record import TrialRecord
from codesign.space import SearchSpace
from envs.errors import UserError

# Keys of a fitness result that get their own field in the trial line; everything else goes under "eval".
RESULT_KEYS = ("fitness", "stderr", "iterations", "finetune_s", "evaluate_s", "checkpoint")


class TrialInterrupted(KeyboardInterrupt):
    """A candidate came back interrupted. A KeyboardInterrupt, so it passes the loop's handling of failed trials
    and stops the run as Ctrl-C does."""


# Fewer successful trials than this: keep drawing Sobol points instead of fitting a GP (two points are the fewest a
# GP's lengthscales and noise can be fitted to at all).
MIN_DONE_FOR_BO = 2


@dataclass
class LoopSettings:
    """How the loop runs: the keys of the same names of conf/codesign/default.yaml (codesign.*, seed), or for the
    heatmap's grid loop heatmap.*."""

    n_trials: int
    n_init: int
    q: int
    workers: int  # candidates of one batch evaluated concurrently (only useful with subprocess candidates)
    seed: int
    max_consecutive_failures: int  # stop the run after this many failed trials in a row (0: never)
    retry_failed: bool  # a resumed run first re-runs the trials that failed (same ξ, next attempt)

    def check(self) -> "LoopSettings":
        if self.n_trials < 1 or self.n_init < 1 or self.q < 1 or self.workers < 1:
            raise UserError(f"n_trials, n_init, q, workers must be >= 1 (got {self.n_trials}, {self.n_init}, "
                            f"{self.q}, {self.workers})")
        return self


def _call_fitness(fitness: Callable, xi: np.ndarray, trial_dir: Path) -> dict:
    try:
        params = inspect.signature(fitness).parameters
        takes_dir = len(params) >= 2 or any(p.kind == p.VAR_POSITIONAL for p in params.values())
    except (TypeError, ValueError):
        takes_dir = True
    return fitness(xi, trial_dir) if takes_dir else fitness(xi)


def _summarize_error(exc: BaseException) -> str:
    tb = traceback.format_exception(type(exc), exc, exc.__traceback__)
    last = "".join(tb[-3:]).strip()
    return f"{type(exc).__name__}: {exc}\n{last}"[:4000]


class CodesignLoop:
    def __init__(self, record: TrialRecord, space: SearchSpace, fitness: Callable, settings: LoopSettings,
                 bo_cfg: dict | None = None, log: Callable[[str], None] = print):
        self.record, self.space, self.fitness = record, space, fitness
        self.s = settings.check()
        self.bo_cfg = dict(bo_cfg or {})
        self.log = log
        self._lock = threading.Lock()  # record appends from concurrent candidates

    # ---- one trial ------------------------------------------------------------------------------------------------
    def _trial_dir(self, trial: int, attempt: int) -> Path:
        name = f"{trial:04d}" if attempt == 0 else f"{trial:04d}-retry{attempt}"
        return self.record.run_dir / "trials" / name

    def _run_trial(self, pend: dict) -> dict:
        trial, attempt = pend["trial"], pend["attempt"]
        xi = np.asarray(pend["xi"], dtype=np.float64)
        tdir = self._trial_dir(trial, attempt)
        tdir.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        out = {"type": "trial", "trial": trial, "attempt": attempt, "xi": pend["xi"], "xi_unit": pend["xi_unit"],
               "source": pend["source"], "trial_dir": str(tdir)}
        try:
            res = dict(_call_fitness(self.fitness, xi, tdir))
            if res.get("interrupted"):
                # Neither done nor failed: a part-trained candidate says nothing about ξ, so the trial keeps only
                # its pending line and the next run re-runs it.
                self.log(f"[codesign] trial {trial} ({pend['source']}) ξ={_fmt(xi)} interrupted; it stays pending")
                raise TrialInterrupted(f"trial {trial} was interrupted")
            f = res.get("fitness")
            if f is None or not isinstance(f, (int, float)) or not math.isfinite(float(f)):
                raise ValueError(f"fitness function returned no finite 'fitness' (got {f!r})")
            se = res.get("stderr")
            out.update(status="done", fitness=float(f),
                       stderr=None if se is None or not math.isfinite(float(se)) else float(se),
                       iterations=res.get("iterations"), finetune_s=res.get("finetune_s"),
                       evaluate_s=res.get("evaluate_s"), checkpoint=res.get("checkpoint"), error=None,
                       eval={k: v for k, v in res.items() if k not in RESULT_KEYS})
        except Exception as exc:  # a crashed candidate is data, not the end of the run
            out.update(status="failed", fitness=None, stderr=None, error=_summarize_error(exc))
            for k in ("finetune_s", "evaluate_s", "iterations", "checkpoint"):
                out[k] = getattr(exc, k, None)
        out["wall_s"] = time.perf_counter() - t0
        with self._lock:
            self.record.append(out)
        if out["status"] == "done":
            se = f" ± {out['stderr']:.3g}" if out["stderr"] is not None else ""
            self.log(f"[codesign] trial {trial} ({pend['source']}) ξ={_fmt(xi)} fitness={out['fitness']:.4g}{se} "
                     f"({out['wall_s']:.1f}s)")
        else:
            self.log(f"[codesign] trial {trial} ({pend['source']}) ξ={_fmt(xi)} FAILED: {out['error'].splitlines()[0]}")
        return out

    def _run_batch(self, pendings: list[dict]) -> None:
        # The pending lines go down before any evaluation starts: a kill now loses only these in-flight trials,
        # and resume re-runs exactly these ξ.
        for p in pendings:
            with self._lock:
                self.record.append(p)
        if self.s.workers > 1 and len(pendings) > 1:
            with ThreadPoolExecutor(max_workers=min(self.s.workers, len(pendings))) as ex:
                try:
                    list(ex.map(self._run_trial, pendings))
                except BaseException:  # Ctrl-C: stop dispatched jobs (codesign.dispatch) instead of waiting for
                    getattr(self.fitness, "cancel_all", lambda: None)()  # them; their trials stay pending
                    raise
        else:
            for p in pendings:
                self._run_trial(p)

    # ---- choosing candidates --------------------------------------------------------------------------------------
    def _observations(self):
        fin = self.record.finished()
        done = [t for t in fin if t["status"] == "done"]
        x = np.array([self.space.to_unit(t["xi"]) for t in done]).reshape(-1, self.space.dim)
        y = np.array([t["fitness"] for t in done], dtype=np.float64)
        se = [t.get("stderr") for t in done]
        stderr = None if any(s is None for s in se) else np.array(se, dtype=np.float64)
        failed = [t for t in fin if t["status"] == "failed"]
        if failed and len(y) and self.bo_cfg["failed_policy"] == "worst":
            # A morphology whose fine-tune crashes is a bad design: tell the GP so, with the worst fitness seen.
            x = np.concatenate([x, [self.space.to_unit(t["xi"]) for t in failed]])
            y = np.concatenate([y, np.full(len(failed), y.min())])
            stderr = None if stderr is None else np.concatenate([stderr, np.full(len(failed), np.median(stderr))])
        return x, y, stderr

    def _n_sobol_used(self) -> int:
        return len({e["trial"] for e in self.record.events if e.get("type") == "pending" and e["source"] == "sobol"})

    def _propose(self, next_id: int) -> tuple[np.ndarray, str, float]:
        t0 = time.perf_counter()
        x, y, stderr = self._observations()
        remaining = self.s.n_trials - next_id
        n_done = sum(t["status"] == "done" for t in self.record.finished())
        if next_id < self.s.n_init or n_done < MIN_DONE_FOR_BO:
            k = min(self.s.q, remaining, max(self.s.n_init - next_id, 1))
            start = self._n_sobol_used()
            u = bo.sobol_points(start + k, self.space.dim, self.s.seed)[start:start + k]
            source = "sobol"
        else:
            k = min(self.s.q, remaining)
            failed = None
            if self.bo_cfg["failed_policy"] == "pending":
                # Failed ξ have no fitness for the GP, but as "pending" points qLogNEI counts them as already
                # covered, so it does not propose the same crashing morphology again and again.
                failed = np.array([self.space.to_unit(t["xi"]) for t in self.record.finished()
                                   if t["status"] == "failed"]).reshape(-1, self.space.dim)
            u = bo.propose(x, y, stderr, k, self.bo_cfg, seed=self.s.seed * 100003 + next_id, pending=failed)
            source = "bo"
        return u, source, time.perf_counter() - t0

    # ---- the loop -------------------------------------------------------------------------------------------------
    def run(self) -> list[dict]:
        failed = [t for t in self.record.finished() if t["status"] == "failed"]
        work_left = (self.record.pending() or (failed and self.s.retry_failed)
                     or self.record.next_trial_id() < self.s.n_trials)
        if self.record.events and work_left:  # resumed: reports leave out the time between invocations (report.py)
            self.record.append({"type": "resume"})
        if failed and self.s.retry_failed:
            self.log(f"[codesign] retrying {len(failed)} failed trial(s): {[t['trial'] for t in failed]}")
            for t in failed:  # reopens the trial (record.finished_trials); its pending line is the retry line
                self.record.append({"type": "retry", "trial": t["trial"], "attempt": t["attempt"],
                                    "source": t["source"], "xi": t["xi"], "xi_unit": t["xi_unit"], "bo_s": 0.0})
        elif failed:
            self.log(f"[codesign] {len(failed)} trial(s) of the record failed ({[t['trial'] for t in failed]}); "
                     f"retry_failed=true re-runs them")
        pend = self.record.pending()
        if pend:
            self.log(f"[codesign] restarting {len(pend)} trial(s): {[p['trial'] for p in pend]}")
            self._run_batch([{**{k: v for k, v in p.items() if k != "time"}, "attempt": p["attempt"] + 1, "bo_s": 0.0}
                             for p in pend])
        done_before = len(self.record.finished())
        if done_before:
            self.log(f"[codesign] {done_before} finished trial(s) in the record; continuing to {self.s.n_trials}")
        while (next_id := self.record.next_trial_id()) < self.s.n_trials:
            u, source, bo_s = self._propose(next_id)
            xis = self.space.from_unit(u)
            pendings = [{"type": "pending", "trial": next_id + i, "attempt": 0, "source": source,
                         # rounded: a grid value 0.8 stays 0.8 after the unit-cube round trip
                         "xi": [round(float(v), 12) for v in xis[i]],
                         "xi_unit": [float(v) for v in self.space.to_unit(xis[i])],
                         "bo_s": bo_s / len(u)} for i in range(len(u))]
            self._run_batch(pendings)
            self._check_failure_streak()
        return self.record.finished()

    def _check_failure_streak(self) -> None:
        """A systematic fault (wrong checkpoint layout, broken install) fails every trial alike: stop early and say
        so instead of burning the whole budget; the record stays valid, a resume continues once it is fixed."""
        limit = self.s.max_consecutive_failures
        if limit <= 0:
            return
        fin = self.record.finished()
        streak = 0
        for t in reversed(fin):
            if t["status"] != "failed":
                break
            streak += 1
        if streak >= limit:
            last = (fin[-1].get("error") or "?").splitlines()[0]
            raise UserError(f"{streak} trials in a row failed, stopping (last error: {last}); fix the cause and "
                            f"rerun to resume {self.record.run_dir}")


def _fmt(xi) -> str:
    return "[" + ", ".join(f"{v:.3f}" for v in np.asarray(xi).ravel()) + "]"
