"""rsl-rl checkpoints (model_<it>.pt) of a job: finding them in a run dir, reading one (with its checks), and
matching one to this job's config and runner.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING

import torch
from omegaconf import DictConfig, OmegaConf

from envs.errors import UserError, one_line


if TYPE_CHECKING:
    from parkour.runner import ParkourRunner

CHECKPOINT_RE = re.compile(r"^model_(\d+)\.pt$")


def list_checkpoints(run_dir: Path) -> list[Path]:
    """model_<it>.pt in run_dir, by iteration."""
    if not Path(run_dir).is_dir():
        return []
    found = [(int(m.group(1)), p) for p in Path(run_dir).iterdir() if (m := CHECKPOINT_RE.match(p.name))]
    return [p for _, p in sorted(found)]


def read_checkpoint(path) -> dict:
    p = Path(str(path))
    if not p.is_file():
        raise UserError(f"checkpoint not found: {p}")
    try:
        ckpt = torch.load(p, map_location="cpu", weights_only=False)
    except Exception as e:  # truncated file, not a torch file, ...
        raise UserError(f"checkpoint {p} is not readable ({type(e).__name__}: {one_line(e)[:160]})") from None
    if not isinstance(ckpt, dict) or "actor_state_dict" not in ckpt:
        raise UserError(f"checkpoint {p} is not an rsl-rl checkpoint (no actor_state_dict)")
    # A diverged run saves NaN / inf weights without complaint; a job would train on or evaluate them to a NaN
    # return that looks like a result.
    for name, state in ckpt.items():
        if not name.endswith("_state_dict") or name == "optimizer_state_dict" or not isinstance(state, dict):
            continue
        for key, value in state.items():
            if torch.is_tensor(value) and value.is_floating_point() and not bool(torch.isfinite(value).all()):
                raise UserError(f"checkpoint {p}: {name.removesuffix('_state_dict')} tensor {key} holds non-finite "
                                "values (NaN or inf): the run that saved it diverged")
    return ckpt


def _learner_mismatch(info: dict, path, name: str, class_name: str | None) -> None:
    """Refuse a checkpoint of another learner: its algo name differs and so does its learner class (normal and dreg
    are one class, GammaRegPPO, that differs only in gamma_reg, so their checkpoints load into each other)."""
    algo = info.get("algo")
    if algo in (None, name):
        return
    theirs = info.get("algo_class")
    if theirs is not None and class_name is not None and theirs == class_name:
        return
    raise UserError(f"checkpoint {path} was trained with algo={algo}, this job uses algo={name} (pass algo={algo})")


def precheck_algo(ckpt: dict, path, cfg: DictConfig) -> None:
    """The cheap part of check_compatible, before the (slow) env is built: the same learner."""
    _learner_mismatch(ckpt.get("infos") or {}, path, str(cfg.algo.name), cfg.algo.get("class_name"))


def hidden_dims(state: dict) -> list[int] | None:
    """The hidden layer widths of an rsl-rl MLPModel state dict (its Linear layers mlp.<i>.weight, in order);
    None where the state is not one."""
    layers = sorted((int(m.group(1)), tuple(v.shape)) for k, v in state.items()
                    if (m := re.fullmatch(r"mlp\.(\d+)\.weight", k)) and torch.is_tensor(v) and v.dim() == 2)
    return [shape[0] for _, shape in layers[:-1]] if layers else None


def adopt_checkpoint_layout(cfg: DictConfig, ckpt: dict) -> DictConfig:
    """cfg with the network layout of ``ckpt`` where it differs: the observation groups each network was trained on
    (its infos) and the hidden layer widths of actor and critic (its tensors). A policy trained on another actor
    input (e.g. [policy] alone) or with other widths (the shipped generalist under experiment=smoke's small
    networks) then loads as it was trained."""
    groups = (ckpt.get("infos") or {}).get("obs_groups")
    widths = {net: hidden_dims(ckpt.get(f"{net}_state_dict") or {}) for net in ("actor", "critic")}
    widths = {net: w for net, w in widths.items() if w and list(cfg.algo[net].hidden_dims) != w}
    if (not groups or OmegaConf.to_container(cfg.runner.obs_groups) == groups) and not widths:
        return cfg
    out = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    if groups:
        out.runner.obs_groups = groups
    for net, w in widths.items():
        out.algo[net].hidden_dims = w
    return out  # type: ignore[return-value]


def check_compatible(ckpt: dict, path, runner: "ParkourRunner", need_critic: bool = True) -> None:
    """Raise UserError unless the checkpoint's networks fit this job's runner (same algo, obs sizes, layout)."""
    info = ckpt.get("infos") or {}
    meta = runner.meta
    _learner_mismatch(info, path, meta["algo"], meta.get("algo_class"))
    for group, dim in (info.get("obs_dims") or {}).items():
        if group in meta["obs_dims"] and meta["obs_dims"][group] != dim:
            raise UserError(
                f"checkpoint {path} expects observation group '{group}' of size {dim}, the env gives "
                f"{meta['obs_dims'][group]} (other env/task/observation config)"
            )
    nets = [("actor", runner.alg._raw_actor)] + ([("critic", runner.alg._raw_critic)] if need_critic else [])
    for name, model in nets:
        theirs = ckpt.get(f"{name}_state_dict")
        if theirs is None:
            raise UserError(f"checkpoint {path} has no {name}_state_dict")
        ours = model.state_dict()
        missing, unexpected = sorted(set(ours) - set(theirs)), sorted(set(theirs) - set(ours))
        if missing or unexpected:
            raise UserError(
                f"checkpoint {path}: the {name} network differs from this job's (missing {missing[:2]}, unexpected "
                f"{unexpected[:2]}): other algo or network config?"
            )
        for key, value in ours.items():
            if tuple(theirs[key].shape) != tuple(value.shape):
                raise UserError(
                    f"checkpoint {path}: {name} tensor {key} has shape {tuple(theirs[key].shape)}, this job needs "
                    f"{tuple(value.shape)} (other observation size or network config)"
                )
