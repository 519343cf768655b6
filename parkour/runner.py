"""The rsl-rl runner of a job: ParkourRunner (job metadata in every checkpoint, atomic saves, progress lines),
its fallback log writer, building it from a job config, and the policies it hands out (inference, export).

What a job prints is its own ``[<job>]`` lines; rsl-rl's console output (its per-iteration block, the model
printouts, the git-diff note) and the ONNX exporter's warnings only appear with ``verbose=true``
(conf/job_defaults.yaml).
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import logging
import time
import warnings
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig

from rsl_rl.runners import OnPolicyRunner
from rsl_rl.utils.log_writer import LogWriter
from rsl_rl.utils.logger import Logger

from envs.errors import UserError, one_line
from parkour.checkpoints import adopt_checkpoint_layout, check_compatible
from parkour.fileio import atomic_torch_save
from parkour.train_cfg import build_train_cfg

META_FORMAT = "parkour-codesign/1"
REPO = Path(__file__).resolve().parents[1]
# rsl-rl's interval saves go through ParkourRunner.save; runner.save_interval=0 keeps only the final checkpoint, which
# rsl-rl's `it % save_interval` cannot express: it gets an interval no run reaches and the save skips the first.
_NO_INTERVAL = 1 << 62


@contextlib.contextmanager
def library_output(verbose: bool):
    """Within the block, what the libraries print to stdout (rsl-rl's print calls), their Python warnings and the
    ONNX exporter's log messages are dropped unless ``verbose``."""
    if verbose:
        yield
        return
    onnx_log = logging.getLogger("torch.onnx")
    level = onnx_log.level
    onnx_log.setLevel(logging.ERROR)
    try:
        with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        onnx_log.setLevel(level)


def episode_weighted_logs(steps: list[dict], per_step, count_key: str = "episodes_done") -> list[dict]:
    """One iteration's ``extras["log"]`` dicts as one, the per-episode keys averaged over episodes, not steps.

    Why: rsl-rl's logger averages each key over the steps of an iteration, every step alike. The parkour env's
    per-episode keys (rewards, falls, waypoints) are means over the episodes that ended in the step, and with
    ``env.reset_in_graph`` a step in which none ended logs zeros. Averaged step by step they are pulled toward 0
    whenever some steps end no episode (a few hundred robots, the start of a run). Here each step is weighted by
    its ``count_key``, which gives the mean over every episode of the iteration; the keys in ``per_step`` (means
    over the robots, e.g. the terrain level) keep rsl-rl's mean over steps. Logs without ``count_key`` pass as
    they are."""
    steps = [s for s in steps if s]
    if not steps or any(count_key not in s for s in steps):
        return steps
    stack = lambda k: torch.stack([torch.as_tensor(s[k], dtype=torch.float32).reshape(()) for s in steps])  # noqa: E731
    n = stack(count_key)
    total = float(n.sum())  # one sync per iteration, at log time
    out = {}
    for k in dict.fromkeys(k for s in steps for k in s):
        if any(k not in s for s in steps):
            continue
        if k == count_key:
            out[k] = n.mean()
        elif k in per_step:
            out[k] = stack(k).mean()
        elif total > 0:  # no episode ended in the whole iteration: nothing to average, so nothing is logged
            out[k] = (stack(k) * n).sum() / total
    return [out]


class ProgressLogger(Logger):
    """rsl-rl's Logger, which also hands each iteration's episode means to ``on_log(log_kwargs, episode)`` once it
    has logged them: the env's per-episode keys are first weighted by episodes (episode_weighted_logs), and the
    means are taken before rsl-rl's log clears its buffers."""

    def __init__(self, *, per_step_keys, on_log, verbose: bool = True, **kwargs):
        super().__init__(**kwargs)
        self.per_step_keys, self.on_log, self.verbose = per_step_keys, on_log, verbose

    def init_logging_writer(self) -> None:
        with library_output(self.verbose):  # "Storing git diff for ..."
            super().init_logging_writer()

    def log(self, **kw) -> None:
        if self.per_step_keys is not None:  # ep_extras stays empty where rsl-rl has no writer (other ranks)
            self.ep_extras[:] = episode_weighted_logs(self.ep_extras, self.per_step_keys)
        # rewards per term, falls, levels per type
        episode = {k: float(torch.as_tensor(v, dtype=torch.float32).mean())
                   for k, v in (self.ep_extras[0].items() if len(self.ep_extras) == 1 else ())}
        interrupted = None
        try:
            with library_output(self.verbose):  # rsl-rl's ~30-line block per iteration
                super().log(**kw)
        except KeyboardInterrupt as e:  # the iteration was trained: its row goes down with the interrupt's checkpoint
            interrupted = e
        self.on_log(kw, episode)
        if interrupted is not None:
            raise interrupted


class ParkourRunner(OnPolicyRunner):
    """OnPolicyRunner that embeds job metadata in every checkpoint, saves atomically (a kill mid-save never leaves
    a truncated model_<it>.pt for resume to trip on), appends one progress.jsonl row per iteration and prints a
    progress line for the first and last iteration and at most every ``progress_s`` seconds in between (0: every
    iteration). ``save_interval`` 0 in train_cfg: only the final checkpoint (and the one of an interruption)."""

    def __init__(self, env, train_cfg: dict, log_dir: str | None, device: str, meta: dict, *, job: str,
                 verbose: bool, progress_s: float, git_diff: bool):
        self.final_only = int(train_cfg["save_interval"]) == 0
        if self.final_only:
            train_cfg = {**train_cfg, "save_interval": _NO_INTERVAL}
        self.verbose, self.progress_s = bool(verbose), float(progress_s)
        self._last_it: int | None = None  # the last iteration of the learn() call in progress
        self._printed_at: float | None = None
        with library_output(self.verbose):  # rsl-rl prints the observation sets and both models
            super().__init__(env, train_cfg, log_dir=log_dir, device=device)
        obs = env.get_observations()
        self.meta = dict(meta, obs_dims={k: int(v.shape[-1]) for k, v in obs.items()},
                         num_actions=int(env.num_actions), obs_groups=self.cfg["obs_groups"])
        self.job = job
        self.progress: list[dict] = []
        base = self.logger  # rsl-rl's, as OnPolicyRunner built it (no writer yet): the same settings, plus a record
        self.logger = ProgressLogger(
            log_dir=base.log_dir, cfg=base.cfg, env_cfg=base.env_cfg, num_envs=base.num_envs,
            is_distributed=self.is_distributed, gpu_world_size=self.gpu_world_size,
            gpu_global_rank=self.gpu_global_rank, device=self.device,
            per_step_keys=getattr(env, "LOG_PER_STEP_KEYS", None), on_log=self._record, verbose=self.verbose)
        # rsl-rl records the code state of the repository around its own package (<run dir>/git/<repo>.diff), which
        # is this project only where the venv sits inside it: name this project's repository, or none
        self.logger.git_status_repos = [str(REPO)] if git_diff else []

    def learn(self, num_learning_iterations: int, init_at_random_ep_len: bool = False) -> None:
        start = 0 if self.current_learning_iteration is None else self.current_learning_iteration + 1
        self._last_it = start + int(num_learning_iterations) - 1
        try:
            super().learn(num_learning_iterations, init_at_random_ep_len=init_at_random_ep_len)
        finally:
            self._last_it = None

    def save(self, path: str, infos: dict | None = None) -> None:
        if self.final_only and self._last_it is not None and self.current_learning_iteration != self._last_it:
            return  # an interval save of a run that keeps only its final checkpoint
        saved = self.alg.save()
        saved["iter"] = self.current_learning_iteration
        if hasattr(self.env, "curriculum_state"):  # terrain levels: a resumed run goes on climbing from there
            saved["env_state"] = self.env.curriculum_state()
        saved["infos"] = self.meta if infos is None else infos
        atomic_torch_save(saved, path)
        self.logger.save_model(path, self.current_learning_iteration)  # type: ignore[arg-type]

    def _record(self, kw: dict, episode: dict) -> None:
        """One progress.jsonl line and one console line per iteration (ProgressLogger.on_log)."""
        buffers = self.logger.step_buffers
        mean = lambda key: float(np.mean(buffers[key])) if key in buffers and len(buffers[key]) else None  # noqa: E731
        take = getattr(getattr(self.env, "sim", None), "take_solver_limit_worlds", None)
        limit = take() if take is not None else None  # worlds whose solver used its whole budget this iteration
        row = {
            "it": kw["it"],
            "mean_reward": mean("Training/mean_reward"),
            "mean_episode_length": float(np.mean(self.logger.length_buffer)) if self.logger.length_buffer else None,
            "discounted_return_gamma": mean("Training/discounted_return_gamma"),
            "collect_s": kw["collect_time"],
            "learn_s": kw["learn_time"],
            **{f"loss/{k}": float(v) for k, v in kw["loss_dict"].items()},
            **{k: float(v) for k, v in kw["stats_dict"].items()},
            **{f"episode/{k}": v for k, v in episode.items()},
        }
        if limit is not None:
            row["solver_limit_worlds"] = limit
        self.progress.append(row)
        if self.logger.log_dir is not None:
            with open(Path(self.logger.log_dir) / "progress.jsonl", "a") as f:
                f.write(json.dumps(row) + "\n")
        now = time.monotonic()
        edge = kw["it"] in (kw["start_it"], kw["total_it"] - 1)
        if not (edge or self._printed_at is None or now - self._printed_at >= self.progress_s):
            return
        self._printed_at = now
        r = "n/a" if row["mean_reward"] is None else f"{row['mean_reward']:.3f}"
        levels = " ".join(f"{k[6:]} {v:.1f}" for k, v in episode.items() if k.startswith("level/"))
        where = f" | levels {levels} | parked {episode['parked']:.0%}" if levels and "parked" in episode else ""
        solver = f" | solver limit {limit}/{self.env.num_envs} worlds" if limit else ""
        print(f"[{self.job}] it {kw['it'] + 1}/{kw['total_it']} episode reward {r} "
              f"collect {kw['collect_time']:.2f}s learn {kw['learn_time']:.2f}s{where}{solver}", flush=True)


class ScalarsJsonlWriter(LogWriter):
    """Fallback rsl-rl log writer (scalars.jsonl in the run dir) where the tensorboard package is not installed."""

    def __init__(self, log_dir: str):
        Path(log_dir).mkdir(parents=True, exist_ok=True)
        self._file = open(Path(log_dir) / "scalars.jsonl", "a")

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        self._file.write(json.dumps({"tag": tag, "value": float(scalar_value), "step": int(global_step)}) + "\n")

    def stop(self) -> None:
        self._file.flush()


def build_runner(env, cfg: DictConfig, log_dir: Path | None) -> ParkourRunner:
    train_cfg = build_train_cfg(cfg.algo, cfg.runner, run_name=f"{cfg.job}:{cfg.algo.name}:{cfg.task.name}")
    if train_cfg["logger"] == "tensorboard" and importlib.util.find_spec("tensorboard") is None:
        print("[train] tensorboard is not installed: scalars go to <run dir>/scalars.jsonl", flush=True)
        train_cfg["logger"] = {"class_name": "parkour.runner:ScalarsJsonlWriter"}
    meta = {
        "format": META_FORMAT,
        "job": cfg.job,
        "algo": cfg.algo.name,
        "algo_class": cfg.algo.class_name,
        "task": cfg.task.name,
        "dr": cfg.dr.mode,
        "xi": None if cfg.morphology.xi is None else [float(v) for v in cfg.morphology.xi],
    }
    try:
        return ParkourRunner(env, train_cfg, None if log_dir is None else str(log_dir), cfg.device, meta, job=cfg.job,
                             verbose=bool(cfg.verbose), progress_s=float(cfg.runner.progress_s),
                             git_diff=bool(cfg.runner.git_diff))
    except (TypeError, ValueError) as e:  # unknown algorithm kwarg, bad obs group, ...
        raise UserError(f"cannot build the {cfg.algo.name} learner: {one_line(e)}") from None


def inference_policy(env, cfg: DictConfig, ckpt: dict, path):
    """The deterministic actor of a read checkpoint (``path`` for error messages) on env's device; the critic and
    optimizer are not loaded. ``policy(obs, stochastic_output=True)`` samples from its Gaussian instead."""
    runner = build_runner(env, adopt_checkpoint_layout(cfg, ckpt), None)
    check_compatible(ckpt, path, runner, need_critic=False)
    runner.alg.load(ckpt, {"actor": True, "critic": False, "optimizer": False, "iteration": False}, strict=True)
    return runner.get_inference_policy(device=str(env.device))


def export_policy(runner: ParkourRunner, run_dir: Path, export_cfg) -> dict:
    """TorchScript and ONNX copies of the final actor (normalizer included) under run_dir/exported/."""
    out = {}
    folder = run_dir / "exported"
    if export_cfg.jit:
        runner.export_policy_to_jit(str(folder), "policy.pt")
        out["jit"] = str(folder / "policy.pt")
    if export_cfg.onnx:
        try:
            with library_output(runner.verbose):  # the exporter's warnings (torchvision ops, pytree deprecations)
                runner.export_policy_to_onnx(str(folder), "policy.onnx")
            out["onnx"] = str(folder / "policy.onnx")
        except ImportError as e:  # onnx / onnxscript not installed (e.g. a bare GPU machine): keep the JIT export
            print(f"[export] ONNX export skipped: {one_line(e)}", flush=True)
    return out
