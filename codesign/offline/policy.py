"""Offline-baseline checkpoints as policies of the parkour env, and one evaluation entry for every kind of policy.

An offline checkpoint (written by ``python -m codesign.offline``) is a dict with ``offline_kind`` = "td3bc"
(Offline-PCODP) or "dt" (EAT), the learner's config and the policy network. Its input is the robot's observation
with ξ appended: unlike the PPO generalist (ξ only in the critic), the offline baselines condition the policy on the
design, as in the papers they come from. :func:`evaluate` runs parkour.api.evaluate with either kind of checkpoint,
so the co-design fitness, the heatmap and the jump ladder take an offline model wherever they take a generalist.
"""

from __future__ import annotations

import functools
from pathlib import Path

import torch

from codesign.offline.dt import DTConfig, DTPolicy, DecisionTransformer
from codesign.offline.td3bc import Actor, TD3BCConfig
from envs.errors import UserError
from parkour import api
from parkour.checkpoints import read_checkpoint

KINDS = {"offline_pcodp": "td3bc", "eat": "dt"}  # codesign.method -> offline_kind
METHOD_OF = {kind: method for method, kind in KINDS.items()}


def read_offline(path) -> dict | None:
    """The offline checkpoint at ``path``, or None if it is another kind of file (an rsl-rl checkpoint). Read once
    per file version: the co-design loop, the heatmap and the ladder ask before every evaluation. The dict is shared,
    do not modify it."""
    p = Path(str(path))
    if not p.is_file():
        raise UserError(f"checkpoint not found: {p}")
    st = p.stat()
    return _read(str(p.resolve()), st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=8)
def _read(path: str, mtime_ns: int, size: int) -> dict | None:
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:
        raise UserError(f"checkpoint {path} is not readable ({type(e).__name__})") from None
    if not isinstance(ckpt, dict) or "offline_kind" not in ckpt:
        return None  # an rsl-rl checkpoint: only the answer is kept, not its (larger) contents
    if ckpt["offline_kind"] not in METHOD_OF:
        raise UserError(f"checkpoint {path}: unknown offline_kind {ckpt['offline_kind']!r}")
    return ckpt


def is_offline(path) -> bool:
    try:
        return read_offline(path) is not None
    except UserError:
        return False


def check_method_checkpoint(path: Path, method: str, kind: str) -> str:
    """``path`` (an existing file) checked as the checkpoint codesign.method=``method`` takes, of ``kind``: an rsl-rl
    generalist ("generalist": readable, finite) or an offline model of that offline_kind; its absolute path."""
    offline = read_offline(path)
    if kind != "generalist":
        if offline is None or offline["offline_kind"] != kind:
            raise UserError(f"codesign.method={method} needs a {kind} model from `python -m "
                            f"codesign.offline offline.method={METHOD_OF[kind]}`; {path} is not one")
    elif offline is not None:
        raise UserError(f"{path} is an offline {offline['offline_kind']} model; codesign.method={method} "
                        f"needs an rsl-rl generalist (for this model use codesign.method="
                        f"{METHOD_OF[offline['offline_kind']]})")
    else:
        read_checkpoint(path)
    return str(Path(path).resolve())


def policy_network(ckpt: dict, device: str = "cpu") -> torch.nn.Module:
    """The checkpoint's network (raw state -> action for TD3-BC; the transformer for DT), in eval mode."""
    S, A = int(ckpt["state_dim"]), int(ckpt["action_dim"])
    if ckpt["offline_kind"] == "td3bc":
        lc = TD3BCConfig.from_dict(ckpt["learner"])
        net = Actor(S, A, lc.hidden, lc.max_action, torch.zeros(S), torch.ones(S))
        net.load_state_dict(ckpt["actor"])  # the data's state normalization comes with it
    else:
        net = DecisionTransformer(S, A, DTConfig.from_dict(ckpt["learner"]))
        net.load_state_dict(ckpt["model"])
    return net.to(device).eval()


class EnvPolicy:
    """policy(obs) -> actions for a ParkourEnv: the policy observation with each robot's ξ appended."""

    def __init__(self, ckpt: dict, env):
        self.env = env
        self.kind = ckpt["offline_kind"]
        dev = str(env.device)
        state_dim = int(env.num_obs["policy"]) + int(env.xi.shape[-1])
        if state_dim != int(ckpt["state_dim"]) or int(env.num_actions) != int(ckpt["action_dim"]):
            raise UserError(
                f"offline checkpoint expects state {ckpt['state_dim']} / actions {ckpt['action_dim']}, this env has "
                f"{state_dim} / {env.num_actions} (observation or terrain config differs from the data's)")
        self.net = policy_network(ckpt, dev)
        self.dt = None
        if self.kind == "dt":
            self.dt = DTPolicy(self.net, env.num_envs, float(ckpt["target_return"]), dev)

    def _state(self, obs) -> torch.Tensor:
        return torch.cat([obs["policy"].float(), self.env.xi.float()], dim=-1)

    @torch.inference_mode()
    def __call__(self, obs) -> torch.Tensor:
        s = self._state(obs)
        return self.net(s) if self.dt is None else self.dt.act(s)

    def observe(self, rewards, dones) -> None:
        if self.dt is not None:
            self.dt.observe(rewards, dones)


def evaluate(cfg, xi, checkpoint: str, out_json=None, env=None) -> dict:
    """parkour.api.evaluate for an rsl-rl or an offline checkpoint (same robots, episodes and statistics)."""
    ckpt = read_offline(checkpoint) if checkpoint else None
    if ckpt is None:
        return api.evaluate(cfg, xi, checkpoint, out_json=out_json, env=env)
    return api.evaluate(cfg, xi, checkpoint, out_json=out_json, env=env, make_policy=lambda e: EnvPolicy(ckpt, e))
