"""``python -m codesign.run [overrides]``: BO over ξ with an embedded fine-tune per candidate (paper Sec. II-D).

Runs ``codesign.n_trials`` trials into ``run_dir`` (default ``runs/codesign/<task>-<method>``). Running it again on a
run dir that holds a record resumes it: the GP is refit from ``trials.jsonl``, finished trials are never re-run and the
ones that were in flight restart. A record of another task / method / search space there is refused. The report
(``report.md`` + plots) is written at the end; ``python -m codesign.report RUN_DIR`` rebuilds it any time.

Examples::

    python -m codesign.run checkpoint=checkpoints/pretrain.pt task=long_jump
    python -m codesign.run checkpoint=... codesign.method=online_pcodp codesign.q=2
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Callable

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from codesign.dispatch import build_dispatch
from codesign.fitness import METHODS, REPO_ROOT, ParkourFitness
from codesign.loop import CodesignLoop, LoopSettings
from codesign.record import TrialRecord
from codesign.space import CodesignError, SearchSpace

OVERRIDES_NAME = "overrides.json"


def task_name(cfg: DictConfig) -> str:
    task = cfg.get("task") or {}
    name = task.get("name") if hasattr(task, "get") else None
    if not name:
        raise CodesignError("config has no task.name; compose a task group (task=long_jump|high_jump|parkour)")
    return str(name)


def checkpoint_path(ckpt) -> Path:
    """A checkpoint= value as a path; a relative one that is not there but is in the repo (the shipped default,
    checkpoints/...) is taken from the repo, so it works from any working directory."""
    path = Path(str(ckpt)).expanduser()
    if not path.is_absolute() and not path.is_file() and (REPO_ROOT / path).is_file():
        path = REPO_ROOT / path
    return path


def resolve_checkpoint(cfg: DictConfig, method: str) -> str | None:
    """The checkpoint ``method`` needs, as an absolute path, checked up front (an unreadable or wrong kind of
    checkpoint would fail every trial): an rsl-rl generalist for ours / online_pcodp, an offline model of the
    matching kind (python -m codesign.offline) for offline_pcodp / eat."""
    ckpt = cfg.get("checkpoint")
    if method == "scratch":
        return None
    if not ckpt:
        raise CodesignError(f"codesign.method={method} needs checkpoint=PATH to the pretrained generalist")
    path = checkpoint_path(ckpt)
    if not path.is_file():
        raise CodesignError(f"checkpoint {path} does not exist")
    try:
        from codesign.offline.policy import KINDS, METHOD_OF, OfflineCheckpointError, read_offline
        from parkour.jobs import JobError, read_checkpoint
    except ImportError:  # the loop's tests run without the simulator
        return str(path.resolve())
    try:
        offline = read_offline(path)
        if method in KINDS:
            if offline is None or offline["offline_kind"] != KINDS[method]:
                raise CodesignError(f"codesign.method={method} needs a {KINDS[method]} model from `python -m "
                                    f"codesign.offline offline.method={method}`; {path} is not one")
        elif offline is not None:
            raise CodesignError(f"{path} is an offline {offline['offline_kind']} model; codesign.method={method} "
                                f"needs an rsl-rl generalist (for this model use codesign.method="
                                f"{METHOD_OF[offline['offline_kind']]})")
        else:
            read_checkpoint(path)
    except (JobError, OfflineCheckpointError) as e:
        raise CodesignError(str(e)) from None
    return str(path.resolve())


def prepare(cfg: DictConfig):
    """Validate everything that can be checked before the run dir is touched.
    Returns (space, meta, settings, checkpoint)."""
    cd = cfg.codesign
    method = str(cd.method)
    if method not in METHODS:
        raise CodesignError(f"codesign.method must be one of {list(METHODS)}, got {method!r}")
    space = SearchSpace.from_bounds(cfg.morphology.bounds, limits=cd.get("limits") or (0.6, 1.4))
    settings = LoopSettings(n_trials=int(cd.n_trials), n_init=int(cd.n_init), q=int(cd.q),
                            workers=int(cd.get("workers", 1)), seed=int(cfg.get("seed", 0)),
                            max_consecutive_failures=int(cd.get("max_consecutive_failures", 0))).check()
    if str(cd.get("dispatch", "local")) != "local":
        # one submitit job (a process of its own) per candidate: the whole q-batch runs at once
        settings.workers = max(settings.workers, settings.q)
    elif settings.workers > 1 and str(cd.get("candidate_mode", "inprocess")) != "subprocess":
        # two fine-tunes in one process would share torch / Warp state across threads
        raise CodesignError("codesign.workers > 1 needs codesign.candidate_mode=subprocess")
    checkpoint = resolve_checkpoint(cfg, method)
    meta = {"task": task_name(cfg), "bounds": space.bounds, "method": method, "xi_names": list(space.names),
            "checkpoint": checkpoint, "seed": settings.seed, "n_init": settings.n_init, "q": settings.q}
    return space, meta, settings, checkpoint


def _save_config(cfg: DictConfig, run_dir: Path) -> None:
    """config.yaml for the first session, config.resume-K.yaml for later ones: earlier snapshots are never replaced."""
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
    space, meta, settings, checkpoint = prepare(cfg)
    cd = cfg.codesign
    run_dir = Path(str(cfg.run_dir)).expanduser().resolve()
    dispatched = str(cd.get("dispatch", "local")) != "local"
    if fitness is None:  # dispatched: each job is a fresh process running one candidate in-process
        fitness = ParkourFitness(cfg, meta["method"], checkpoint,
                                 mode="inprocess" if dispatched else str(cd.get("candidate_mode", "inprocess")),
                                 timeout_s=cd.get("candidate_timeout_s"),
                                 reuse_env=bool(cd.get("reuse_env", False)) and not dispatched)
    fitness = build_dispatch(cfg, fitness) or fitness  # codesign.dispatch: submitit jobs (None for local)
    with TrialRecord(run_dir, meta, resume=bool(cfg.get("resume", True))) as record:
        if record.meta.get("checkpoint") != meta["checkpoint"]:
            log(f"[codesign] WARNING: the record's trials used checkpoint {record.meta.get('checkpoint')}, "
                f"this session uses {meta['checkpoint']}")
        _save_config(cfg, run_dir)
        if overrides is not None and not (run_dir / OVERRIDES_NAME).exists():
            (run_dir / OVERRIDES_NAME).write_text(json.dumps(list(overrides)))
        log(f"[codesign] task={meta['task']} method={meta['method']} bounds={meta['bounds']} run_dir={run_dir}")
        bo_cfg = OmegaConf.to_container(cd.bo, resolve=True) if cd.get("bo") else {}
        CodesignLoop(record, space, fitness, settings, bo_cfg, log=log).run()
    if cd.get("report", True):
        from codesign.report import write_report

        report = write_report(run_dir, bo_cfg=bo_cfg)
        log(f"[codesign] report: {report}")
    return run_dir


def resume_config(cfg: DictConfig, overrides: list[str]) -> tuple[DictConfig, list[str]]:
    """In a run dir made by an earlier session, recompose with that session's command line first and this one's
    after it: ``python -m codesign.run run_dir=D`` then continues D as it was started (same task, checkpoint, ...)."""
    saved_path = Path(str(cfg.run_dir)).expanduser() / OVERRIDES_NAME
    if not cfg.get("resume", True) or not saved_path.is_file():
        return cfg, overrides
    saved = json.loads(saved_path.read_text())
    from codesign.config import compose_config

    print(f"[codesign] resuming {saved_path.parent} with its saved overrides {saved} + {overrides}")
    return compose_config("codesign", [*saved, *overrides]), overrides


@hydra.main(version_base=None, config_path="../conf", config_name="codesign")
def main(cfg: DictConfig) -> None:
    try:
        overrides = list(HydraConfig.get().overrides.task)
        cfg, overrides = resume_config(cfg, overrides)
        run_codesign(cfg, overrides=overrides)
    except CodesignError as e:
        print(f"codesign: error: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
