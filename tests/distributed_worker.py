"""torchrun worker for tests/test_distributed.py: parkour.jobs.train's multi-rank path on CPU.

rsl-rl's multi-GPU setup is NCCL on cuda:LOCAL_RANK only; here its _configure_multi_gpu is replaced by the same
assignments with the gloo backend, so everything after it is the real thing on 2 CPU processes: rsl-rl's parameter
broadcast and gradient all-reduce, its rank-0-only logger, and our rank-0-only run-dir files.  Each rank trains the
point-mass env (tests/synthetic_vec_env.py, no simulator) with seed + RANK, in run dir <base>/rank<RANK> so that a
file written by a rank other than 0 would show up.  Writes <out>/rank<RANK>.json (the test's evidence).

usage: torchrun --standalone --nproc_per_node=2 tests/distributed_worker.py BASE_RUN_DIR OUT_DIR [overrides]
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import torch
from omegaconf import open_dict
from rsl_rl.runners import OnPolicyRunner


def _configure_multi_gpu_gloo(self) -> None:
    self.gpu_world_size = int(os.environ["WORLD_SIZE"])
    self.is_distributed = self.gpu_world_size > 1
    self.gpu_local_rank = int(os.environ["LOCAL_RANK"])
    self.gpu_global_rank = int(os.environ["RANK"])
    self.cfg["multi_gpu"] = {"global_rank": self.gpu_global_rank, "local_rank": self.gpu_local_rank,
                             "world_size": self.gpu_world_size}
    torch.distributed.init_process_group(backend="gloo", rank=self.gpu_global_rank, world_size=self.gpu_world_size)


OnPolicyRunner._configure_multi_gpu = _configure_multi_gpu_gloo


class _Grab:
    def attach(self, runner, cfg):
        self.runner = runner
        self.first_obs = float(runner.env.get_observations()["policy"].sum())


def main() -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from parkour import api, distributed, jobs  # after sys.path.insert above: this checkout's packages
    from tests.synthetic_vec_env import PointMassVecEnv  # after sys.path.insert above: tests/ from the repository root

    base, out = Path(sys.argv[1]), Path(sys.argv[2])
    info = distributed.rank_info()
    cfg = api._job_cfg(api.load_config("pretrain", ["experiment=smoke", "runner.export.jit=false",
                                                   "runner.export.onnx=false", "runner.obs_groups.actor=[policy]",
                                                   *sys.argv[3:]]),   # the point mass has no privileged group
                       "pretrain")
    with open_dict(cfg):  # distributed.configure demands cuda:LOCAL_RANK; on CPU: only the per-rank seed
        cfg.seed = distributed.rank_seed(cfg.seed, info)
    grab = _Grab()
    res = jobs.train(cfg, base / f"rank{info.rank}", None, overrides=[], callbacks=[grab],
                     env=PointMassVecEnv(num_envs=8))
    actor = grab.runner.alg.actor.state_dict()
    out.mkdir(parents=True, exist_ok=True)
    (out / f"rank{info.rank}.json").write_text(json.dumps({
        "rank": info.rank, "world_size": info.world_size, "seed": int(cfg.seed), "first_obs": grab.first_obs,
        "actor": {k: v.double().sum().item() for k, v in actor.items()},
        "iterations": res["iterations"], "multi_gpu": grab.runner.cfg["multi_gpu"]}))
    torch.distributed.destroy_process_group()
    return 0


if __name__ == "__main__":
    sys.exit(main())
