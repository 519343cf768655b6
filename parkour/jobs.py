"""The pretrain / finetune / evaluate jobs: claiming and writing the run dir, building the env, training.

A job is: compose the Hydra config -> validate its values (validate_job_config), ξ and the checkpoint -> build the
env and the rsl-rl runner -> only then claim the run dir (so bad input never leaves a half-written dir, let alone over
an existing one) -> train -> export.  Every user error is a :class:`UserError` whose message is one line; the CLI
prints it and exits 2.

The machinery lives in modules of its own: envs.errors (UserError, one_line), parkour.job_config (composing,
resumed runs' overrides, validation, with_xi, process settings), parkour.checkpoints (reading and checking
checkpoints), parkour.runner (the rsl-rl runner, inference, export), parkour.fileio (atomic writes).
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from envs import warp_runtime
from envs.errors import UserError, one_line
from parkour.checkpoints import (adopt_checkpoint_layout, check_compatible, list_checkpoints, precheck_algo,
                                 read_checkpoint)
from parkour.course import course_config
from parkour.distributed import is_main_process
from parkour.fileio import atomic_write_json
from parkour.job_config import configure_torch, seed_everything
from parkour.runlog import trim_progress
from parkour.runner import build_runner, export_policy


# -------------------------------------------------------------------------------------------------------- run dir
def build_env(cfg: DictConfig):
    from envs.parkour_env import ParkourEnv  # Newton (about 1.5 s to import): only the jobs that build an env need it

    warp_runtime.configure_from(cfg)  # kernel cache and Warp's output, before the first simulator of the process
    with warp_runtime.first_build_lock():  # processes starting together on a cold cache compile once
        return ParkourEnv(cfg, cfg.device)


def build_evaluation_env(cfg: DictConfig):
    """The env an evaluation runs in: the task's fitness course where evaluate.course (parkour/course.py), else the
    training tiles. Every evaluating job builds its env here, so all of them measure on the same course."""
    return build_env(course_config(cfg))


def env_xi(env) -> np.ndarray | None:
    xi = getattr(env, "xi", None)
    return None if xi is None else torch.as_tensor(xi).detach().cpu().numpy()


def check_writable(path: Path, what: str = "run dir") -> None:
    """``path`` (a directory to create or fill) can be written: its nearest existing ancestor is a writable
    directory. Checked before any work, so an evaluation does not find out at its end."""
    p = Path(path).expanduser().absolute()
    while not p.exists():
        p = p.parent
    if not p.is_dir():
        raise UserError(f"cannot create the {what} {path}: {p} is not a directory")
    if not os.access(p, os.W_OK | os.X_OK):
        raise UserError(f"cannot write the {what} {path}: {p} is not writable")


def claim_run_dir(run_dir: Path, resume: bool) -> None:
    """Make sure starting a run in run_dir overwrites nothing (resume continues it instead) and can write there."""
    check_writable(run_dir)
    if resume:
        return
    if run_dir.exists() and any(run_dir.iterdir()):
        raise UserError(
            f"run dir {run_dir} already exists and is not empty: pass resume=true to continue it, or set "
            "hydra.run.dir to a new directory"
        )


def write_run_files(run_dir: Path, cfg: DictConfig, env, overrides: list[str] | None) -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(cfg, run_dir / "config.yaml", resolve=True)
    if overrides is not None:
        (run_dir / "overrides.json").write_text(json.dumps(list(overrides)))
    xi = env_xi(env)
    (run_dir / "xi.json").write_text(json.dumps({
        "mode": "fixed" if cfg.morphology.xi is not None else cfg.dr.mode,
        "bounds": list(cfg.morphology.bounds),
        "xi": None if xi is None else np.round(xi, 6).tolist(),
    }))


def write_eval_json(path, out: dict) -> None:
    """An evaluation result as JSON (tmp + rename: never half a file). A non-finite mean return is no fitness, so
    it is refused rather than written where it would pass for a result."""
    ret = out.get("mean_return")
    if isinstance(ret, bool) or not isinstance(ret, (int, float)) or not math.isfinite(ret):
        raise UserError(f"the evaluation's mean return is {ret!r}, not a finite number (diverged policy or "
                        f"simulation?); nothing was written to {path}")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(p, out, indent=1)


# ------------------------------------------------------------------------------------------------------------- train
def train(cfg: DictConfig, run_dir: Path, init_checkpoint: str | None = None, overrides: list[str] | None = None,
          callbacks=(), env=None) -> dict:
    """Train per cfg in run_dir: fresh, warm-started from init_checkpoint (actor+critic, fresh optimizer and
    iteration count), or, with cfg.resume, continued from run_dir's last checkpoint (everything restored)."""
    t0 = time.perf_counter()
    run_dir = Path(run_dir)
    resume = bool(cfg.resume)
    main = is_main_process()  # torchrun: only global rank 0 writes the run dir (parkour/distributed.py)
    if main:
        claim_run_dir(run_dir, resume)
    resume_from = None
    if resume:
        ckpts = list_checkpoints(run_dir)
        if not ckpts:
            raise UserError(f"resume=true but {run_dir} holds no model_<it>.pt checkpoint")
        resume_from = ckpts[-1]
    init = read_checkpoint(init_checkpoint) if init_checkpoint and resume_from is None else None
    if init is not None:
        precheck_algo(init, init_checkpoint, cfg)
    ckpt = read_checkpoint(resume_from) if resume_from is not None else init
    if ckpt is not None:
        cfg = adopt_checkpoint_layout(cfg, ckpt)

    configure_torch(cfg)
    seed_everything(int(cfg.seed))
    env = build_env(cfg) if env is None else env
    runner = build_runner(env, cfg, run_dir if main else None)  # no log dir: no writer, no checkpoints
    if resume_from is not None:
        check_compatible(ckpt, resume_from, runner)
        # A shipped checkpoint (parkour.ship) drops the optimizer state to stay small: resuming from one continues
        # the iteration count and curriculum with a fresh Adam (the adaptive learning rate re-settles in a few
        # iterations) rather than refusing.
        fresh_optimizer = "optimizer_state_dict" not in ckpt
        load_cfg = {**runner.alg.get_default_load_cfg(), "optimizer": False} if fresh_optimizer else None
        runner.alg.load(ckpt, load_cfg, strict=True)
        runner.current_learning_iteration = int(ckpt["iter"])
        if main:
            trim_progress(run_dir, int(ckpt["iter"]))
        restored = ""
        if ckpt.get("env_state") is not None and hasattr(env, "load_curriculum_state"):
            # With torchrun every rank gets rank 0's levels (its robots are the ones saved): same distribution.
            try:
                env.load_curriculum_state(ckpt["env_state"])
            except ValueError as e:
                raise UserError(f"cannot resume {resume_from}: {one_line(e)}") from None
            restored = f", mean terrain level {env.terrain_levels.float().mean().item():.2f}"
        fresh = ", fresh optimizer: the checkpoint has no optimizer state" if fresh_optimizer else ""
        print(f"[{cfg.job}] resuming {run_dir} from {resume_from.name} (iteration {ckpt['iter']}{restored}{fresh})",
              flush=True)
    elif init is not None:
        check_compatible(init, init_checkpoint, runner)
        # Fine-tuning: actor and critic (with their normalizers), a fresh optimizer, iterations from 0.
        runner.alg.load(init, {"actor": True, "critic": True, "optimizer": False, "iteration": False}, strict=True)
        print(f"[{cfg.job}] actor and critic loaded from {init_checkpoint} (fresh optimizer)", flush=True)

    if main:
        write_run_files(run_dir, cfg, env, overrides if not resume else None)
    for cb in callbacks:
        cb.attach(runner, cfg)
    total = int(cfg.runner.max_iterations)
    done = 0 if runner.current_learning_iteration is None else runner.current_learning_iteration + 1
    interrupted = False
    if total - done > 0:
        try:
            runner.learn(total - done, init_at_random_ep_len=bool(cfg.runner.init_at_random_ep_len))
        except KeyboardInterrupt:  # SIGINT / SIGTERM (cli): keep the last completed iteration, export, report
            interrupted = True
            it = runner.current_learning_iteration
            if it is not None and main:
                runner.save(str(run_dir / f"model_{it}.pt"))
            print(f"[{cfg.job}] interrupted after iteration {it}; resume=true continues from model_{it}.pt"
                  if it is not None else f"[{cfg.job}] interrupted before its first iteration", flush=True)
    else:
        print(f"[{cfg.job}] {run_dir} already has {done} of {total} iterations", flush=True)
    exported = export_policy(runner, run_dir, cfg.runner.export) if main else {}
    ckpts = list_checkpoints(run_dir)
    return {
        "interrupted": interrupted,
        "checkpoint": str(ckpts[-1]) if ckpts else None,
        "iterations": 0 if runner.current_learning_iteration is None else runner.current_learning_iteration + 1,
        "wall_s": time.perf_counter() - t0,
        "run_dir": str(run_dir),
        "exported": exported,
        "progress": runner.progress,
    }
