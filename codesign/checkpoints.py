"""The checkpoint= value of the co-design tools (codesign.run, codesign.heatmap) as a checked path."""

from __future__ import annotations

from omegaconf import DictConfig

from codesign.offline.policy import check_method_checkpoint
from codesign.paths import checkpoint_path, given_checkpoint

__all__ = ["checkpoint_path", "resolve_checkpoint"]


def resolve_checkpoint(cfg: DictConfig, method: str) -> str | None:
    """The checkpoint ``method`` needs, as an absolute path, checked up front (an unreadable or wrong kind of
    checkpoint would fail every trial): an rsl-rl generalist for ours / online_pcodp, an offline model of the
    matching kind (python -m codesign.offline) for offline_pcodp / eat; None for scratch."""
    if method == "scratch":
        return None
    return check_method_checkpoint(given_checkpoint(cfg, method), method)
