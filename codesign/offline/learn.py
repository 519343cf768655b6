"""Stage 3 of codesign.offline: learn one ξ-conditioned policy from the recorded shards (TD3-BC or DT).

The learner's whole state (networks, optimizers, schedule, sampling generator) is saved every
``offline.save_every`` steps to ``learner.pt`` and on SIGTERM / Ctrl-C, so a killed run resumes where it stopped;
``model.pt`` (what evaluation reads: the policy network and what it needs to run) is written at the end.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from torch.utils.tensorboard import SummaryWriter

from codesign.offline.dataset import OfflineDataset, load_shard, merge_shards
from codesign.offline.dt import DTConfig, DTTrainer, DecisionTransformer
from codesign.offline.policy import KINDS
from codesign.offline.td3bc import TD3BC, TD3BCConfig
from envs.errors import UserError
from parkour.fileio import atomic_torch_save


def learner_config(cfg: DictConfig):
    """The learner's dataclass config from offline.<td3bc|dt>; a typo in a key is a UserError, raised before
    the (long) data collection rather than after it."""
    kind = KINDS[str(cfg.offline.method)]
    values = OmegaConf.to_container(cfg.offline[kind], resolve=True) or {}
    try:
        return (TD3BCConfig if kind == "td3bc" else DTConfig).from_dict(values)
    except (TypeError, ValueError) as e:
        raise UserError(f"offline.{kind}: {e}") from None


def _learner(kind: str, ds, cfg: DictConfig, device):
    """(holder with state_dict / load_state_dict, update(batch) -> losses, sample(generator) -> batch, config)."""
    mean, std = ds.state_stats()
    lc = learner_config(cfg)
    if kind == "td3bc":
        agent = TD3BC(ds.state_dim, ds.action_dim, lc, mean, std, device)
        return agent, agent.update, lambda g: ds.transitions(lc.batch_size, g), lc

    trainer = DTTrainer(DecisionTransformer(ds.state_dim, ds.action_dim, lc, mean, std), lc, device)
    return trainer, trainer.update, lambda g: ds.segments(lc.batch_size, lc.context, g), lc


def _policy_state(kind: str, holder) -> dict:
    if kind == "td3bc":
        return {"actor": holder.policy_module().state_dict()}
    return {"model": holder.model.state_dict()}


def learn(cfg: DictConfig, out_dir: Path, shard_paths: list[Path], log=print) -> Path:
    oc = cfg.offline
    kind = KINDS[str(oc.method)]
    model_path, state_path = out_dir / "model.pt", out_dir / "learner.pt"
    total, every = int(oc.train_steps), max(1, int(oc.save_every))
    if model_path.exists() and torch.load(model_path, map_location="cpu", weights_only=False)["steps"] >= total:
        log(f"[offline] {model_path} already has {total} steps")
        return model_path
    device = torch.device(str(cfg.device))
    ds = OfflineDataset(merge_shards([load_shard(p) for p in shard_paths]), device=device)
    holder, update, sample, lc = _learner(kind, ds, cfg, device)
    gen = torch.Generator(device=device)
    gen.manual_seed(int(cfg.seed))
    step = 0
    if state_path.exists():
        st = torch.load(state_path, map_location=device, weights_only=False)
        holder.load_state_dict(st["learner"])
        gen.set_state(st["rng"].cpu() if device.type == "cpu" else st["rng"])
        step = int(st["step"])
        log(f"[offline] resuming the {kind} learner at step {step} of {total}")
    log(f"[offline] {kind}: {ds.num_transitions:,} transitions from {len(shard_paths)} morphologies, "
        f"state {ds.state_dim}, action {ds.action_dim}, {total} steps on {device}")

    def save():
        atomic_torch_save({"learner": holder.state_dict(), "rng": gen.get_state(), "step": step}, state_path)

    writer = SummaryWriter(str(out_dir / "tensorboard"), purge_step=step)
    sums: dict[str, torch.Tensor] = {}
    counts: dict[str, int] = {}
    t0, s0 = time.perf_counter(), step
    try:
        while step < total:
            losses = update(sample(gen))
            step += 1
            for k, v in losses.items():
                if v is not None:  # TD3-BC's actor loss exists every policy_freq steps only
                    sums[k] = sums.get(k, 0.0) + v
                    counts[k] = counts.get(k, 0) + 1
            if step % every == 0 or step == total:
                row = {"step": step, **{k: float(v) / counts[k] for k, v in sums.items()},
                       "steps_per_s": (step - s0) / (time.perf_counter() - t0)}
                sums, counts = {}, {}
                for k, v in row.items():
                    if k != "step":
                        writer.add_scalar(f"offline/{k}", v, step)
                with open(out_dir / "progress.jsonl", "a") as f:
                    f.write(json.dumps(row) + "\n")
                log("[offline] " + "  ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                                             for k, v in row.items()))
                save()
    except KeyboardInterrupt:
        save()
        log(f"[offline] interrupted at step {step}; {state_path} holds the learner, rerun to resume")
        raise
    finally:
        writer.close()
    returns = ds.episode_returns()
    q = float(oc.target_return_quantile)
    target = float(torch.quantile(returns.float().cpu(), q)) if returns.numel() else 0.0
    meta = json.loads((out_dir / "meta.json").read_text())
    atomic_torch_save({"offline_kind": kind, "learner": asdict(lc), "state_dim": ds.state_dim,
                  "action_dim": ds.action_dim, "target_return": target, "steps": step, "task": meta["task"],
                  "morphologies": meta["morphologies"], "generalist": meta["generalist"],
                  **_policy_state(kind, holder)}, model_path)
    return model_path
