"""``make demo`` / ``python -m codesign.demo [codesign overrides]``: a tiny end-to-end co-design on CPU.

1. the generalist: the co-design's default checkpoint (conf/codesign.yaml ``checkpoint``, the shipped
   ``checkpoints/generalist/model.pt``), else a short smoke pretrain (Spatial-DR over ξ, discount-regularized
   PPO; ``codesign.demo.pretrain_overrides``);
2. the co-design: ``codesign=demo experiment=smoke``: Sobol + qLogNEI trials, each a short fine-tune of the
   generalist on a handful of identical robots of that ξ, then its evaluation (the real Newton + rsl-rl stack);
3. the report (report.md, best_so_far.png, xi_pairs.png); its path is the last line printed.

Extra arguments are Hydra overrides of the co-design config, e.g. ``task=high_jump codesign.n_trials=8``, or
``checkpoint=PATH`` to skip step 1.
"""

from __future__ import annotations

import datetime as _dt
import sys
import time
from pathlib import Path

import torch

from codesign.record import load_run
from codesign.report import DISTINCT_SE, summarize, top_two_separation
from codesign.run import run_codesign
from envs.config import compose
from envs.errors import UserError
from parkour import api

REPO_ROOT = Path(__file__).resolve().parents[1]


def _hidden_dims(state_dict: dict) -> list[int]:
    """Hidden layer widths of an rsl-rl MLP from its state dict (mlp.<i>.weight, last one is the output)."""
    ws = sorted((int(k.split(".")[1]), v.shape[0]) for k, v in state_dict.items()
                if k.startswith("mlp.") and k.endswith(".weight"))
    return [w for _, w in ws[:-1]]


def layout_overrides(path, learner_class: str | None = None) -> list[str] | None:
    """The overrides that give the demo a checkpoint's network layout (the demo's smoke config has small networks)
    and, where its learner class is not ``learner_class`` (the demo's), its algorithm; None if the file is not a
    usable checkpoint."""
    try:
        ck = torch.load(path, map_location="cpu", weights_only=False)
        actor, critic = _hidden_dims(ck["actor_state_dict"]), _hidden_dims(ck["critic_state_dict"])
        info = ck.get("infos") or {}
    except Exception as e:  # not usable: say so
        print(f"[demo] ignoring {path}: {type(e).__name__}: {e}")
        return None
    own = [] if info.get("algo") is None or info.get("algo_class") == learner_class else [f"algo={info['algo']}"]
    return [*own, f"algo.actor.hidden_dims={actor}", f"algo.critic.hidden_dims={critic}"]


def shipped_checkpoint(default, learner_class: str | None = None) -> tuple[str, list[str]] | None:
    """The co-design's default checkpoint (conf/codesign.yaml; relative: to the repository) and its layout
    overrides, if that file is there and usable."""
    if not default:
        return None
    path = Path(str(default))
    path = path if path.is_absolute() else REPO_ROOT / path
    if path.is_file() and (extra := layout_overrides(path, learner_class)) is not None:
        return str(path), extra
    return None


def verdict(run_dir: Path) -> str:
    """One sentence on what the demo's ranking shows: whether its best two designs differ beyond the noise of
    evaluations this small (the report's fitness section says more)."""
    z = top_two_separation(summarize(*load_run(run_dir)))
    if z is None:
        return "too few finished trials to compare"
    if z > DISTINCT_SE:
        return f"the best design leads the second by {z:.1f} standard errors"
    return (f"the best two designs are {z:.2f} standard errors apart, within the noise of evaluations this small: "
            f"at CPU scale the demo checks the pipeline, it does not rank designs")


def main(argv: list[str] | None = None) -> int:
    t_start = time.perf_counter()
    overrides = list(sys.argv[1:] if argv is None else argv)
    try:
        base = compose("codesign", ["codesign=demo", "experiment=smoke", *overrides])
        demo = base.codesign.demo
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        root = (REPO_ROOT / str(demo.out_root) / stamp).resolve()
        extra: list[str] = []
        user = [o.split("=", 1)[1] for o in overrides if o.startswith("checkpoint=")]
        if user and user[-1] not in ("", "null"):
            ckpt = user[-1]
            extra = (layout_overrides(ckpt, base.algo.class_name) or []) if Path(ckpt).is_file() else []
            print(f"[demo] 1/3 the generalist: checkpoint={ckpt}")
        elif (shipped := shipped_checkpoint(base.checkpoint, base.algo.class_name)) is not None:
            ckpt, extra = shipped
            print(f"[demo] 1/3 the generalist: the shipped checkpoint {ckpt}")
        else:
            print(f"[demo] 1/3 short smoke pretrain of the generalist -> {root / 'pretrain'}", flush=True)
            t0 = time.perf_counter()
            pcfg = api.load_config("pretrain", list(demo.pretrain_overrides) + [f"seed={base.seed}"])
            ckpt = api.pretrain(pcfg, root / "pretrain")["checkpoint"]
            print(f"[demo] pretrain done in {time.perf_counter() - t0:.0f} s: {ckpt}", flush=True)
        cd_overrides = ["codesign=demo", "experiment=smoke", f"runner.max_iterations={int(demo.finetune_iterations)}",
                        f"env.num_envs={int(demo.num_envs)}", *extra, *overrides, f"checkpoint={ckpt}",
                        f"run_dir={root / 'codesign'}"]
        cfg = compose("codesign", cd_overrides)
        print(f"[demo] 2/3 co-design: {cfg.codesign.n_trials} trials on task={cfg.task.name} "
              f"({cfg.codesign.n_init} Sobol, then qLogNEI), {cfg.runner.max_iterations} fine-tune iterations "
              f"x {cfg.env.num_envs} robots each", flush=True)
        run_dir = run_codesign(cfg, overrides=cd_overrides)  # resumable: python -m codesign.run run_dir=...
    except UserError as e:
        print(f"codesign.demo: error: {e}", file=sys.stderr)
        return 2
    print(f"[demo] 3/3 done in {time.perf_counter() - t_start:.0f} s; {verdict(run_dir)}")
    print(f"[demo] report: {run_dir / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
