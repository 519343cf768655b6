"""Command-line front end shared by ``python -m parkour.{pretrain,finetune,evaluate} [hydra overrides]``.

The config is composed with Hydra's compose API rather than ``@hydra.main`` so that every failure (an unknown
override, a bad ξ, a missing or incompatible checkpoint, an occupied run dir) is reported as one line and exit
status 2, and so that Hydra never writes into a run dir before the job has validated its input.  ``hydra.run.dir``
is honoured (default runs/<job>/<timestamp>).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from omegaconf import OmegaConf

from envs.config import compose, override_key
from envs.errors import UserError, one_line
from parkour import api, jobs
from parkour.interrupts import sigterm_as_interrupt
from parkour.job_config import RUN_LOCATION_KEYS, resume_overrides, validate_job_config

USAGE = """usage: python -m parkour.{job} [key=value ...]   (Hydra overrides)
  e.g. experiment=smoke device=cuda:0 env.num_envs=6144 runner.max_iterations=6000 seed=2
       hydra.run.dir=runs/x resume=true      (continue a killed run from its last checkpoint)
  pretrain: dr=spatial|none|temporal algo=dreg|normal|areg|ppg task=parkour|long_jump|high_jump
  finetune: checkpoint=PATH|null morphology.xi=[a,b,c,d]
  evaluate: checkpoint=PATH morphology.xi=[a,b,c,d] [evaluate.out_json=PATH]"""


def _run(job: str, argv: list[str]) -> int:
    if any(a in ("-h", "--help") for a in argv):
        print(USAGE.format(job=job))
        return 0
    overrides = list(argv)
    cfg, run_dir = compose(job, overrides, run_dir=True)
    if cfg.resume:
        overrides = resume_overrides(run_dir, overrides)
        cfg, _ = compose(job, overrides + [f"hydra.run.dir={run_dir}", "resume=true"], run_dir=True)
    validate_job_config(cfg)
    jobs.check_writable(run_dir)
    if job == "evaluate" and cfg.evaluate.out_json:
        jobs.check_writable(Path(str(cfg.evaluate.out_json)).parent, "directory of evaluate.out_json")
    saved = [o for o in overrides if override_key(o) not in RUN_LOCATION_KEYS]

    if job == "pretrain":
        out = api.pretrain(cfg, run_dir, overrides=saved)
    elif job == "finetune":
        if OmegaConf.is_missing(cfg, "checkpoint"):
            raise UserError("finetune needs checkpoint=PATH (a pretrained model_<it>.pt) or checkpoint=null "
                            "(standard training from scratch)")
        out = api.finetune(cfg, cfg.morphology.xi, cfg.checkpoint, run_dir, overrides=saved)
    elif job == "evaluate":
        if OmegaConf.is_missing(cfg, "checkpoint") or not cfg.checkpoint:
            raise UserError("evaluate needs checkpoint=PATH")
        jobs.claim_run_dir(run_dir, resume=False)
        target = Path(str(cfg.evaluate.out_json or run_dir / "eval.json"))
        if target.exists():  # an earlier result is never replaced
            raise UserError(f"evaluate.out_json={target} already exists: choose another file or remove it")
        out = api.evaluate(cfg, cfg.morphology.xi, cfg.checkpoint)
        jobs.write_eval_json(target, out)  # only a finite result is written
        run_dir.mkdir(parents=True, exist_ok=True)  # only after success: bad input leaves no run dir
        OmegaConf.save(cfg, run_dir / "config.yaml", resolve=True)
        out = {k: v for k, v in out.items() if k != "returns"}
        out["json"] = str(target)
    else:
        raise ValueError(job)
    out.pop("progress", None)
    print(json.dumps(out, indent=1))
    return 130 if out.get("interrupted") else 0


def main(job: str, argv: list[str] | None = None) -> int:
    # SIGTERM (a scheduler's kill, `timeout`) stops training like Ctrl-C: the last iteration is saved and exported.
    try:
        with sigterm_as_interrupt():
            return _run(job, sys.argv[1:] if argv is None else list(argv))
    except UserError as e:
        print(f"{job}: error: {one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{job}: interrupted", file=sys.stderr)
        return 130
