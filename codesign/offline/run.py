"""``python -m codesign.offline offline.method=offline_pcodp|eat``: the offline co-design baselines' policy.

Stages, each resumable (rerun the command; a killed run loses at most the stage in flight, the learner at most
``offline.save_every`` steps):

1. ``experts/mK``: the generalist fine-tuned on typical morphology K with PPO (the online-RL policy whose
   interactions the baselines learn from; the paper's 16 morphologies on the heatmap's two diagonals);
2. ``shards/mK.pt``: that expert's stochastic rollouts on robots of morphology K;
3. ``learner.pt`` → ``model.pt``: one ξ-conditioned policy learned from all shards with TD3-BC (Offline-PCODP) or
   a Decision Transformer (EAT); ``progress.jsonl`` and tensorboard hold its losses.

``model.pt`` is an offline checkpoint (codesign.offline.policy): pass it as ``checkpoint=`` to codesign.run with
codesign.method=offline_pcodp|eat, to codesign.heatmap or to the jump ladder.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf, open_dict

from codesign.config import check_values
from codesign.grid import cell_xi, grid_values
from codesign.offline.collect import collect_shard
from codesign.offline.dataset import save_shard
from codesign.offline.learn import learn, learner_config
from codesign.offline.policy import KINDS, check_method_checkpoint
from codesign.paths import given_checkpoint
from envs.config import compose
from envs.errors import UserError, one_line
from envs.morphology import validate_xi_batch
from parkour import api, jobs
from parkour.checkpoints import list_checkpoints, read_checkpoint
from parkour.interrupts import sigterm_as_interrupt
from parkour.job_config import configure_torch, seed_everything, with_xi
from parkour.runner import inference_policy

IDENTITY = ("method", "task", "morphologies", "generalist", "expert_iterations", "collect_steps", "num_envs",
            "stochastic")


def typical_morphologies(grid, limits) -> np.ndarray:
    """The cells on both diagonals of the heatmap's grid, centre excluded (16 of the paper's 9 × 9), as ξ rows."""
    v = grid_values(grid, limits)
    n = len(v)
    cells = sorted({(i, i) for i in range(n)} | {(i, n - 1 - i) for i in range(n)})
    if n % 2:
        cells.remove((n // 2, n // 2))
    return np.array([cell_xi(v[f], v[h]) for h, f in cells])


def _morphologies(oc, bounds) -> np.ndarray:
    if oc.morphologies:
        xis = np.asarray(oc.morphologies, dtype=float)
    else:
        xis = typical_morphologies(oc.grid, bounds)
    try:
        return validate_xi_batch(np.atleast_2d(xis), bounds)
    except ValueError as e:
        raise UserError(f"offline.morphologies: {e}") from None


def _meta(cfg: DictConfig, generalist: str, xis: np.ndarray) -> dict:
    oc = cfg.offline
    return {"method": str(oc.method), "task": str(cfg.task.name), "morphologies": np.round(xis, 6).tolist(),
            "generalist": generalist, "expert_iterations": int(oc.expert_iterations),
            "collect_steps": int(oc.collect_steps), "num_envs": int(cfg.env.num_envs),
            "stochastic": bool(oc.stochastic)}


def claim(out_dir: Path, meta: dict, resume: bool) -> None:
    """out_dir/meta.json names what the directory holds; another method or config there is refused, untouched."""
    path = out_dir / "meta.json"
    if path.exists():
        old = json.loads(path.read_text())
        if not resume:
            raise UserError(f"{out_dir} already holds an offline run (resume=false); pick another out_dir")
        diff = [k for k in IDENTITY if old.get(k) != meta.get(k)]
        if diff:
            raise UserError(f"{out_dir} holds an offline run with other {', '.join(diff)}; pick another out_dir")
        return
    out_dir.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(meta, indent=1))


def _expert(cfg: DictConfig, xi, generalist: str, run_dir: Path, env, log) -> str:
    """The PPO expert of one morphology (the generalist itself when offline.expert_iterations = 0)."""
    its = int(cfg.offline.expert_iterations)
    if its <= 0:
        return generalist
    resume = bool(list_checkpoints(run_dir))
    if run_dir.exists() and not resume:  # killed before its first checkpoint: nothing to keep in our own dir
        shutil.rmtree(run_dir)
    ft = OmegaConf.merge(cfg, {"runner": {"max_iterations": its}, "resume": resume})
    out = api.finetune(ft, xi, generalist, run_dir, env=env)
    if out.get("interrupted"):
        raise KeyboardInterrupt
    log(f"[offline] expert {run_dir.name}: {out['iterations']} iterations, {out['wall_s']:.0f} s")
    return str(out["checkpoint"])


def _collect(cfg: DictConfig, xi, expert: str, env) -> dict:
    env.set_morphology(np.asarray(xi, dtype=float))
    policy = inference_policy(env, cfg, read_checkpoint(expert), expert)
    return collect_shard(env, policy, int(cfg.offline.collect_steps), bool(cfg.offline.stochastic))


def gather(cfg: DictConfig, out_dir: Path, generalist: str, xis: np.ndarray, log=print) -> list[Path]:
    """Stages 1 and 2 for every morphology not yet recorded; one simulator for all of them."""
    shards = [out_dir / "shards" / f"m{k:02d}.pt" for k in range(len(xis))]
    todo = [k for k, p in enumerate(shards) if not p.exists()]
    if not todo:
        return shards
    configure_torch(cfg)
    seed_everything(int(cfg.seed))
    env = jobs.build_env(with_xi(cfg, xis[todo[0]]))
    for k in todo:
        t0 = time.perf_counter()
        xi = [float(v) for v in xis[k]]
        expert = _expert(with_xi(cfg, xi), xi, generalist, out_dir / "experts" / f"m{k:02d}", env, log)
        shard = _collect(cfg, xi, expert, env)
        shards[k].parent.mkdir(parents=True, exist_ok=True)
        save_shard(shard, shards[k])
        n_ep = int(shard["dones"].sum())
        log(f"[offline] morphology {k + 1}/{len(xis)} ξ={np.round(xi, 3).tolist()}: {shard['rewards'].numel():,} "
            f"transitions, {n_ep} episodes, mean step reward {float(shard['rewards'].mean()):.4f} "
            f"({time.perf_counter() - t0:.0f} s)")
    return shards


def main_job(cfg: DictConfig, log=print) -> Path:
    check_values(cfg)  # every numeric key, before anything is read from the config
    oc = cfg.offline
    if str(oc.method) not in KINDS:
        raise UserError(f"offline.method must be one of {list(KINDS)}, got {oc.method!r}")
    learner_config(cfg)
    generalist = check_method_checkpoint(given_checkpoint(cfg, "online_pcodp"), "online_pcodp", "generalist")
    xis = _morphologies(oc, tuple(cfg.morphology.bounds))
    out_dir = Path(str(cfg.out_dir or f"runs/offline/{cfg.task.name}-{oc.method}")).expanduser().resolve()
    claim(out_dir, _meta(cfg, generalist, xis), bool(cfg.resume))
    OmegaConf.save(cfg, out_dir / "config.yaml")
    log(f"[offline] {oc.method}: {len(xis)} morphologies, task={cfg.task.name} -> {out_dir}")
    shards = gather(cfg, out_dir, generalist, xis, log)
    model = learn(cfg, out_dir, shards, log)
    log(f"[offline] policy: {model}\n[offline] next: python -m codesign.heatmap checkpoint={model} "
        f"task={cfg.task.name}  |  python -m codesign.run codesign.method={oc.method} checkpoint={model}")
    return model


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__.strip() + "\n\nHydra overrides of conf/offline.yaml, e.g. offline.method=eat device=cuda:0 "
              "env.num_envs=256 offline.train_steps=100000 out_dir=runs/offline/x")
        return 0
    try:
        with sigterm_as_interrupt():  # SIGTERM stops like Ctrl-C: the learner saves
            cfg, _ = compose("offline", argv, run_dir=True)
            with open_dict(cfg):
                cfg.job = "offline"
            main_job(cfg)
        return 0
    except UserError as e:
        print(f"codesign.offline: error: {one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("codesign.offline: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
