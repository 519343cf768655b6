"""Hydra config (groups ``algo`` and ``runner``) -> the plain dict rsl-rl's OnPolicyRunner reads.

rsl-rl 6.x reads: num_steps_per_env, save_interval, obs_groups, actor, critic, algorithm (class_name + the algorithm's
constructor kwargs), logger, check_for_nan, torch_compile_mode, run_name.  Everything else in our config (iteration
counts, export, the algorithm's display name) is consumed by parkour.jobs.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping

from omegaconf import DictConfig, OmegaConf

from parkour.algorithms.cuda_graphs import FLAGS, class_name_with_cuda_graphs

# Keys of the ``algo`` group that are ours, not constructor kwargs of the rsl-rl algorithm class.
ALGO_META_KEYS = ("name", "actor", "critic", "description")
# Keys of the ``runner`` group that rsl-rl reads.
RUNNER_KEYS = ("num_steps_per_env", "save_interval", "obs_groups", "logger", "check_for_nan", "torch_compile_mode")


def _plain(cfg) -> dict:
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    return copy.deepcopy(dict(cfg))


def build_train_cfg(algo: Mapping, runner: Mapping, run_name: str | None = None) -> dict:
    """Compose the rsl-rl train_cfg from the ``algo`` and ``runner`` config groups (a fresh dict each call:
    rsl-rl mutates it)."""
    algo, runner = _plain(algo), _plain(runner)
    algorithm = {k: v for k, v in algo.items() if k not in ALGO_META_KEYS}
    if "class_name" not in algorithm:
        raise ValueError("algo config needs class_name")
    # CUDA graphs are a layer over the algorithm, not part of it: with either switch on, the algorithm composed with
    # parkour.algorithms.cuda_graphs.CudaGraphs (which takes the switches; on the CPU it runs rsl-rl's act/update).
    flags = {k: bool(algorithm.pop(k)) for k in FLAGS if k in algorithm}
    if any(flags.values()):
        algorithm.update(class_name=class_name_with_cuda_graphs(algorithm["class_name"]), **flags)
    train_cfg = {k: runner[k] for k in RUNNER_KEYS if k in runner}
    train_cfg.update(actor=algo["actor"], critic=algo["critic"], algorithm=algorithm)
    if run_name is not None:
        train_cfg["run_name"] = run_name
    return train_cfg
