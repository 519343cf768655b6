"""A job's config (composed by envs.config.compose): the overrides a resumed run keeps, checking its values and ξ
before anything is built, and the process-wide settings it implies (torch threads / TF32, seeds).
"""

from __future__ import annotations

import json
import random
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from envs.config import device_error, override_key
from envs.errors import UserError, one_line
from envs.morphology import validate_bounds, validate_xi
from parkour.config_rules import check_config
from parkour.distributed import rank_info

# What a resumed run may change on the command line (where it runs, how long, how fast; not what it learns: the
# CUDA graphs of the rollout policy step, of the update, of the terrain-box writes and of the resets replay the same
# computation); everything else comes from the run dir's saved overrides.
RESUME_MUTABLE = ("device", "runner.max_iterations", "runner.save_interval", "torch_threads", "cuda_tf32",
                  "algo.cuda_graph_update", "algo.cuda_graph_act", "env.terrain.boxes_in_graph", "env.reset_in_graph",
                  "verbose", "runner.progress_s", "runner.git_diff", "sim.solver_limit_warnings", "warp.cache_dir",
                  "warp.compile_notice_s")
# Overrides that locate the run rather than configure it.
RUN_LOCATION_KEYS = ("resume", "hydra.run.dir")


# --------------------------------------------------------------------------------------------------- resumed runs
def resume_overrides(run_dir: Path, overrides: list[str]) -> list[str]:
    """The overrides a resumed run is composed with: the saved ones, plus the few that may change (RESUME_MUTABLE).

    Any other override that is not already among the saved ones is an error: a resumed run must stay the run it was.
    """
    saved_file = run_dir / "overrides.json"
    if not saved_file.is_file():
        raise UserError(f"resume=true but {run_dir} has no overrides.json (not a run dir of this project)")
    saved = json.loads(saved_file.read_text())
    extra = [o for o in overrides if override_key(o) not in RUN_LOCATION_KEYS and o not in saved]
    bad = [o for o in extra if override_key(o) not in RESUME_MUTABLE]
    if bad:
        raise UserError(
            f"resume=true continues the run saved in {run_dir} (overrides {saved}); {bad[0]!r} would change it "
            f"(only {', '.join(RESUME_MUTABLE)} may change)"
        )
    changed = {override_key(o) for o in extra}
    return [o for o in saved if override_key(o) not in changed] + extra


# ------------------------------------------------------------------------------------------------------ validation
def validate_morphology(cfg: DictConfig, required: bool) -> np.ndarray | None:
    """cfg.morphology.xi as a checked (4,) array (None if unset and not required)."""
    xi = cfg.morphology.xi
    if xi is None:
        if required:
            raise UserError(f"{cfg.job} needs a morphology: pass morphology.xi=[a,b,c,d]")
        return None
    values = OmegaConf.to_container(xi) if OmegaConf.is_config(xi) else xi
    return validate_xi(values, bounds=tuple(cfg.morphology.bounds))


def _checked_device(device: str) -> None:
    """cpu, or a CUDA device this machine has (torchrun's ranks are checked by parkour.distributed.configure)."""
    if rank_info().distributed:
        return
    why = device_error(device)
    if why is not None:
        raise UserError(why)


def check_values(cfg, prefix: str = "") -> None:
    """The type and range of every numeric key of ``cfg`` (parkour.config_rules: one rule per key, the key's name in
    the message), and the cross-key rules. ``prefix``: where ``cfg`` sits when it is a node of its own
    (conf/experiments/<name>.yaml composes as "experiments.<name>")."""
    try:
        plain = OmegaConf.to_container(cfg, resolve=True) if OmegaConf.is_config(cfg) else cfg
    except Exception as e:  # an interpolation that does not resolve: OmegaConf names the key
        raise UserError(one_line(e)) from None
    check_config(plain, prefix)


def validate_job_config(cfg: DictConfig, check_device: bool = True) -> None:
    """Check the values a job reads (types, ranges, the device, ξ) right after composing, before anything is built
    or written: a bad one would otherwise surface as a traceback from the env or the runner, some of them after
    the run dir was made. This (and parkour.api's entry points, through validate_morphology) is where ξ is checked:
    the env and the simulator take it as given. ``check_device=False``: the job runs elsewhere (a cluster node),
    only its spelling is checked."""
    def value(key: str):
        try:
            return OmegaConf.select(cfg, key, throw_on_missing=True)
        except Exception as e:  # a missing value (???) or an interpolation that does not resolve
            raise UserError(f"{key}: {one_line(e)}") from None

    check_values(cfg)
    if cfg.job in ("pretrain", "finetune") and value("runner.max_iterations") < 1:  # the jobs that train
        raise UserError(f"runner.max_iterations must be an integer >= 1 for {cfg.job}, got "
                        f"{value('runner.max_iterations')!r}")
    device = str(value("device"))
    if check_device:
        _checked_device(device)
    elif (why := device_error(device, here=False)) is not None:
        raise UserError(why)
    validate_bounds(value("morphology.bounds"))
    validate_morphology(cfg, required=False)


def with_xi(cfg: DictConfig, xi) -> DictConfig:
    """A copy of cfg with morphology.xi set (identical robots)."""
    out = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    out.morphology.xi = None if xi is None else [float(v) for v in np.asarray(xi, dtype=float).ravel()]
    return out  # type: ignore[return-value]


# ----------------------------------------------------------------------------------------------- process settings
def configure_torch(cfg: DictConfig) -> None:
    """cfg.torch_threads (null: torch's default).  On a CPU shared with other processes, 1 thread avoids OpenMP
    spin-waiting: measured 2.6 ms vs 33 ms for one 768x660x32 linear forward+backward on 2 loaded cores."""
    n = cfg.torch_threads
    if n:
        torch.set_num_threads(int(n))
    # cfg.cuda_tf32: TF32 tensor cores for fp32 matmuls/convolutions on CUDA (10-bit mantissa products, fp32
    # accumulation), as Isaac Lab's rsl-rl scripts set it; the CPU backend is left alone.
    tf32 = bool(cfg.cuda_tf32)
    torch.backends.cuda.matmul.allow_tf32 = tf32
    torch.backends.cudnn.allow_tf32 = tf32


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
