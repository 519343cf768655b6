"""Small rsl-rl runners on the synthetic point-mass env, shared by the algorithm unit tests."""

from __future__ import annotations

from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from rsl_rl.runners import OnPolicyRunner
from parkour.train_cfg import build_train_cfg
from tests.synthetic_vec_env import PointMassVecEnv

CONF = Path(__file__).resolve().parents[1] / "conf"


def algo_cfg(name: str, **overrides) -> dict:
    """The real conf/algo/<name>.yaml (with its defaults), shrunk to tiny networks, plus overrides."""
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name=None, overrides=[f"+algo={name}", "+runner=default"])
    algo = OmegaConf.to_container(cfg.algo, resolve=True)
    algo["actor"]["hidden_dims"] = [16, 16]
    algo["critic"]["hidden_dims"] = [16, 16]
    for k, v in overrides.items():
        algo[k] = v
    runner = OmegaConf.to_container(cfg.runner, resolve=True)
    runner["num_steps_per_env"] = 6
    runner["obs_groups"] = {"actor": ["policy"], "critic": ["critic"]}   # the point mass has no privileged group
    return {"algo": algo, "runner": runner}


def make_runner(algo: dict, runner: dict, seed: int = 0, num_envs: int = 8, device: str = "cpu") -> OnPolicyRunner:
    torch.manual_seed(seed)
    env = PointMassVecEnv(num_envs=num_envs, device=device)
    return OnPolicyRunner(env, build_train_cfg(algo, runner), log_dir=None, device=device)


def params(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in module.state_dict().items()}
