"""``python -m codesign.run [overrides]``: BO over ξ with an embedded fine-tune per candidate (paper Sec. II-D).

Runs ``codesign.n_trials`` trials into ``run_dir`` (default ``runs/codesign/<task>-<method>``). Running it again on a
run dir that holds a record resumes it: the GP is refit from ``trials.jsonl``, finished trials are never re-run and the
ones that were in flight restart. A record of another task / method / search space there is refused. The report
(``report.md`` + plots) is written at the end; ``python -m codesign.report RUN_DIR`` rebuilds it any time.

Examples::

    python -m codesign.run task=long_jump                        # checkpoint: the shipped generalist (conf/codesign.yaml)
    python -m codesign.run checkpoint=runs/pretrain/<stamp>/model_5999.pt task=high_jump
    python -m codesign.run checkpoint=... codesign.method=online_pcodp codesign.q=2
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Callable

from omegaconf import DictConfig, OmegaConf

from codesign.config import check_values, cli_main
from codesign.dispatch import build_dispatch
from codesign.fitness import ParkourFitness, check_candidate_configs, fitness_meta, method_of, resolve_checkpoint
from codesign.loop import CodesignLoop, LoopSettings
from codesign.record import TrialRecord
from codesign.report import write_report
from codesign.space import SearchSpace
from envs.config import compose, override_key
from envs.errors import UserError
from envs.warp_runtime import resolve_cache_dir

OVERRIDES_NAME = "overrides.json"


def task_name(cfg: DictConfig) -> str:
    task = cfg.get("task") or {}
    name = task.get("name") if hasattr(task, "get") else None
    if not name:
        raise UserError("config has no task.name; compose a task group (task=long_jump|high_jump|parkour)")
    return str(name)


def _integer(cfg: DictConfig, key: str) -> int:
    """cfg's value at the dotted ``key``, which must be an integer."""
    value = OmegaConf.select(cfg, key)
    if isinstance(value, bool) or not isinstance(value, int):
        raise UserError(f"{key} must be an integer, got {value!r}")
    return value


def prepare(cfg: DictConfig, real_candidates: bool = True):
    """Validate everything that can be checked before the run dir is touched.
    Returns (space, meta, settings, checkpoint)."""
    check_values(cfg)  # every numeric key, before the integer-only reads below
    cd = cfg.codesign
    method = str(cd.method)
    method_of(method)
    space = SearchSpace.from_bounds(cfg.morphology.bounds, limits=cd.limits)
    settings = LoopSettings(n_trials=_integer(cfg, "codesign.n_trials"), n_init=_integer(cfg, "codesign.n_init"),
                            q=_integer(cfg, "codesign.q"), workers=_integer(cfg, "codesign.workers"),
                            seed=_integer(cfg, "seed"),
                            max_consecutive_failures=_integer(cfg, "codesign.max_consecutive_failures"),
                            retry_failed=bool(cd.retry_failed)).check()
    if str(cd.dispatch) != "local":
        # one submitit job (a process of its own) per candidate: the whole q-batch runs at once
        settings.workers = max(settings.workers, settings.q)
    elif settings.workers > 1 and str(cd.candidate_mode) != "subprocess":
        # two fine-tunes in one process would share torch / Warp state across threads
        raise UserError("codesign.workers > 1 needs codesign.candidate_mode=subprocess")
    if real_candidates:  # the fine-tune / evaluation jobs each candidate runs (not an injected fitness)
        check_candidate_configs(cfg, method, check_device=str(cd.dispatch) != "slurm")
    checkpoint = resolve_checkpoint(cfg, method)
    meta = {"task": task_name(cfg), "bounds": space.bounds, "method": method, "xi_names": list(space.names),
            "checkpoint": checkpoint, "seed": settings.seed, "n_init": settings.n_init, "q": settings.q,
            "fitness": fitness_meta(cfg, checkpoint)}
    return space, meta, settings, checkpoint


def _save_config(cfg: DictConfig, run_dir: Path) -> None:
    """config.yaml for the first invocation, config.resume-K.yaml for each resume: earlier ones are never replaced."""
    path = run_dir / "config.yaml"
    k = 1
    while path.exists():
        path = run_dir / f"config.resume-{k}.yaml"
        k += 1
    OmegaConf.save(cfg, path)


def run_codesign(cfg: DictConfig, fitness: Callable | None = None, log: Callable[[str], None] = print,
                 overrides: list[str] | None = None) -> Path:
    """The whole job; ``fitness`` overrides the real fine-tune+evaluate (tests, demos with a synthetic objective).
    ``overrides`` (the command line) are saved with a new run so that a bare resume can recompose the same config."""
    space, meta, settings, checkpoint = prepare(cfg, real_candidates=fitness is None)
    cd = cfg.codesign
    run_dir = Path(str(cfg.run_dir)).expanduser().resolve()
    dispatched = str(cd.dispatch) != "local"
    if dispatched and cfg.get("warp") is not None and cfg.warp.get("cache_dir"):
        # every job compiles into (or loads from) the kernel cache this process names, wherever it starts
        cfg.warp.cache_dir = str(resolve_cache_dir(cfg.warp.cache_dir))
    if fitness is None:  # dispatched: each job is a fresh process running one candidate in-process
        fitness = ParkourFitness(cfg, meta["method"], checkpoint,
                                 mode="inprocess" if dispatched else str(cd.candidate_mode),
                                 timeout_s=cd.candidate_timeout_s,
                                 reuse_env=bool(cd.reuse_env) and not dispatched)
    fitness = build_dispatch(cfg, fitness) or fitness  # codesign.dispatch: submitit jobs (None for local)
    with TrialRecord(run_dir, meta, resume=bool(cfg.resume)) as record:
        if record.meta.get("checkpoint") != meta["checkpoint"]:
            log(f"[codesign] WARNING: the record's trials used checkpoint {record.meta.get('checkpoint')}, "
                f"this run uses {meta['checkpoint']}")
        if record.meta.get("fitness") != meta["fitness"]:
            log(f"[codesign] WARNING: the record's fitness was measured as {record.meta.get('fitness')}, this run "
                f"measures {meta['fitness']}: their values do not compare")
        _save_config(cfg, run_dir)
        if overrides is not None and not (run_dir / OVERRIDES_NAME).exists():
            (run_dir / OVERRIDES_NAME).write_text(json.dumps(list(overrides)))
        log(f"[codesign] task={meta['task']} method={meta['method']} bounds={meta['bounds']} run_dir={run_dir}")
        bo_cfg = OmegaConf.to_container(cd.bo, resolve=True)
        CodesignLoop(record, space, fitness, settings, bo_cfg, log=log).run()
    if cd.report:
        report = write_report(run_dir, bo_cfg=bo_cfg)
        log(f"[codesign] report: {report}")
    return run_dir


def resume_config(cfg: DictConfig, overrides: list[str]) -> tuple[DictConfig, list[str]]:
    """In a run dir made by an earlier invocation, recompose with its command line first and this one's
    after it: ``python -m codesign.run run_dir=D`` then continues D as it was started (same task, checkpoint, ...)."""
    saved_path = Path(str(cfg.run_dir)).expanduser() / OVERRIDES_NAME
    if not cfg.resume or not saved_path.is_file():
        return cfg, overrides
    saved = json.loads(saved_path.read_text())
    print(f"[codesign] resuming {saved_path.parent} with its saved overrides {saved} + {overrides}")
    return compose("codesign", [*saved, *overrides]), overrides


def task_overrides(argv: list[str]) -> list[str]:
    """The overrides that configure the run (those of the hydra node, e.g. hydra.run.dir, do not)."""
    return [a for a in argv if override_key(a).replace("/", ".").split(".")[0] != "hydra"]


def main(argv: list[str] | None = None) -> int:
    """Composed with Hydra's compose API rather than ``@hydra.main``, so that bad input (an unknown override
    included) is one line on stderr and exit status 2, as in the parkour jobs."""
    def body(args):
        cfg, overrides = resume_config(compose("codesign", args), task_overrides(args))
        run_codesign(cfg, overrides=overrides)

    return cli_main("codesign", "codesign", __doc__, argv, body,
                    "rerun the same command to resume (trials in flight stay pending)")


if __name__ == "__main__":
    sys.exit(main())
