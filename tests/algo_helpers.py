"""Small rsl-rl runners on the synthetic point-mass env, shared by the algorithm unit tests."""

from __future__ import annotations


import torch
from omegaconf import OmegaConf

from rsl_rl.runners import OnPolicyRunner
from envs.config import compose
from parkour.train_cfg import build_train_cfg
from tests.synthetic_vec_env import PointMassVecEnv



def algo_cfg(name: str, **overrides) -> dict:
    """The real conf/algo/<name>.yaml (with its defaults), shrunk to tiny networks, plus overrides."""
    cfg = compose(None, [f"+algo={name}", "+runner=default"])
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
