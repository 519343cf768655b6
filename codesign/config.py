"""The front of the co-design command lines: checking a config's values before the run dir is touched, and the
key=value CLI around a job (one line and exit 2 for a UserError, exit 130 for Ctrl-C)."""

from __future__ import annotations

import sys
from typing import Callable

from omegaconf import DictConfig

from envs.errors import UserError
from parkour.interrupts import sigterm_as_interrupt
from parkour.job_config import check_values as check_job_values


def check_values(cfg: DictConfig) -> None:
    """Every numeric key of a co-design config (codesign.*, heatmap.*, offline.* and the jobs' groups) checked as
    the parkour jobs check theirs (parkour.job_config.check_values), before the run dir is touched."""
    check_job_values(cfg)


def cli_main(prog: str, name: str, doc: str, argv, body: Callable[[list[str]], None], interrupted: str) -> int:
    """The front of the key=value CLIs (codesign.run, codesign.heatmap): ``body(argv)`` composes conf/<name>.yaml and
    runs; bad input (a UserError, an unknown override included) is one line on stderr and exit 2, Ctrl-C one
    line (``interrupted``) and exit 130."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if any(a in ("-h", "--help") for a in argv):
        print(doc.strip() + f"\n\nHydra overrides of conf/{name}.yaml (key=value ...).")
        return 0
    try:
        with sigterm_as_interrupt():  # SIGTERM as Ctrl-C: the candidate in flight stays pending, resumed next run
            body(argv)
        return 0
    except UserError as e:
        print(f"{prog}: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted; {interrupted}", file=sys.stderr)
        return 130
