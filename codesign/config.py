"""Compose conf/<name>.yaml outside a Hydra app (codesign.run, codesign.heatmap, demo, tests); bad overrides are a
CodesignError."""

from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from codesign.space import CodesignError

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


def compose_config(name: str, overrides: list[str] | tuple = ()) -> DictConfig:
    try:
        if GlobalHydra.instance().is_initialized():  # inside a @hydra.main app: it already points at conf/
            cfg = compose(config_name=name, overrides=list(overrides))
        else:
            with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3", job_name=name):
                cfg = compose(config_name=name, overrides=list(overrides))
    except (HydraException, OmegaConfBaseException) as e:
        raise CodesignError(" ".join(str(e).split())) from None
    OmegaConf.set_readonly(cfg, False)
    return cfg
