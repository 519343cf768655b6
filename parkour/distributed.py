"""Multi-GPU pre-training with torchrun: one process (rank) per GPU, rsl-rl all-reduces the gradients.

``torchrun --standalone --nproc_per_node=N -m parkour.pretrain device=cuda ...`` starts N copies of the pretrain job
with WORLD_SIZE / RANK / LOCAL_RANK set.  rsl-rl's OnPolicyRunner does the rest of the distributed work itself
(_configure_multi_gpu: NCCL process group, device must be ``cuda:LOCAL_RANK``; PPO: parameter broadcast at the start
of learn(), bucketed gradient all-reduce, KL all-reduce + learning-rate broadcast; its Logger builds a writer, and
therefore saves checkpoints, on global rank 0 only).  What is ours, per rank, before the runner exists:

* device: ``cuda:LOCAL_RANK``.  ``device=cuda`` (or ``auto``) means exactly that; any other value is an error here,
  with one line, instead of after the (slow) env build inside rsl-rl.
* seed: ``seed + RANK`` for the env (terrain tiles, physical DR, pushes, resets) and torch/numpy; the network
  initialisation is then overwritten by rank 0's at learn() (rsl-rl broadcast), so ranks differ only in experience.
* Spatial-DR morphologies: one global design of WORLD_SIZE x num_envs ξ ~ U(bounds)^4 is drawn from the *base* seed,
  exactly as a single process with WORLD_SIZE x num_envs robots would draw it (ParkourEnv.initial_xi: one
  ``default_rng(seed).uniform(size=(n, 4))``), and rank r gets the contiguous rows [r*n, (r+1)*n).  So the shards are
  disjoint, reproducible, independent of how many ranks read them, and together they *are* the single-process design
  (rank 0's shard is even what rank 0's env draws by itself).  The env is built as usual and then given its shard in
  place (env.set_morphology: no rebuild), so envs/parkour_env.py needs no distributed code.  Iid uniform rather than
  e.g. a Sobol design: that is the paper's Spatial-DR, and the union stays identical to the 1-GPU run.
  dr=none / temporal and a fixed morphology.xi are not sharded (every rank has the same ξ by construction).
* files: only global rank 0 claims and writes the run dir (config.yaml, overrides.json, xi.json, progress.jsonl,
  distributed.json, model_<it>.pt, exported/); other ranks get no log dir, so rsl-rl gives them no writer either.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
from omegaconf import DictConfig, OmegaConf, open_dict
import torch

from envs.errors import UserError
from envs.morphology import sample_xi


@dataclass(frozen=True)
class RankInfo:
    world_size: int = 1
    rank: int = 0          # global rank (RANK)
    local_rank: int = 0    # rank on this node (LOCAL_RANK) = the GPU index

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def _int_env(env: Mapping[str, str], key: str, default: int) -> int:
    raw = env.get(key)
    if raw is None or raw == "":
        return default
    try:
        return int(raw)
    except ValueError:
        raise UserError(f"{key}={raw!r} is not an integer (set by torchrun)") from None


def rank_info(env: Mapping[str, str] | None = None) -> RankInfo:
    """WORLD_SIZE / RANK / LOCAL_RANK as torchrun sets them (absent: a single process, rank 0 of 1)."""
    env = os.environ if env is None else env
    world = _int_env(env, "WORLD_SIZE", 1)
    if world < 1:
        raise UserError(f"WORLD_SIZE={world} must be >= 1")
    if world == 1:
        return RankInfo()
    rank, local = _int_env(env, "RANK", 0), _int_env(env, "LOCAL_RANK", 0)
    if not 0 <= rank < world:
        raise UserError(f"RANK={rank} is outside [0, WORLD_SIZE={world})")
    if not 0 <= local < world:
        raise UserError(f"LOCAL_RANK={local} is outside [0, WORLD_SIZE={world})")
    return RankInfo(world, rank, local)


def is_main_process(env: Mapping[str, str] | None = None) -> bool:
    """True unless this is a torchrun rank other than 0 (the only process that writes files)."""
    return rank_info(env).is_main


def rank_device(requested: str, info: RankInfo, cuda_available: bool | None = None,
                cuda_count: int | None = None) -> str:
    """The device of this rank: cuda:LOCAL_RANK.  ``requested`` (cfg.device) must be cuda, auto or cuda:LOCAL_RANK."""
    if not info.distributed:
        return requested
    want = f"cuda:{info.local_rank}"
    req = str(requested).strip()
    if req not in ("cuda", "auto", want):
        raise UserError(
            f"multi-GPU training (WORLD_SIZE={info.world_size}) runs rank {info.rank} on {want}, but device={req}: "
            f"pass device=cuda (each rank then takes cuda:LOCAL_RANK)")
    if cuda_available is None or cuda_count is None:
        cuda_available = torch.cuda.is_available() if cuda_available is None else cuda_available
        cuda_count = (torch.cuda.device_count() if cuda_available else 0) if cuda_count is None else cuda_count
    if not cuda_available:
        raise UserError(f"multi-GPU training (WORLD_SIZE={info.world_size}) needs CUDA, and torch sees no "
                        "CUDA device (CPU build of torch, or no GPU visible)")
    if info.local_rank >= cuda_count:
        raise UserError(f"LOCAL_RANK={info.local_rank} but only {cuda_count} CUDA device(s) are visible: "
                        f"--nproc_per_node must not exceed the GPUs of the node")
    return want


def rank_seed(seed: int, info: RankInfo) -> int:
    """Every rank its own experience: seed + RANK (rank 0 keeps the configured seed)."""
    return int(seed) + info.rank


def spatial_design(seed: int, total: int, bounds) -> np.ndarray:
    """The single-process Spatial-DR draw of ``total`` robots: the same call as ParkourEnv.initial_xi."""
    return sample_xi(np.random.default_rng(int(seed)), total, bounds)


def spatial_shard(seed: int, num_envs: int, info: RankInfo, bounds) -> np.ndarray:
    """Rank info.rank's num_envs rows of the global design of world_size x num_envs ξ (seeded by the base seed)."""
    design = spatial_design(seed, info.world_size * int(num_envs), bounds)
    return design[info.rank * int(num_envs):(info.rank + 1) * int(num_envs)]


def shards_spatial_dr(cfg: DictConfig) -> bool:
    """Whether this config samples a ξ per robot (Spatial-DR), i.e. whether there is anything to shard."""
    return cfg.morphology.xi is None and str(cfg.dr.mode) == "spatial"


def configure(cfg: DictConfig, info: RankInfo | None = None) -> tuple[DictConfig, RankInfo]:
    """A copy of the job config for this rank (device cuda:LOCAL_RANK, seed + RANK; the base seed kept as
    ``distributed.base_seed``).  Unchanged (same object) outside torchrun."""
    info = rank_info() if info is None else info
    if not info.distributed:
        return cfg, info
    device = rank_device(str(cfg.device), info)
    out = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    with open_dict(out):
        base = int(out.seed)
        out.device = device
        out.seed = rank_seed(base, info)
        out.distributed = {"world_size": info.world_size, "rank": info.rank, "local_rank": info.local_rank,
                           "base_seed": base}
    return out, info  # type: ignore[return-value]


class RankShard:
    """Train callback (parkour.jobs.train ``callbacks``): gives this rank's env its share of the global Spatial-DR
    design before learning starts, and has rank 0 write distributed.json (who ran with which seed and which rows)."""

    def __init__(self, info: RankInfo, base_seed: int):
        self.info, self.base_seed = info, int(base_seed)
        self.xi: np.ndarray | None = None

    def attach(self, runner, cfg) -> None:
        env = runner.env
        n = int(env.num_envs)
        if shards_spatial_dr(cfg):
            self.xi = spatial_shard(self.base_seed, n, self.info, cfg.morphology.bounds)
            env.set_morphology(self.xi)
        if self.info.is_main and runner.logger.log_dir is not None:
            run_dir = Path(runner.logger.log_dir)
            (run_dir / "distributed.json").write_text(json.dumps({
                "world_size": self.info.world_size,
                "base_seed": self.base_seed,
                "rank_seeds": [rank_seed(self.base_seed, RankInfo(self.info.world_size, r, 0))
                               for r in range(self.info.world_size)],
                "num_envs_per_rank": n,
                "total_envs": n * self.info.world_size,
                "xi_sharding": ("rank r: rows [r*n, (r+1)*n) of default_rng(base_seed).uniform(bounds, "
                                "(world_size*n, 4))" if self.xi is not None else "none (not Spatial-DR)"),
            }, indent=1))

    def summary(self) -> dict:
        return {"world_size": self.info.world_size, "rank": self.info.rank,
                "xi_rows": None if self.xi is None else [self.info.rank * len(self.xi),
                                                         (self.info.rank + 1) * len(self.xi)]}
