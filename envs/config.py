"""The one way a config of this project is composed: conf/<name>.yaml with its defaults list and command-line
overrides, by Hydra's compose API (not ``@hydra.main``, so a bad override is an exception the caller turns into one
line). Every job, CLI, benchmark and test composes through ``compose``."""

from __future__ import annotations

import difflib
import re
from pathlib import Path

from hydra import compose as hydra_compose
from hydra import initialize_config_dir
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf, open_dict
from omegaconf.errors import OmegaConfBaseException

from envs.errors import UserError

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


_UNKNOWN_KEY = re.compile(r"Could not override '([^']+)'")
_UNKNOWN_OPTION = re.compile(
    r"Could not find '([^'/]+)/([^']+)'\s+Available options in '[^']+':\s+(.*?)\s+Config search")


def override_key(override: str) -> str:
    """The dotted key of a command-line override: `+a.b=1`, `~a.b` and `a.b=1` all give `a.b`."""
    return override.split("=", 1)[0].lstrip("+~")


def _keys(node, prefix: str = ""):
    """Every dotted key of a config, inner nodes included."""
    for k, v in node.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        yield key
        if isinstance(v, dict):
            yield from _keys(v, key)


def _explained(message: str, name: str | None, overrides: list[str]) -> str:
    """Hydra's message for a misspelt key or group option, shortened, with the closest existing key (of the config
    composed without it) or option (of Hydra's list) where one is close."""
    m = _UNKNOWN_OPTION.search(message)
    if m is not None:
        close = difflib.get_close_matches(m.group(2), m.group(3).split(), n=1)
        hint = f" Did you mean {m.group(1)}={close[0]}?" if close else ""
        return message[:message.index(" Config search path")] + "." + hint
    m = _UNKNOWN_KEY.search(message)
    if m is None:
        return message
    bad = m.group(1)
    close = _closest_key(bad, name, overrides)
    hint = f" Did you mean {close}?" if close else ""
    return f"unknown config key {bad!r} (Hydra: {message}).{hint}"


def _closest_key(bad: str, name: str | None, overrides: list[str]) -> str | None:
    rest = [o for o in overrides if override_key(o) != bad]
    for attempt in (rest, []):  # the other overrides may pick groups whose keys the misspelt one meant
        try:
            cfg = hydra_compose(config_name=name, overrides=attempt)
            break
        except (HydraException, OmegaConfBaseException):
            continue
    else:
        return None
    keys = list(_keys(OmegaConf.to_container(cfg, resolve=False)))
    close = difflib.get_close_matches(bad, keys, n=1, cutoff=0.75)
    return close[0] if close else None


def compose(name: str | None, overrides=(), *, run_dir: bool = False) -> DictConfig | tuple[DictConfig, Path]:
    """conf/<name>.yaml composed with ``overrides``; ``name`` in a group ("env/default", "experiments/ablate") gives
    that file's node (cfg.env, cfg.experiments), None only the overridden groups ("+algo=dreg"). Returned writable
    but struct (a misspelt key is an error, with the closest existing key). ``run_dir=True``: (cfg, hydra.run.dir),
    the hydra node dropped."""
    overrides = list(overrides)
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3", job_name=name or "compose"):
        try:
            cfg = hydra_compose(config_name=name, overrides=overrides, return_hydra_config=run_dir)
            where = Path(str(cfg.hydra.run.dir)) if run_dir else None
        except (HydraException, OmegaConfBaseException) as e:
            raise UserError(_explained(" ".join(str(e).split()), name, overrides)) from None
    OmegaConf.set_readonly(cfg, False)
    if run_dir:
        with open_dict(cfg):
            del cfg["hydra"]
        return cfg, where
    for part in (name or "").split("/")[:-1]:
        cfg = cfg[part]
    return cfg


def device_error(device: str, here: bool = True) -> str | None:
    """Why ``device`` cannot run here (a one-line message), or None: cpu, or a CUDA device this machine has.
    ``here=False`` (a job that runs on another machine): only its spelling is checked."""
    import torch  # about 1 s to import: composing a config does not need it

    if device == "cpu":
        return None
    m = re.fullmatch(r"cuda(?::(\d+))?", device)
    if m is None:
        return f"device must be cpu, cuda or cuda:N, got {device!r}"
    if not here:
        return None
    if not torch.cuda.is_available():
        return (f"device={device} but torch sees no CUDA device here (CPU build of torch, or no GPU visible): "
                "pass device=cpu")
    index, count = int(m.group(1) or 0), torch.cuda.device_count()
    if index >= count:
        return f"device={device} but only {count} CUDA device(s) are visible (cuda:0 ... cuda:{count - 1})"
    return None
