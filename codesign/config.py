"""Compose conf/<name>.yaml outside a Hydra app (codesign.run, codesign.heatmap, demo, tests); bad overrides are a
CodesignError."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Callable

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


def cli_main(prog: str, name: str, doc: str, argv, body: Callable[[list[str]], None], interrupted: str) -> int:
    """The front of the key=value CLIs (codesign.run, codesign.heatmap): ``body(argv)`` composes conf/<name>.yaml and
    runs; bad input (a CodesignError, an unknown override included) is one line on stderr and exit 2, Ctrl-C one
    line (``interrupted``) and exit 130."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if any(a in ("-h", "--help") for a in argv):
        print(doc.strip() + f"\n\nHydra overrides of conf/{name}.yaml (key=value ...).")
        return 0
    try:
        body(argv)
        return 0
    except CodesignError as e:
        print(f"{prog}: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted; {interrupted}", file=sys.stderr)
        return 130
