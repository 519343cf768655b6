"""Compose conf/<name>.yaml outside a Hydra app (codesign.run, codesign.heatmap, demo, tests); bad overrides are a
CodesignError."""

from __future__ import annotations

import sys
from typing import Callable

from omegaconf import DictConfig

from codesign.space import CodesignError
from envs.config import ConfigError, compose
from parkour.errors import sigterm_as_interrupt


def compose_config(name: str, overrides: list[str] | tuple = ()) -> DictConfig:
    """conf/<name>.yaml with overrides (envs.config.compose); a bad override is a CodesignError."""
    try:
        return compose(name, overrides)
    except ConfigError as e:
        raise CodesignError(str(e)) from None


def check_values(cfg: DictConfig) -> None:
    """Every numeric key of a co-design config (codesign.*, heatmap.*, offline.* and the jobs' groups) checked as
    the parkour jobs check theirs (parkour.job_config.check_values), before the run dir is touched."""
    from parkour.errors import JobError
    from parkour.job_config import check_values as check

    try:
        check(cfg)
    except JobError as e:
        raise CodesignError(str(e)) from None


def cli_main(prog: str, name: str, doc: str, argv, body: Callable[[list[str]], None], interrupted: str) -> int:
    """The front of the key=value CLIs (codesign.run, codesign.heatmap): ``body(argv)`` composes conf/<name>.yaml and
    runs; bad input (a CodesignError, an unknown override included) is one line on stderr and exit 2, Ctrl-C one
    line (``interrupted``) and exit 130."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if any(a in ("-h", "--help") for a in argv):
        print(doc.strip() + f"\n\nHydra overrides of conf/{name}.yaml (key=value ...).")
        return 0
    try:
        with sigterm_as_interrupt():  # SIGTERM as Ctrl-C: the candidate in flight stays pending, resumed next run
            body(argv)
        return 0
    except CodesignError as e:
        print(f"{prog}: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted; {interrupted}", file=sys.stderr)
        return 130
