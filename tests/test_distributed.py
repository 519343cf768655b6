"""Multi-GPU pretraining logic (parkour/distributed.py) on CPU: torchrun's rank variables, per-rank device and seed,
the Spatial-DR shards, and rank-0-only files through a real 2-process torchrun run (gloo instead of NCCL, see
tests/distributed_worker.py).  No GPU here: the NCCL/CUDA path itself is not exercised."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from envs.errors import UserError
from envs.parkour_env import ParkourEnv, initial_xi
from parkour import api, distributed as D

REPO = Path(__file__).resolve().parents[1]
TORCHRUN = Path(sys.executable).with_name("torchrun")
BOUNDS = (0.6, 1.4)


def _torchrun_env():
    env = {k: v for k, v in os.environ.items() if k not in ("WORLD_SIZE", "RANK", "LOCAL_RANK")}
    env["PYTHONPATH"] = f"{REPO}{os.pathsep}{env.get('PYTHONPATH', '')}"
    env["OMP_NUM_THREADS"] = "1"
    return env


def test_rank_info_from_torchrun_variables():
    assert D.rank_info({}) == D.RankInfo(1, 0, 0) and not D.rank_info({}).distributed
    info = D.rank_info({"WORLD_SIZE": "4", "RANK": "3", "LOCAL_RANK": "1"})  # e.g. 2 nodes x 2 GPUs
    assert (info.world_size, info.rank, info.local_rank, info.distributed, info.is_main) == (4, 3, 1, True, False)
    assert D.is_main_process({"WORLD_SIZE": "2", "RANK": "0", "LOCAL_RANK": "0"})
    assert not D.is_main_process({"WORLD_SIZE": "2", "RANK": "1", "LOCAL_RANK": "1"})
    assert D.is_main_process({"WORLD_SIZE": "1", "RANK": "5"})  # one process: always the writer
    for bad in ({"WORLD_SIZE": "two"}, {"WORLD_SIZE": "2", "RANK": "2"}, {"WORLD_SIZE": "2", "LOCAL_RANK": "-1"},
                {"WORLD_SIZE": "0"}):
        with pytest.raises(UserError):
            D.rank_info(bad)


def test_rank_device_is_cuda_local_rank_or_a_clear_error():
    r1 = D.RankInfo(2, 1, 1)
    assert D.rank_device("cpu", D.RankInfo()) == "cpu"  # not distributed: untouched
    for req in ("cuda", "auto", "cuda:1"):
        assert D.rank_device(req, r1, cuda_available=True, cuda_count=2) == "cuda:1"
    with pytest.raises(UserError, match="pass device=cuda"):
        D.rank_device("cuda:0", r1, cuda_available=True, cuda_count=2)  # every rank on GPU 0: wrong
    with pytest.raises(UserError, match="pass device=cuda"):
        D.rank_device("cpu", r1, cuda_available=True, cuda_count=2)
    with pytest.raises(UserError, match="needs CUDA"):
        D.rank_device("cuda", r1, cuda_available=False, cuda_count=0)
    with pytest.raises(UserError, match="only 1 CUDA device"):
        D.rank_device("cuda", r1, cuda_available=True, cuda_count=1)


def test_rank_dependent_seed_and_config():
    seeds = [D.rank_seed(7, D.RankInfo(4, r, r)) for r in range(4)]
    assert seeds == [7, 8, 9, 10] and len(set(seeds)) == 4
    cfg = OmegaConf.create({"seed": 7, "device": "cpu"})
    same, info = D.configure(cfg, D.RankInfo())
    assert same is cfg and not info.distributed  # outside torchrun nothing changes
    with pytest.raises(UserError, match="needs CUDA|pass device=cuda"):  # CPU torch here: one line for the CLI
        D.configure(OmegaConf.create({"seed": 7, "device": "cuda"}), D.RankInfo(2, 1, 1))


def test_morphology_shards_are_disjoint_reproducible_and_make_up_the_single_process_design():
    seed, n, world = 3, 5, 4
    shards = [D.spatial_shard(seed, n, D.RankInfo(world, r, r), BOUNDS) for r in range(world)]
    single = D.spatial_design(seed, world * n, BOUNDS)
    np.testing.assert_array_equal(np.concatenate(shards), single)  # together: the 1-process design of 4n robots
    rows = {tuple(x) for s in shards for x in s}
    assert len(rows) == world * n  # disjoint (no robot twice)
    assert all(s.shape == (n, 4) and (s >= BOUNDS[0]).all() and (s <= BOUNDS[1]).all() for s in shards)
    np.testing.assert_array_equal(D.spatial_shard(seed, n, D.RankInfo(world, 2, 2), BOUNDS), shards[2])
    assert not np.allclose(D.spatial_shard(seed + 1, n, D.RankInfo(world, 0, 0), BOUNDS), shards[0])
    # independent of the split: 2 ranks x 10 robots are the same 20 robots as 4 ranks x 5
    two = [D.spatial_shard(seed, 10, D.RankInfo(2, r, r), BOUNDS) for r in range(2)]
    np.testing.assert_array_equal(np.concatenate(two), single)


def test_single_process_design_is_what_the_env_samples():
    cfg = api.load_config("pretrain", ["experiment=smoke"])
    assert D.shards_spatial_dr(cfg)
    np.testing.assert_array_equal(initial_xi(cfg, 12, np.random.default_rng(4)),
                                  D.spatial_design(4, 12, cfg.morphology.bounds))
    cfg.morphology.xi = [1.0, 1.0, 1.0, 1.0]
    assert not D.shards_spatial_dr(cfg)  # a fixed ξ is not sharded


def test_rank_shard_gives_the_real_env_its_share(tmp_path):
    cfg = api.load_config("pretrain", ["experiment=smoke", "seed=2"])  # rank 1 of 2: seed 3, base seed 2
    cfg.seed = 3
    env = ParkourEnv(cfg, "cpu")
    info = D.RankInfo(2, 1, 1)

    class _Runner:  # what RankShard.attach reads of an OnPolicyRunner: env and the logger's log dir (None: rank 1)
        logger = type("L", (), {"log_dir": None})()

    _Runner.env = env
    shard = D.RankShard(info, base_seed=2)
    shard.attach(_Runner, cfg)
    np.testing.assert_allclose(env.xi.cpu().numpy(), D.spatial_shard(2, env.num_envs, info, cfg.morphology.bounds),
                               atol=1e-6)
    assert not (tmp_path / "distributed.json").exists() and shard.summary()["xi_rows"] == [4, 8]


@pytest.mark.parametrize("algo", [
    ["algo=dreg"],
    ["algo=ppg", "algo.n_policy_iterations=1"],   # PPG's auxiliary phase all-reduces its gradients too
], ids=["dreg", "ppg"])
def test_two_ranks_sync_weights_and_only_rank0_writes(tmp_path, algo):
    """A real torchrun run of 2 processes: rsl-rl's broadcast + all-reduce leave identical weights although the ranks
    saw different experience (seed + rank), and only rank 0's run dir exists."""
    base, out = tmp_path / "runs", tmp_path / "out"
    proc = subprocess.run([str(TORCHRUN), "--standalone", "--nproc_per_node=2", str(REPO / "tests" /
                           "distributed_worker.py"), str(base), str(out), *algo], cwd=REPO, env=_torchrun_env(),
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    r0, r1 = (json.loads((out / f"rank{r}.json").read_text()) for r in range(2))
    assert (r0["seed"], r1["seed"]) == (1, 2) and r0["first_obs"] != r1["first_obs"]
    assert r0["multi_gpu"]["world_size"] == 2 and r1["multi_gpu"]["global_rank"] == 1
    assert r0["actor"] == r1["actor"] and r0["iterations"] == r1["iterations"] == 2
    assert not (base / "rank1").exists()  # rank 1: no run dir, no logs, no checkpoints, no progress.jsonl
    files = {p.name for p in (base / "rank0").iterdir()}
    assert {"config.yaml", "overrides.json", "xi.json", "progress.jsonl", "model_0.pt", "model_1.pt"} <= files
    assert len((base / "rank0" / "progress.jsonl").read_text().splitlines()) == 2


def test_pretrain_under_torchrun_without_cuda_fails_in_one_line_and_writes_nothing(tmp_path):
    run = tmp_path / "run"
    proc = subprocess.run([str(TORCHRUN), "--standalone", "--nproc_per_node=2", "-m", "parkour.pretrain",
                           "experiment=smoke", "device=cuda", f"hydra.run.dir={run}"], cwd=REPO, env=_torchrun_env(),
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0
    err = proc.stdout + proc.stderr
    # Each rank prints the one line, but torchrun SIGTERMs the other rank as soon as the first one exits, so the
    # second line may never come (CI saw 1 of 2). What must hold: the line, and no traceback from our code.
    assert 1 <= err.count("pretrain: error: multi-GPU training (WORLD_SIZE=2) needs CUDA") <= 2, err[-3000:]
    assert f"{REPO / 'parkour'}" not in err and f"{REPO / 'envs'}" not in err, err[-3000:]
    assert not run.exists()
