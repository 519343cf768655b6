"""Shared machinery of the pretrain / finetune / evaluate jobs: config, run dirs, checkpoints, the runner.

A job is: compose the Hydra config -> validate its values (validate_job_config), ξ and the checkpoint -> build the
env and the rsl-rl runner -> only then claim the run dir (so bad input never leaves a half-written dir, let alone over
an existing one) -> train -> export.  Every user error is a :class:`JobError` whose message is one line; the CLI
prints it and exits 2.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import random
import re
import time
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf, open_dict

from rsl_rl.runners import OnPolicyRunner
from rsl_rl.utils.log_writer import LogWriter
from parkour.distributed import is_main_process
from parkour.train_cfg import build_train_cfg

REPO = Path(__file__).resolve().parents[1]
CONF_DIR = REPO / "conf"
CHECKPOINT_RE = re.compile(r"^model_(\d+)\.pt$")
# What a resumed run may change on the command line (where it runs, how long, how fast; not what it learns: the
# CUDA graphs of the rollout policy step, of the update, of the terrain-box writes and of the resets replay the same
# computation); everything else comes from the run dir's saved overrides.
RESUME_MUTABLE = ("device", "runner.max_iterations", "runner.save_interval", "torch_threads", "cuda_tf32",
                  "algo.cuda_graph_update", "algo.cuda_graph_act", "env.terrain.boxes_in_graph", "env.reset_in_graph")
# Overrides that locate the run rather than configure it.
RUN_LOCATION_KEYS = ("resume", "hydra.run.dir")
META_FORMAT = "parkour-codesign/1"


class JobError(Exception):
    """Bad input to a job (config, checkpoint, ξ, run dir); the message is a single line."""


def one_line(msg) -> str:
    return " ".join(str(msg).split())


# ----------------------------------------------------------------------------------------------------------- config
def compose_job(job: str, overrides: list[str]) -> tuple[DictConfig, Path]:
    """Compose conf/<job>.yaml with command-line overrides; return (cfg without the hydra node, run dir)."""
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3", job_name=job):
            cfg = compose(config_name=job, overrides=list(overrides), return_hydra_config=True)
        run_dir = Path(str(cfg.hydra.run.dir))
    except HydraException as e:
        raise JobError(one_line(e)) from None
    with open_dict(cfg):
        del cfg["hydra"]
    return cfg, run_dir


def _override_key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


def resume_overrides(run_dir: Path, overrides: list[str]) -> list[str]:
    """The overrides a resumed run is composed with: the saved ones, plus the few that may change (RESUME_MUTABLE).

    Any other override that is not already among the saved ones is an error: a resumed run must stay the run it was.
    """
    saved_file = run_dir / "overrides.json"
    if not saved_file.is_file():
        raise JobError(f"resume=true but {run_dir} has no overrides.json (not a run dir of this project)")
    saved = json.loads(saved_file.read_text())
    extra = [o for o in overrides if _override_key(o) not in RUN_LOCATION_KEYS and o not in saved]
    bad = [o for o in extra if _override_key(o) not in RESUME_MUTABLE]
    if bad:
        raise JobError(
            f"resume=true continues the run saved in {run_dir} (overrides {saved}); {bad[0]!r} would change it "
            f"(only {', '.join(RESUME_MUTABLE)} may change)"
        )
    changed = {_override_key(o) for o in extra}
    return [o for o in saved if _override_key(o) not in changed] + extra


def validate_morphology(cfg: DictConfig, required: bool) -> np.ndarray | None:
    """cfg.morphology.xi as a checked (4,) array (None if unset and not required)."""
    from envs.morphology import MorphologyError, validate_xi

    xi = cfg.morphology.get("xi")
    if xi is None:
        if required:
            raise JobError(f"{cfg.job} needs a morphology: pass morphology.xi=[a,b,c,d]")
        return None
    try:
        values = OmegaConf.to_container(xi) if OmegaConf.is_config(xi) else xi
        return validate_xi(values, bounds=tuple(cfg.morphology.bounds))
    except MorphologyError as e:
        raise JobError(one_line(e)) from None


def _checked_device(device: str) -> None:
    """cpu, or a CUDA device this machine has (torchrun's ranks are checked by parkour.distributed.configure)."""
    from parkour.distributed import DistributedError, rank_info

    try:
        if rank_info().distributed:
            return
    except DistributedError as e:
        raise JobError(str(e)) from None
    if device == "cpu":
        return
    m = re.fullmatch(r"cuda(?::(\d+))?", device)
    if m is None:
        raise JobError(f"device must be cpu, cuda or cuda:N, got {device!r}")
    if not torch.cuda.is_available():
        raise JobError(f"device={device} but torch sees no CUDA device here (CPU build of torch, or no GPU "
                       "visible): pass device=cpu")
    index, count = int(m.group(1) or 0), torch.cuda.device_count()
    if index >= count:
        raise JobError(f"device={device} but only {count} CUDA device(s) are visible (cuda:0 ... cuda:{count - 1})")


def validate_job_config(cfg: DictConfig) -> None:
    """Check the values a job reads (types, ranges, the device, ξ) right after composing, before anything is built
    or written: a bad one would otherwise surface as a traceback from the env or the runner, some of them after
    the run dir was made."""
    from envs.morphology import MorphologyError, validate_bounds

    def value(key: str):
        try:
            return OmegaConf.select(cfg, key, throw_on_missing=True)
        except Exception as e:  # a missing value (???) or an interpolation that does not resolve
            raise JobError(f"{key}: {one_line(e)}") from None

    def integer(key: str, low: int, high: int | None = None) -> None:
        v = value(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < low or (high is not None and v > high):
            span = f"in [{low}, {high}]" if high is not None else f">= {low}"
            raise JobError(f"{key} must be an integer {span}, got {v!r}")

    integer("env.num_envs", 1)
    if cfg.get("job") != "evaluate":  # evaluation does not train
        integer("runner.max_iterations", 1)
    integer("seed", 0, 2**32 - 1)  # numpy's seed range
    if value("torch_threads") is not None:
        integer("torch_threads", 1)
    _checked_device(str(value("device")))
    try:
        validate_bounds(value("morphology.bounds"))
    except MorphologyError as e:
        raise JobError(one_line(e)) from None
    validate_morphology(cfg, required=False)


def with_xi(cfg: DictConfig, xi) -> DictConfig:
    """A copy of cfg with morphology.xi set (identical robots)."""
    out = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    out.morphology.xi = None if xi is None else [float(v) for v in np.asarray(xi, dtype=float).ravel()]
    return out  # type: ignore[return-value]


def configure_torch(cfg: DictConfig) -> None:
    """cfg.torch_threads (null: torch's default).  On a CPU shared with other processes, 1 thread avoids OpenMP
    spin-waiting: measured 2.6 ms vs 33 ms for one 768x660x32 linear forward+backward on 2 loaded cores."""
    n = cfg.get("torch_threads")
    if n:
        torch.set_num_threads(int(n))
    # cfg.cuda_tf32: TF32 tensor cores for fp32 matmuls/convolutions on CUDA (10-bit mantissa products, fp32
    # accumulation), as Isaac Lab's rsl-rl scripts set it; the CPU backend is left alone.
    tf32 = bool(cfg.get("cuda_tf32", False))
    torch.backends.cuda.matmul.allow_tf32 = tf32
    torch.backends.cudnn.allow_tf32 = tf32


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


# ------------------------------------------------------------------------------------------------------ checkpoints
def list_checkpoints(run_dir: Path) -> list[Path]:
    """model_<it>.pt in run_dir, by iteration."""
    if not Path(run_dir).is_dir():
        return []
    found = [(int(m.group(1)), p) for p in Path(run_dir).iterdir() if (m := CHECKPOINT_RE.match(p.name))]
    return [p for _, p in sorted(found)]


def read_checkpoint(path) -> dict:
    p = Path(str(path))
    if not p.is_file():
        raise JobError(f"checkpoint not found: {p}")
    try:
        ckpt = torch.load(p, map_location="cpu", weights_only=False)
    except Exception as e:  # truncated file, not a torch file, ...
        raise JobError(f"checkpoint {p} is not readable ({type(e).__name__}: {one_line(e)[:160]})") from None
    if not isinstance(ckpt, dict) or "actor_state_dict" not in ckpt:
        raise JobError(f"checkpoint {p} is not an rsl-rl checkpoint (no actor_state_dict)")
    # A diverged run saves NaN / inf weights without complaint; a job would train on or evaluate them to a NaN
    # return that looks like a result.
    for name, state in ckpt.items():
        if not name.endswith("_state_dict") or name == "optimizer_state_dict" or not isinstance(state, dict):
            continue
        for key, value in state.items():
            if torch.is_tensor(value) and value.is_floating_point() and not bool(torch.isfinite(value).all()):
                raise JobError(f"checkpoint {p}: {name.removesuffix('_state_dict')} tensor {key} holds non-finite "
                               "values (NaN or inf): the run that saved it diverged")
    return ckpt


def precheck_algo(ckpt: dict, path, cfg: DictConfig) -> None:
    """The cheap part of check_compatible, before the (slow) env is built: same algorithm."""
    algo = (ckpt.get("infos") or {}).get("algo")
    if algo not in (None, cfg.algo.name):
        raise JobError(f"checkpoint {path} was trained with algo={algo}, this job uses algo={cfg.algo.name} "
                       f"(pass algo={algo})")


def adopt_checkpoint_layout(cfg: DictConfig, ckpt: dict) -> DictConfig:
    """cfg with the observation groups each network of ``ckpt`` was trained on (its infos), where they differ: a
    policy trained on another actor input (e.g. [policy] alone) loads under today's defaults."""
    groups = (ckpt.get("infos") or {}).get("obs_groups")
    if not groups or OmegaConf.to_container(cfg.runner.obs_groups) == groups:
        return cfg
    out = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    out.runner.obs_groups = groups
    return out  # type: ignore[return-value]


def check_compatible(ckpt: dict, path, runner: "ParkourRunner", need_critic: bool = True) -> None:
    """Raise JobError unless the checkpoint's networks fit this job's runner (same algo, obs sizes, layout)."""
    info = ckpt.get("infos") or {}
    meta = runner.meta
    if info.get("algo") not in (None, meta["algo"]):
        raise JobError(
            f"checkpoint {path} was trained with algo={info['algo']}, this job uses algo={meta['algo']} "
            f"(pass algo={info['algo']})"
        )
    for group, dim in (info.get("obs_dims") or {}).items():
        if group in meta["obs_dims"] and meta["obs_dims"][group] != dim:
            raise JobError(
                f"checkpoint {path} expects observation group '{group}' of size {dim}, the env gives "
                f"{meta['obs_dims'][group]} (other env/task/observation config)"
            )
    nets = [("actor", runner.alg._raw_actor)] + ([("critic", runner.alg._raw_critic)] if need_critic else [])
    for name, model in nets:
        theirs = ckpt.get(f"{name}_state_dict")
        if theirs is None:
            raise JobError(f"checkpoint {path} has no {name}_state_dict")
        ours = model.state_dict()
        missing, unexpected = sorted(set(ours) - set(theirs)), sorted(set(theirs) - set(ours))
        if missing or unexpected:
            raise JobError(
                f"checkpoint {path}: the {name} network differs from this job's (missing {missing[:2]}, unexpected "
                f"{unexpected[:2]}): other algo or network config?"
            )
        for key, value in ours.items():
            if tuple(theirs[key].shape) != tuple(value.shape):
                raise JobError(
                    f"checkpoint {path}: {name} tensor {key} has shape {tuple(theirs[key].shape)}, this job needs "
                    f"{tuple(value.shape)} (other observation size or network config)"
                )


# ----------------------------------------------------------------------------------------------------------- runner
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


class ParkourRunner(OnPolicyRunner):
    """OnPolicyRunner that embeds job metadata in every checkpoint, saves atomically (a kill mid-save never leaves
    a truncated model_<it>.pt for resume to trip on) and appends one progress line per iteration."""

    def __init__(self, env, train_cfg: dict, log_dir: str | None, device: str, meta: dict, job: str = "train"):
        super().__init__(env, train_cfg, log_dir=log_dir, device=device)
        obs = env.get_observations()
        self.meta = dict(meta, obs_dims={k: int(v.shape[-1]) for k, v in obs.items()},
                         num_actions=int(env.num_actions), obs_groups=self.cfg["obs_groups"])
        self.job = job
        self.progress: list[dict] = []
        self._log = self.logger.log
        self.logger.log = self._log_and_record  # type: ignore[method-assign]

    def save(self, path: str, infos: dict | None = None) -> None:
        saved = self.alg.save()
        saved["iter"] = self.current_learning_iteration
        if hasattr(self.env, "curriculum_state"):  # terrain levels: a resumed run goes on climbing from there
            saved["env_state"] = self.env.curriculum_state()
        saved["infos"] = self.meta if infos is None else infos
        tmp = f"{path}.tmp"
        torch.save(saved, tmp)
        os.replace(tmp, path)
        self.logger.save_model(path, self.current_learning_iteration)  # type: ignore[arg-type]

    def _log_and_record(self, **kw) -> None:
        per_step = getattr(self.env, "LOG_PER_STEP_KEYS", None)
        if per_step is not None:  # ep_extras stays empty where rsl-rl has no writer (other ranks)
            self.logger.ep_extras[:] = episode_weighted_logs(self.logger.ep_extras, per_step)
        # the iteration's episode means (rsl-rl clears ep_extras in log): rewards per term, falls, levels per type
        episode = {k: float(torch.as_tensor(v, dtype=torch.float32).mean())
                   for k, v in (self.logger.ep_extras[0].items() if len(self.logger.ep_extras) == 1 else ())}
        self._log(**kw)
        buffers = self.logger.step_buffers
        mean = lambda key: float(np.mean(buffers[key])) if key in buffers and len(buffers[key]) else None  # noqa: E731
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
        self.progress.append(row)
        if self.logger.log_dir is not None:
            with open(Path(self.logger.log_dir) / "progress.jsonl", "a") as f:
                f.write(json.dumps(row) + "\n")
        r = "n/a" if row["mean_reward"] is None else f"{row['mean_reward']:.3f}"
        levels = " ".join(f"{k[6:]} {v:.1f}" for k, v in episode.items() if k.startswith("level/"))
        where = f" | levels {levels} | parked {episode['parked']:.0%}" if levels and "parked" in episode else ""
        print(f"[{self.job}] it {kw['it'] + 1}/{kw['total_it']} episode reward {r} "
              f"collect {kw['collect_time']:.2f}s learn {kw['learn_time']:.2f}s{where}", flush=True)


class ScalarsJsonlWriter(LogWriter):
    """Fallback rsl-rl log writer (scalars.jsonl in the run dir) where the tensorboard package is not installed."""

    def __init__(self, log_dir: str):
        Path(log_dir).mkdir(parents=True, exist_ok=True)
        self._file = open(Path(log_dir) / "scalars.jsonl", "a")

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        self._file.write(json.dumps({"tag": tag, "value": float(scalar_value), "step": int(global_step)}) + "\n")

    def stop(self) -> None:
        self._file.flush()


def build_env(cfg: DictConfig):
    from envs.parkour_env import ParkourEnv

    return ParkourEnv(cfg, cfg.device)


def build_runner(env, cfg: DictConfig, log_dir: Path | None) -> ParkourRunner:
    train_cfg = build_train_cfg(cfg.algo, cfg.runner, run_name=f"{cfg.job}:{cfg.algo.name}:{cfg.task.name}")
    if train_cfg.get("logger", "tensorboard") == "tensorboard" and importlib.util.find_spec("tensorboard") is None:
        print("[train] tensorboard is not installed: scalars go to <run dir>/scalars.jsonl", flush=True)
        train_cfg["logger"] = {"class_name": "parkour.jobs:ScalarsJsonlWriter"}
    meta = {
        "format": META_FORMAT,
        "job": cfg.job,
        "algo": cfg.algo.name,
        "algo_class": cfg.algo.class_name,
        "task": cfg.task.name,
        "dr": cfg.dr.mode,
        "xi": None if cfg.morphology.get("xi") is None else [float(v) for v in cfg.morphology.xi],
    }
    try:
        return ParkourRunner(env, train_cfg, None if log_dir is None else str(log_dir), cfg.device, meta, cfg.job)
    except (TypeError, ValueError) as e:  # unknown algorithm kwarg, bad obs group, ...
        raise JobError(f"cannot build the {cfg.algo.name} learner: {one_line(e)}") from None


def inference_policy(env, cfg: DictConfig, ckpt: dict, path):
    """The deterministic actor of a read checkpoint (``path`` for error messages) on env's device; the critic and
    optimizer are not loaded. ``policy(obs, stochastic_output=True)`` samples from its Gaussian instead."""
    runner = build_runner(env, adopt_checkpoint_layout(cfg, ckpt), None)
    check_compatible(ckpt, path, runner, need_critic=False)
    runner.alg.load(ckpt, {"actor": True, "critic": False, "optimizer": False, "iteration": False}, strict=True)
    return runner.get_inference_policy(device=str(env.device))


def env_xi(env) -> np.ndarray | None:
    xi = getattr(env, "xi", None)
    return None if xi is None else torch.as_tensor(xi).detach().cpu().numpy()


def claim_run_dir(run_dir: Path, resume: bool) -> None:
    """Make sure starting a run in run_dir overwrites nothing (resume continues it instead)."""
    if resume:
        return
    if run_dir.exists() and any(run_dir.iterdir()):
        raise JobError(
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
        "mode": "fixed" if cfg.morphology.get("xi") is not None else cfg.dr.mode,
        "bounds": list(cfg.morphology.bounds),
        "xi": None if xi is None else np.round(xi, 6).tolist(),
    }))


def write_eval_json(path, out: dict) -> None:
    """An evaluation result as JSON (tmp + rename: never half a file). A non-finite mean return is no fitness, so
    it is refused rather than written where it would pass for a result."""
    ret = out.get("mean_return")
    if isinstance(ret, bool) or not isinstance(ret, (int, float)) or not math.isfinite(ret):
        raise JobError(f"the evaluation's mean return is {ret!r}, not a finite number (diverged policy or "
                       f"simulation?); nothing was written to {path}")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_suffix(p.suffix + ".tmp")
    tmp.write_text(json.dumps(out, indent=1))
    tmp.replace(p)


def export_policy(runner: ParkourRunner, run_dir: Path, export_cfg) -> dict:
    """TorchScript and ONNX copies of the final actor (normalizer included) under run_dir/exported/."""
    out = {}
    folder = run_dir / "exported"
    if export_cfg.get("jit", True):
        runner.export_policy_to_jit(str(folder), "policy.pt")
        out["jit"] = str(folder / "policy.pt")
    if export_cfg.get("onnx", True):
        try:
            runner.export_policy_to_onnx(str(folder), "policy.onnx")
            out["onnx"] = str(folder / "policy.onnx")
        except ImportError as e:  # onnx / onnxscript not installed (e.g. a bare GPU machine): keep the JIT export
            print(f"[export] ONNX export skipped: {one_line(e)}", flush=True)
    return out


# ------------------------------------------------------------------------------------------------------------- train
def train(cfg: DictConfig, run_dir: Path, init_checkpoint: str | None = None, overrides: list[str] | None = None,
          callbacks=(), env=None) -> dict:
    """Train per cfg in run_dir: fresh, warm-started from init_checkpoint (actor+critic, fresh optimizer and
    iteration count), or, with cfg.resume, continued from run_dir's last checkpoint (everything restored)."""
    t0 = time.perf_counter()
    run_dir = Path(run_dir)
    resume = bool(cfg.get("resume", False))
    main = is_main_process()  # torchrun: only global rank 0 writes the run dir (parkour/distributed.py)
    if main:
        claim_run_dir(run_dir, resume)
    resume_from = None
    if resume:
        ckpts = list_checkpoints(run_dir)
        if not ckpts:
            raise JobError(f"resume=true but {run_dir} holds no model_<it>.pt checkpoint")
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
        restored = ""
        if ckpt.get("env_state") is not None and hasattr(env, "load_curriculum_state"):
            # With torchrun every rank gets rank 0's levels (its robots are the ones saved): same distribution.
            try:
                env.load_curriculum_state(ckpt["env_state"])
            except ValueError as e:
                raise JobError(f"cannot resume {resume_from}: {one_line(e)}") from None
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
            print(f"[{cfg.job}] interrupted after iteration {it}; resume=true continues from model_{it}.pt",
                  flush=True)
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
