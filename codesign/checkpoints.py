"""The checkpoint= value of the co-design tools (codesign.run, codesign.heatmap, codesign.offline) as a checked path."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from codesign.fitness import REPO_ROOT
from codesign.space import CodesignError


def checkpoint_path(ckpt) -> Path:
    """A checkpoint= value as a path; a relative one that is not there but is in the repo (the shipped default,
    checkpoints/...) is taken from the repo, so it works from any working directory."""
    path = Path(str(ckpt)).expanduser()
    if not path.is_absolute() and not path.is_file() and (REPO_ROOT / path).is_file():
        path = REPO_ROOT / path
    return path


def resolve_checkpoint(cfg: DictConfig, method: str) -> str | None:
    """The checkpoint ``method`` needs, as an absolute path, checked up front (an unreadable or wrong kind of
    checkpoint would fail every trial): an rsl-rl generalist for ours / online_pcodp, an offline model of the
    matching kind (python -m codesign.offline) for offline_pcodp / eat."""
    ckpt = cfg.get("checkpoint")
    if method == "scratch":
        return None
    if not ckpt:
        raise CodesignError(f"codesign.method={method} needs checkpoint=PATH to the pretrained generalist")
    path = checkpoint_path(ckpt)
    if not path.is_file():
        raise CodesignError(f"checkpoint {path} does not exist")
    try:
        from codesign.offline.policy import KINDS, METHOD_OF, OfflineCheckpointError, read_offline
        from parkour.jobs import JobError, read_checkpoint
    except ImportError:  # the loop's tests run without the simulator
        return str(path.resolve())
    try:
        offline = read_offline(path)
        if method in KINDS:
            if offline is None or offline["offline_kind"] != KINDS[method]:
                raise CodesignError(f"codesign.method={method} needs a {KINDS[method]} model from `python -m "
                                    f"codesign.offline offline.method={method}`; {path} is not one")
        elif offline is not None:
            raise CodesignError(f"{path} is an offline {offline['offline_kind']} model; codesign.method={method} "
                                f"needs an rsl-rl generalist (for this model use codesign.method="
                                f"{METHOD_OF[offline['offline_kind']]})")
        else:
            read_checkpoint(path)
    except (JobError, OfflineCheckpointError) as e:
        raise CodesignError(str(e)) from None
    return str(path.resolve())
