"""The one way a config of this project is composed: conf/<name>.yaml with its defaults list and command-line
overrides, by Hydra's compose API (not ``@hydra.main``, so a bad override is an exception the caller turns into one
line). Every job, CLI, benchmark and test composes through ``compose``."""

from __future__ import annotations

from pathlib import Path

from hydra import compose as hydra_compose
from hydra import initialize_config_dir
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf, open_dict
from omegaconf.errors import OmegaConfBaseException

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


class ConfigError(ValueError):
    """A config that cannot be composed (unknown file, group option or key; a malformed override): one line."""


def compose(name: str | None, overrides=(), *, run_dir: bool = False) -> DictConfig | tuple[DictConfig, Path]:
    """conf/<name>.yaml composed with ``overrides``; ``name`` in a group ("env/default", "experiments/ablate") gives
    that file's node (cfg.env, cfg.experiments), None only the overridden groups ("+algo=dreg"). Returned writable
    but struct (a misspelt key is an error). ``run_dir=True``: (cfg, hydra.run.dir), the hydra node dropped."""
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3", job_name=name or "compose"):
            cfg = hydra_compose(config_name=name, overrides=list(overrides), return_hydra_config=run_dir)
        where = Path(str(cfg.hydra.run.dir)) if run_dir else None
    except (HydraException, OmegaConfBaseException) as e:
        raise ConfigError(" ".join(str(e).split())) from None
    OmegaConf.set_readonly(cfg, False)
    if run_dir:
        with open_dict(cfg):
            del cfg["hydra"]
        return cfg, where
    for part in (name or "").split("/")[:-1]:
        cfg = cfg[part]
    return cfg


def device_error(device: str, here: bool = True) -> str | None:
    """Why ``device`` cannot run here (a one-line message), or None: cpu, or a CUDA device this machine has.
    ``here=False`` (a job that runs on another machine): only its spelling is checked."""
    import re

    import torch

    if device == "cpu":
        return None
    m = re.fullmatch(r"cuda(?::(\d+))?", device)
    if m is None:
        return f"device must be cpu, cuda or cuda:N, got {device!r}"
    if not here:
        return None
    if not torch.cuda.is_available():
        return (f"device={device} but torch sees no CUDA device here (CPU build of torch, or no GPU visible): "
                "pass device=cpu")
    index, count = int(m.group(1) or 0), torch.cuda.device_count()
    if index >= count:
        return f"device={device} but only {count} CUDA device(s) are visible (cuda:0 ... cuda:{count - 1})"
    return None
