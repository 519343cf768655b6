"""Temporal-DR baseline (paper Sec. III-B): all robots share one morphology, which steps through the 81-point grid,
switching every 1/81 of the run.

The paper reloads the simulator for every switch (~2x training time).  Here the switch is in place: Newton's model
arrays are rewritten by env.set_morphology (no rebuild), which also re-spawns the robots at their new standing height.
The switch happens inside the first env.step of the iteration it belongs to, and is reported to the learner as a
time-out of every episode (dones = time_outs = 1): the transition that step stored was made on the old legs, and the
critic bootstraps it instead of mistaking the re-spawn for a terminal state.
"""

from __future__ import annotations

import time

import numpy as np
import torch


def switch_index(it: int, total_iterations: int, num_morphologies: int) -> int:
    """Morphology k in use at iteration it: k = floor(it * K / total), so each gets 1/K of the run."""
    return min(num_morphologies - 1, it * num_morphologies // max(int(total_iterations), 1))


def schedule_warning(total_iterations: int, steps_per_iteration: int, num_morphologies: int,
                     episode_steps: int) -> str | None:
    """A line saying so when each morphology's share of the run is shorter than one episode: every episode is then
    cut by a switch (a time-out), robots never reach the end of a tile and the terrain curriculum cannot promote
    them, so the run measures the schedule, not Temporal-DR. None when each morphology gets a full episode."""
    per = int(total_iterations) * int(steps_per_iteration) / max(int(num_morphologies), 1)
    if per >= episode_steps:
        return None
    need = -(-int(num_morphologies) * int(episode_steps) // int(steps_per_iteration))
    return (f"[temporal-dr] warning: each of the {num_morphologies} morphologies gets {per:.0f} policy steps "
            f"({total_iterations} iterations x {steps_per_iteration} steps / {num_morphologies}), fewer than one "
            f"{episode_steps}-step episode: every episode ends at a switch and the terrain curriculum cannot promote "
            f"the robots; runner.max_iterations >= {need} gives each morphology a full episode")


class TemporalDR:
    """Runner attachment: from OnPolicyRunner's iteration callback, schedules the switch to the iteration's
    morphology (ParkourEnv.schedule_morphology: in place, at the end of the next env step)."""

    def __init__(self, xis: np.ndarray):
        self.xis = np.asarray(xis, dtype=np.float64)
        self.current: int | None = None
        self.pending: int | None = None
        self.switch_times: list[float] = []

    def attach(self, runner, cfg) -> None:
        self.total = int(cfg.runner.max_iterations)
        self.env = runner.env
        note = schedule_warning(self.total, int(cfg.runner.num_steps_per_env), len(self.xis),
                                int(self.env.max_episode_length))
        if note:
            print(note, flush=True)
        start = 0 if runner.current_learning_iteration is None else runner.current_learning_iteration + 1
        # The env starts on xis[0]; a resumed run starts on the morphology its iteration belongs to.
        k = switch_index(start, self.total, len(self.xis))
        self.current = 0
        if k != 0:
            self._switch(k)
        runner.iteration_callbacks.append(self.on_iteration)

    def _switch(self, k: int):
        """Switch now (the start of a resumed run), timed as the scheduled switches are."""
        t0 = time.perf_counter()
        obs = self.env.set_morphology(self.xis[k])
        if torch.device(self.env.device).type == "cuda":
            torch.cuda.synchronize()
        self._switched(k, time.perf_counter() - t0)
        return obs

    def _switched(self, k: int, seconds: float) -> None:
        self.switch_times.append(seconds)
        print(f"[temporal-dr] morphology {k + 1}/{len(self.xis)} xi={np.round(self.xis[k], 3).tolist()} "
              f"switched in place in {seconds * 1e3:.1f} ms", flush=True)
        self.current = k

    def on_iteration(self, runner, it: int, loss_dict: dict, stats_dict: dict) -> None:
        k = switch_index(it + 1, self.total, len(self.xis))
        if k != self.current and k != self.pending and it + 1 < self.total:
            self.pending = k  # the env switches at the end of the next step (ParkourEnv.schedule_morphology)
            self.env.schedule_morphology(self.xis[k], lambda seconds, k=k: self._done_pending(k, seconds))
        stats_dict["DR/temporal_index"] = float(self.current)
        stats_dict["DR/temporal_switch_s_total"] = float(sum(self.switch_times))

    def _done_pending(self, k: int, seconds: float) -> None:
        self.pending = None
        self._switched(k, seconds)

    def summary(self) -> dict:
        return {"switches": len(self.switch_times), "switch_s_total": float(sum(self.switch_times)),
                "switch_s_mean": float(np.mean(self.switch_times)) if self.switch_times else 0.0}
