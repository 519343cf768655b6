"""The real fitness of a morphology: the co-design method's policy for ξ, evaluated on the fitness course (paper
eq. 4). The methods (``codesign.method``, METHODS):

``ours``          fine-tune from the pretrained checkpoint on ξ (parkour.api.finetune), evaluate the result.
``online_pcodp``  evaluate the pretrained ξ-conditioned generalist on ξ as it is (Online-PCODP, Bjelonic 2023).
``scratch``       standard training from scratch on ξ, then evaluate (the paper's "Standard Training"; costly).
``offline_pcodp`` evaluate a TD3-BC policy learned offline from experts' data (Chen 2023; ``python -m codesign.offline``).
``eat``           evaluate a ξ-conditioned Decision Transformer learned from the same kind of data (Yu 2023).

A new method is one function registered with ``@method`` (docs/extending.md).

A candidate runs in this process or in a child process (``codesign.candidate_mode``). In a child, a segfault, an
out-of-memory kill or a hang (``codesign.candidate_timeout_s``) only fails that trial; the child dies with us
(PR_SET_PDEATHSIG), so a killed co-design run leaves no orphan training on the CPU.
"""

from __future__ import annotations

import ctypes
import importlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf, open_dict

from codesign.offline import policy as policies
from codesign.offline.policy import KINDS, check_method_checkpoint
from codesign.paths import REPO_ROOT, given_checkpoint
from envs import warp_runtime
from envs.errors import TrialError, UserError
from parkour import api, jobs
from parkour.course import describe, reward_source
from parkour.job_config import seed_everything, validate_job_config, with_xi


@dataclass(frozen=True)
class Method:
    """A co-design method. ``policy(cfg, xi, checkpoint, run_dir, env)`` makes the policy a candidate is evaluated
    with and returns parkour.api.finetune's result (checkpoint, iterations, interrupted); None: the method's
    checkpoint is evaluated on ξ as it is. ``checkpoint``: what ``checkpoint=`` must be: "generalist" (an rsl-rl
    policy), an offline learner's kind (codesign.offline.policy.KINDS), or None (the method takes none)."""

    policy: Callable | None
    checkpoint: str | None


# codesign.method -> Method
METHODS: dict[str, Method] = {}


def method(name: str, checkpoint: str | None = "generalist"):
    """Register the decorated ``policy`` function as co-design method ``name`` (Method)."""
    def register(fn: Callable) -> Callable:
        if name in METHODS:
            raise ValueError(f"co-design method {name!r} is already registered")
        METHODS[name] = Method(fn, checkpoint)
        return fn
    return register


@method("ours")
def ours(cfg: DictConfig, xi, checkpoint, run_dir: Path, env) -> dict:
    """The pretrained generalist fine-tuned on ξ (actor and critic loaded, fresh optimizer)."""
    return api.finetune(cfg, xi, checkpoint, run_dir, env=env)


METHODS["online_pcodp"] = Method(None, "generalist")  # the generalist evaluated on every candidate as it is


@method("scratch", checkpoint=None)
def scratch(cfg: DictConfig, xi, checkpoint, run_dir: Path, env) -> dict:
    """The paper's Standard Training: a policy trained from scratch on ξ."""
    return api.finetune(cfg, xi, None, run_dir, env=env)


# the offline models (python -m codesign.offline) evaluated on every candidate as they are
METHODS["offline_pcodp"] = Method(None, KINDS["offline_pcodp"])
METHODS["eat"] = Method(None, KINDS["eat"])


def method_of(name: str) -> Method:
    if name not in METHODS:
        raise UserError(f"codesign.method must be one of {list(METHODS)}, got {name!r}")
    return METHODS[name]


def resolve_checkpoint(cfg: DictConfig, method: str) -> str | None:
    """The checkpoint ``method`` takes (Method.checkpoint), as an absolute path, checked up front (an unreadable or
    wrong kind of checkpoint would fail every trial); None for a method that takes none."""
    kind = method_of(method).checkpoint
    if kind is None:
        return None
    return check_method_checkpoint(given_checkpoint(cfg, method), method, kind)


def role_config(cfg: DictConfig, role: str) -> DictConfig:
    """cfg with its codesign.<role> block ("finetune" | "evaluate") merged in (a copy; cfg is untouched).
    ``resume`` is the co-design run's own flag; a candidate's fine-tune always starts fresh in its trial dir."""
    block = (cfg.get("codesign") or {}).get(role)
    return OmegaConf.merge(cfg, block or {}, {"resume": False})  # type: ignore[return-value]


def fitness_meta(cfg: DictConfig, checkpoint: str | None) -> dict:
    """What the fitness of cfg's candidates measures (parkour.course.describe of the evaluation config) and whether
    its reward is the one ``checkpoint`` was trained with: the record's meta and the report say so."""
    ev = role_config(cfg, "evaluate")
    return {**describe(ev), "reward": reward_source(ev, checkpoint)}


def check_candidate_configs(cfg: DictConfig, method: str, check_device: bool = True) -> None:
    """A candidate's fine-tune (methods that train) and evaluation configs, checked as parkour's jobs check theirs
    (parkour.job_config.validate_job_config: env sizes, iterations, seed, device, bounds), before the first
    candidate: a bad value would otherwise fail every trial in turn. ``check_device=False`` for candidates that run
    on other machines (codesign.dispatch=slurm)."""
    for role in (["finetune"] if method_of(method).policy is not None else []) + ["evaluate"]:
        job = role_config(cfg, role)
        with open_dict(job):
            job.job = role
        try:
            validate_job_config(job, check_device=check_device)
        except UserError as e:
            raise UserError(f"each candidate's {role}: {e}") from None


def _scalar_items(d: dict) -> dict:
    return {k: v for k, v in d.items() if isinstance(v, (int, float, str, bool)) or v is None}


class EnvCache:
    """One simulator per role ("finetune", "evaluate") kept across candidates of an in-process run.

    Building a ParkourEnv (terrain, Newton model, MuJoCo-Warp solver) takes ~20 s on CPU, longer than a short
    evaluation; parkour.api accepts an env and sets the candidate's ξ in place. Reuse must not leak one candidate's
    state into the next (curriculum levels, push timer, random generator), so the state right after the build is
    snapshotted and put back before every use (ParkourEnv.snapshot / restore); after a failure the env is
    dropped and rebuilt.
    """

    def __init__(self):
        self._envs: dict[str, tuple] = {}

    def get(self, role: str, cfg: DictConfig, xi):
        if role not in self._envs:
            seed_everything(int(cfg.seed))  # as parkour.api does before its own build: same robots, same DR draws
            built = with_xi(cfg, xi)
            env = jobs.build_evaluation_env(built) if role == "evaluate" else jobs.build_env(built)
            self._envs[role] = (env, env.snapshot())
        env, snap = self._envs[role]
        env.restore(snap)
        return env

    def drop(self, role: str) -> None:
        self._envs.pop(role, None)


def evaluate_candidate(cfg: DictConfig, xi: np.ndarray, method: str, checkpoint: str | None, trial_dir: Path,
                       envs: EnvCache | None = None) -> dict:
    """Fine-tune (per method) and evaluate one ξ in this process. Returns the loop's result dict.
    ``envs``: reuse simulators across calls (in-process runs) instead of building two per candidate."""
    compiled_before = warp_runtime.compile_stats()

    trial_dir = Path(trial_dir)
    xi_list = [float(v) for v in np.asarray(xi).ravel()]
    ft_s, iterations, policy = 0.0, 0, checkpoint
    make_policy = method_of(method).policy
    if make_policy is not None:
        t0 = time.perf_counter()
        try:
            ft_cfg = role_config(cfg, "finetune")
            env = None if envs is None else envs.get("finetune", ft_cfg, xi_list)
            ft = make_policy(ft_cfg, xi_list, checkpoint, trial_dir / "finetune", env)
        except Exception as e:
            if envs is not None:
                envs.drop("finetune")
            raise TrialError(f"fine-tune failed: {type(e).__name__}: {e}", finetune_s=time.perf_counter() - t0) from e
        ft_s = time.perf_counter() - t0
        policy, iterations = str(ft["checkpoint"]), int(ft.get("iterations", 0))
        if ft.get("interrupted"):  # Ctrl-C / SIGTERM stopped the fine-tune early: a part-trained policy is no fitness
            return {"interrupted": True, "fitness": None, "iterations": iterations, "finetune_s": ft_s,
                    "evaluate_s": 0.0, "checkpoint": policy}
    t1 = time.perf_counter()
    try:
        ev_cfg = role_config(cfg, "evaluate")
        env = None if envs is None else envs.get("evaluate", ev_cfg, xi_list)
        ev = policies.evaluate(ev_cfg, xi_list, policy, env=env)
        jobs.write_eval_json(trial_dir / "eval.json", ev)  # refuses a non-finite mean return
    except Exception as e:
        if envs is not None:
            envs.drop("evaluate")
        raise TrialError(f"evaluation failed: {type(e).__name__}: {e}", finetune_s=ft_s, iterations=iterations,
                         checkpoint=policy, evaluate_s=time.perf_counter() - t1) from e
    ev_s = time.perf_counter() - t1
    compiled = warp_runtime.compile_stats().since(compiled_before)
    out = {"fitness": float(ev["mean_return"]), "stderr": ev.get("stderr"), "iterations": iterations,
           "finetune_s": ft_s, "evaluate_s": ev_s, "checkpoint": policy,
           # Warp kernels this candidate compiled (a cold kernel cache) rather than loaded; within finetune_s/evaluate_s
           "warp_compile_s": round(compiled.compile_s, 3), "warp_compiled_modules": compiled.compiled}
    out.update({k: v for k, v in _scalar_items(ev).items()
                if k not in ("mean_return", "stderr", "checkpoint", "wall_s", "task", "seed")})
    return out


def load_target(spec: str):
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


def _die_with_parent():  # runs in the child between fork and exec
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


class ParkourFitness:
    """fitness(xi, trial_dir) -> result dict, for codesign.loop."""

    def __init__(self, cfg: DictConfig, method: str, checkpoint: str | None, mode: str = "inprocess",
                 timeout_s: float | None = None, target: str = "codesign.fitness:evaluate_candidate",
                 reuse_env: bool = False):
        method_of(method)
        if mode not in ("inprocess", "subprocess"):
            raise UserError(f"codesign.candidate_mode must be inprocess or subprocess, got {mode!r}")
        self.cfg, self.method, self.checkpoint, self.mode = cfg, method, checkpoint, mode
        self.timeout_s = float(timeout_s) if timeout_s else None
        self.target = target  # "module:function" with evaluate_candidate's signature (tests point it elsewhere)
        self.envs = EnvCache() if reuse_env and mode == "inprocess" else None

    def __call__(self, xi, trial_dir: Path) -> dict:
        if self.mode == "inprocess":
            extra = {} if self.envs is None else {"envs": self.envs}
            return load_target(self.target)(self.cfg, xi, self.method, self.checkpoint, Path(trial_dir), **extra)
        return self._subprocess(xi, Path(trial_dir))

    def _subprocess(self, xi, trial_dir: Path) -> dict:
        trial_dir.mkdir(parents=True, exist_ok=True)
        job = trial_dir / "candidate.yaml"
        result = trial_dir / "result.json"
        result.unlink(missing_ok=True)
        result.with_name("error.json").unlink(missing_ok=True)
        OmegaConf.save(OmegaConf.create({"cfg": OmegaConf.to_container(self.cfg, resolve=True),
                                         "xi": [float(v) for v in np.asarray(xi).ravel()], "method": self.method,
                                         "checkpoint": self.checkpoint, "result": str(result),
                                         "target": self.target}), job)
        log = trial_dir / "candidate.log"
        t0 = time.perf_counter()
        with open(log, "ab") as lf:
            proc = subprocess.Popen([sys.executable, "-m", "codesign.candidate", str(job)], cwd=REPO_ROOT,
                                    stdout=lf, stderr=subprocess.STDOUT, start_new_session=True,
                                    preexec_fn=_die_with_parent)
            try:
                rc = proc.wait(timeout=self.timeout_s)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
                raise TrialError(f"candidate timed out after {self.timeout_s:g} s (log: {log})",
                                 finetune_s=time.perf_counter() - t0) from None
            except BaseException:  # KeyboardInterrupt / SystemExit: do not leave the child training
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
                raise
        if rc != 0 or not result.exists():
            err = result.with_name("error.json")
            if err.exists():  # the child caught the exception and said what it was
                info = json.loads(err.read_text())
                raise TrialError(f"{info.pop('error')} (log: {log})", **info)
            tail = log.read_text(errors="replace").strip().splitlines()[-6:]
            how = f"killed by signal {-rc}" if rc < 0 else f"exited with {rc}"
            raise TrialError(f"candidate process {how}: " + " | ".join(tail)[-1500:] + f" (log: {log})",
                             finetune_s=time.perf_counter() - t0)
        return json.loads(result.read_text())
