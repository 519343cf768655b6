"""Where the repo is, and a checkpoint= value as a path (the co-design tools accept the shipped default,
checkpoints/..., from any working directory)."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from envs.errors import UserError


REPO_ROOT = Path(__file__).resolve().parents[1]


def checkpoint_path(ckpt) -> Path:
    """A checkpoint= value as a path; a relative one that is not there but is in the repo (the shipped default,
    checkpoints/...) is taken from the repo, so it works from any working directory."""
    path = Path(str(ckpt)).expanduser()
    if not path.is_absolute() and not path.is_file() and (REPO_ROOT / path).is_file():
        path = REPO_ROOT / path
    return path


def given_checkpoint(cfg: DictConfig, method: str) -> Path:
    """cfg.checkpoint as an existing path (codesign.method=``method`` needs one)."""
    ckpt = cfg.get("checkpoint")
    if not ckpt:
        raise UserError(f"codesign.method={method} needs checkpoint=PATH to the pretrained generalist")
    path = checkpoint_path(ckpt)
    if not path.is_file():
        raise UserError(f"checkpoint {path} does not exist")
    return path
