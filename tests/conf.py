"""Config files for tests, composed by Hydra as the jobs compose them (a file's own defaults list applied)."""

from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, OmegaConf

CONF = Path(__file__).resolve().parents[1] / "conf"


def group(path: str, overrides=()) -> DictConfig:
    """conf/<path>.yaml (e.g. "env/default") with its defaults list, as the node a job sees (cfg.env); overrides
    relative to its group ("rewards=paper"). Unlocked: tests merge new keys into it."""
    parts = path.split("/")
    prefix = "/".join(parts[:-1])
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name=path, overrides=[f"{prefix}/{o}" if prefix else o for o in overrides])
    for p in parts[:-1]:
        cfg = cfg[p]
    OmegaConf.set_struct(cfg, False)
    return cfg
