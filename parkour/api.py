"""In-process training API (used by the co-design loop and by the CLI jobs).

``cfg`` is a composed config with the groups morphology, env, task, sim, algo, runner, dr (+ device, seed); get one
with :func:`load_config` ("pretrain" | "finetune" | "evaluate" + Hydra overrides).  Errors from bad input are
:class:`UserError` (one-line message).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf, open_dict

from envs import morphology as morph
from envs import terrain as T
from envs.config import compose
from envs.errors import UserError
from parkour import distributed, jobs
from parkour.checkpoints import precheck_algo, read_checkpoint
from parkour.job_config import configure_torch, seed_everything, validate_morphology, with_xi
from parkour.runner import inference_policy
from parkour.temporal_dr import TemporalDR

__all__ = ["UserError", "evaluate", "finetune", "load_config", "pretrain"]


def load_config(job: str = "finetune", overrides: list[str] | tuple = ()) -> DictConfig:
    """conf/<job>.yaml composed with Hydra overrides (no run dir is created)."""
    cfg, _ = compose(job, list(overrides), run_dir=True)
    return cfg


def _job_cfg(cfg: DictConfig, job: str) -> DictConfig:
    """A resolved copy of cfg (a composed job config: its seed, device and resume are conf/'s) run as ``job``."""
    out = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    with open_dict(out):
        out.job = job
    return out  # type: ignore[return-value]


def _callbacks(cfg: DictConfig) -> list:
    if cfg.morphology.xi is None and str(cfg.dr.mode) == "temporal":
        from envs.parkour_env import temporal_xi  # Newton (about 1.5 s): only a Temporal-DR run needs it here

        return [TemporalDR(temporal_xi(cfg.dr))]
    return []


def pretrain(cfg: DictConfig, run_dir: Path, overrides: list[str] | None = None) -> dict:
    """Pre-train the generalist (dr=spatial|none|temporal) in run_dir.
    Returns dict(checkpoint, iterations, wall_s, run_dir, exported, progress[, temporal_dr])."""
    cfg = _job_cfg(cfg, "pretrain")
    validate_morphology(cfg, required=False)
    cbs = _callbacks(cfg)
    cfg, rank = distributed.configure(cfg)  # torchrun: device cuda:LOCAL_RANK, seed + RANK (no-op otherwise)
    if rank.distributed:
        cbs.append(distributed.RankShard(rank, cfg.distributed.base_seed))  # this rank's share of Spatial-DR ξ
    out = jobs.train(cfg, Path(run_dir), cfg.get("checkpoint"), overrides=overrides, callbacks=cbs)
    for cb in cbs:
        out["distributed" if isinstance(cb, distributed.RankShard) else "temporal_dr"] = cb.summary()
    return out


def _reuse(env, xi_arr):
    """An env passed in by the caller (saves the simulator build) gets the job's legs in place."""
    if env is not None:
        env.set_morphology(xi_arr)
    return env


def finetune(cfg: DictConfig, xi, checkpoint: str | None, run_dir: Path, overrides: list[str] | None = None,
             env=None) -> dict:
    """Fine-tune ``checkpoint`` (actor + critic, fresh optimizer) on identical robots of morphology ``xi`` for
    cfg.runner.max_iterations; ``checkpoint=None`` is standard training from scratch.  ``env``: an existing
    ParkourEnv to reuse (its morphology is set to xi in place) instead of building one.
    Returns dict(checkpoint=str, iterations=int, wall_s=float, run_dir, exported, progress, interrupted)."""
    cfg = with_xi(_job_cfg(cfg, "finetune"), xi)
    xi_arr = validate_morphology(cfg, required=True)
    return jobs.train(cfg, Path(run_dir), checkpoint, overrides=overrides, env=_reuse(env, xi_arr))


def per_type(stats: dict, env) -> dict:
    """Evaluation statistics per tile type (gap, platform, ...) of the episodes in ``stats`` (episode_stats of
    ``env``). An episode attempts the obstacles of its tile in order: each one it got past is a success, and the
    one it stopped at (fell there, or timed out in front of it) a failure, so a time-out counts against the
    policy. Outcomes: fell, parked (timed out standing in front of an obstacle, env.parked), timed_out (the rest
    that ended before the last waypoint); reward terms per second (rew_<term>)."""
    lv, col = stats["level"].round().long(), stats["col"].round().long()
    kind = env.tile_type[lv, col].cpu()
    k_obs = int(env.tile_value.shape[-1])
    cleared = stats["obstacles_cleared"].cpu().double()
    fell, parked = stats["fell"].cpu() > 0.5, stats["parked"].cpu() > 0.5
    done = stats["goal_fraction"].cpu() >= 1.0 - 1e-6
    out = {}
    for name in T.TILE_TYPES:
        m = kind == T.TYPE_ID[name]
        if not bool(m.any()):
            continue
        c = cleared[m]
        attempts = c + (c < k_obs).double()
        mean = lambda v: float(v[m].double().mean())  # noqa: E731
        out[name] = {
            "episodes": int(m.sum()),
            "mean_level": mean(stats["level"].cpu()),
            "mean_return": mean(stats["return"].cpu()),
            "obstacles_cleared": float(c.mean()),
            "success_per_attempt": float(c.sum() / attempts.sum().clamp(min=1.0)),
            "fell": mean(fell),
            "parked": mean(parked & ~fell),
            "timed_out": mean(~fell & ~parked & ~done),
            "goal_fraction": mean(stats["goal_fraction"].cpu()),
            "reward_per_s": {k[4:]: mean(v.cpu()) for k, v in stats.items() if k.startswith("rew_")},
        }
    return out


def _stats_summary(stats: dict, n: int) -> dict:
    ret = stats["return"].double().cpu().numpy()
    fell = stats["fell"].cpu().numpy() > 0.5
    out = {
        "mean_return": float(ret.mean()),
        "stderr": float(ret.std(ddof=1) / math.sqrt(n)) if n > 1 else 0.0,
        "episodes": int(n),
        "goals_reached": float(stats["goals_reached"].mean()),
        "goal_fraction": float(stats["goal_fraction"].mean()),
        "falls": int(fell.sum()),
        "fall_rate": float(fell.mean()),
        "mean_episode_length": float(stats["length"].mean()),
        "obstacles_cleared": float(stats["obstacles_cleared"].mean()),
        "farthest_gap": float(stats["max_gap_cleared"].max()),
        "highest_platform": float(stats["max_platform_cleared"].max()),
        "mean_level": float(stats["level"].mean()),
    }
    return out


def _episodes(env, policy, cfg: DictConfig, label: str, t0: float) -> tuple[dict, int]:
    """One deterministic episode per robot of env (the first each finishes counts): the env's episode stats
    (reduce="first") and the steps taken; a progress line every evaluate.progress_s seconds, named by ``label``."""
    observe = getattr(policy, "observe", None)
    n = env.num_envs
    ev = cfg.evaluate
    max_steps = int(ev.max_steps or env.max_episode_length + 1)
    obs = env.reset()
    env.reset_eval_stats()
    progress_s = float(ev.progress_s)              # a 1000-step episode of many robots takes minutes on CPU
    last_print = time.perf_counter()
    steps = 0
    with torch.inference_mode():
        while steps < max_steps:
            obs, rew, dones, _ = env.step(policy(obs))
            if observe is not None:
                observe(rew, dones)
            steps += 1
            done = env.episode_stats()["episodes"] > 0
            if bool(done.all()):
                break
            if progress_s and time.perf_counter() - last_print >= progress_s:
                last_print = time.perf_counter()
                print(f"[evaluate] {label} step {steps}/{max_steps}: {int(done.sum())}/{n} episodes done "
                      f"({last_print - t0:.0f} s)", flush=True)
    stats = env.episode_stats(reduce="first")
    finished = stats["episodes"] > 0
    if not bool(finished.all()):
        raise UserError(f"evaluation: {int((~finished).sum())} of {n} robots did not finish an episode in "
                        f"{max_steps} steps (raise evaluate.max_steps)")
    return stats, steps


def evaluate(cfg: DictConfig, xi, checkpoint: str, out_json: Path | None = None, env=None, make_policy=None) -> dict:
    """The paper's fitness (eq. 4): cfg.env.num_envs robots of morphology ``xi`` run one full episode each with the
    deterministic (mean) action of ``checkpoint``'s actor, on the task's fitness course where cfg.evaluate.course
    (parkour/course.py; ``env``: an existing ParkourEnv to reuse, built with jobs.build_evaluation_env). Returns (and
    writes to out_json, refused if the mean return is not finite: jobs.write_eval_json) dict(mean_return, stderr,
    goals_reached, falls, episodes, farthest_gap, highest_platform, per_type, ...).

    ``make_policy(env) -> policy``: a policy that is not an rsl-rl checkpoint (the offline co-design baselines,
    codesign.offline); ``policy(obs) -> actions``, and ``policy.observe(rewards, dones)`` after each step if it has
    one (a decision transformer conditions on the rewards so far)."""
    t0 = time.perf_counter()
    cfg = with_xi(_job_cfg(cfg, "evaluate"), xi)
    xi_arr = validate_morphology(cfg, required=True)
    if not checkpoint:
        raise UserError("evaluate needs checkpoint=PATH")
    if make_policy is None:
        ckpt = read_checkpoint(checkpoint)
        precheck_algo(ckpt, checkpoint, cfg)
    configure_torch(cfg)
    seed_everything(int(cfg.seed))
    env = jobs.build_evaluation_env(cfg) if env is None else _reuse(env, xi_arr)
    policy = inference_policy(env, cfg, ckpt, checkpoint) if make_policy is None else make_policy(env)
    label = f"ξ={[round(float(v), 3) for v in xi_arr]}"
    stats, steps = _episodes(env, policy, cfg, label, t0)
    n = env.num_envs
    out = _stats_summary(stats, n)
    out["per_type"] = per_type(stats, env)
    out.update({
        "xi": [float(v) for v in xi_arr],
        "checkpoint": str(checkpoint),
        "task": str(cfg.task.name),
        "num_envs": int(n),
        "seed": int(cfg.seed),
        "steps": steps,
        "wall_s": time.perf_counter() - t0,
        "returns": [float(v) for v in stats["return"].cpu().numpy()],
    })
    if out_json is not None:
        jobs.write_eval_json(out_json, out)  # as the evaluate CLI: only a finite result is written
    return out


def evaluate_many(cfg: DictConfig, xis, checkpoint: str, robots_per_xi: int | None = None) -> dict:
    """The fitness of many morphologies in one simulation: ``robots_per_xi`` robots of each row of ``xis`` (M, 4),
    one deterministic episode each, as :func:`evaluate` runs them for one ξ. Robot j has ξ_{j // k} and the course
    puts it on level j % rows, so with k = the terrain's rows (the default) every ξ runs each level once; on a
    task of one tile type (long_jump, high_jump) every ξ thus meets the same obstacles. One build and one episode
    instead of M: what makes a 100-morphology comparison affordable on a CPU. Returns dict(fitness, stderr,
    fall_rate, goals_reached, obstacles_cleared: one value per ξ; levels: the course level of each of its robots;
    robot_xi: the legs each robot had, read back from the simulation; robots_per_xi, num_envs, steps, wall_s)."""
    t0 = time.perf_counter()
    cfg = with_xi(_job_cfg(cfg, "evaluate"), None)
    xis = morph.validate_xi_batch(xis, cfg.morphology.bounds)
    k = int(robots_per_xi or cfg.env.terrain.num_rows)
    if k < 2:
        raise UserError(f"robots_per_xi={k}: a standard error needs at least two robots per ξ")
    if not checkpoint:
        raise UserError("evaluate needs checkpoint=PATH")
    ckpt = read_checkpoint(checkpoint)
    precheck_algo(ckpt, checkpoint, cfg)
    with open_dict(cfg):
        cfg.env.num_envs = len(xis) * k
    configure_torch(cfg)
    seed_everything(int(cfg.seed))
    env = jobs.build_evaluation_env(cfg)
    env.set_morphology(np.repeat(xis, k, axis=0))
    policy = inference_policy(env, cfg, ckpt, checkpoint)
    stats, steps = _episodes(env, policy, cfg, f"{len(xis)} ξ x {k} robots", t0)
    per_xi = lambda key: stats[key].double().cpu().numpy().reshape(len(xis), k)  # noqa: E731
    ret = per_xi("return")
    return {"fitness": ret.mean(1).tolist(), "stderr": (ret.std(1, ddof=1) / math.sqrt(k)).tolist(),
            "fall_rate": (per_xi("fell") > 0.5).mean(1).tolist(),
            "goals_reached": per_xi("goals_reached").mean(1).tolist(),
            "obstacles_cleared": per_xi("obstacles_cleared").mean(1).tolist(),
            "levels": per_xi("level").astype(int).tolist(), "robot_xi": jobs.env_xi(env).tolist(),
            "robots_per_xi": k, "num_envs": len(xis) * k, "checkpoint": str(checkpoint), "task": str(cfg.task.name),
            "seed": int(cfg.seed), "steps": steps, "wall_s": time.perf_counter() - t0}
