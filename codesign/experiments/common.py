"""Shared pieces of the experiment CLIs: settings from conf/experiments/, configs per checkpoint, one reusable env.

Many evaluations share one ParkourEnv (building one costs seconds; an evaluation of one ξ costs less). Reuse must not
leak state from one evaluation into the next -- the curriculum moves robots to other terrain levels after each
episode, the push timer keeps counting and the env's random generator advances by a policy-dependent amount -- so
:class:`EnvSnapshot` saves that state right after the build and puts it back before every evaluation: each
(policy, ξ) pair then starts from the same robots, tiles, commands and push schedule.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from codesign.offline.policy import is_offline
from envs.config import compose, override_key
from envs.errors import UserError
from envs.morphology import sample_xi as draw
from parkour import api, jobs
from parkour.checkpoints import read_checkpoint
from parkour.fileio import atomic_write_json
from parkour.job_config import check_values, with_xi


def load_settings(name: str) -> dict:
    """conf/experiments/<name>.yaml (envs.config.compose) as a plain dict."""
    settings = OmegaConf.to_container(compose(f"experiments/{name}"), resolve=True)
    try:
        check_values(settings, prefix=f"experiments.{name}")
    except UserError as e:
        raise SystemExit(f"error: conf/experiments/{name}.yaml: {e}") from None
    return settings


def parse_overrides(items: list[str]) -> list[str]:
    bad = [a for a in items if "=" not in a]
    if bad:
        raise SystemExit(f"error: {bad[0]!r} is neither an option nor a Hydra override key=value")
    return list(items)


def checkpoint_algo(path: str) -> str | None:
    """The algorithm a checkpoint was trained with (its embedded job metadata), or None (also for the offline
    baselines' models, which no PPO config describes)."""
    if is_offline(path):
        return None
    return (read_checkpoint(path).get("infos") or {}).get("algo")


def config_for(job: str, overrides: list[str], checkpoint: str | None = None):
    """conf/<job>.yaml + overrides; algo=<the checkpoint's> is added unless an algo override is given, so that a
    D-Reg policy and a Normal-PPO policy can be evaluated side by side (the env does not depend on algo)."""
    ov = list(overrides)
    if checkpoint is not None and not any(override_key(o) == "algo" for o in ov):
        algo = checkpoint_algo(checkpoint)
        if algo:
            ov.append(f"algo={algo}")
    return api.load_config(job, ov)


def build_env(cfg, xi):
    """An evaluation env for cfg (the task's fitness course where evaluate.course, as parkour.api.evaluate builds
    its own) with every robot of morphology xi (later evaluations set their own ξ in place)."""
    return jobs.build_evaluation_env(with_xi(cfg, xi))


class EnvSnapshot:
    """The env state an evaluation may change and that must not carry over to the next one (ParkourEnv.snapshot)."""

    def __init__(self, env):
        self._snap = env.snapshot()

    def restore(self, env) -> None:
        env.restore(self._snap)


def sample_xi(n: int, bounds, seed: int) -> np.ndarray:
    """n morphologies ξ ~ U(bounds)^4 from their own seeded generator (the same for every policy)."""
    return draw(np.random.default_rng(int(seed)), n, bounds)


def group_by_label(labels: list[str], items: list) -> dict[str, list]:
    """Items that share a label (seeds of one arm or policy), labels in the order of their first item."""
    groups: dict[str, list] = {}
    for lab, it in zip(labels, items):
        groups.setdefault(lab, []).append(it)
    return groups


def parse_labelled(items: list[str], what: str = "--checkpoint", repeats: bool = False) -> list[tuple[str, str]]:
    """["label=path", ...] -> [(label, path)]; a bare path is labelled by its parent dir and file name. repeats:
    a label may name several paths (seeds of one policy), each (label, path) pair once."""
    out = []
    for it in items:
        label, sep, path = it.partition("=")
        if not sep:
            label, path = f"{Path(it).parent.name}/{Path(it).name}", it
        if not label or not path:
            raise SystemExit(f"error: {what} expects LABEL=PATH, got {it!r}")
        out.append((label, path))
    labels = [label for label, _ in out]
    if repeats and len(set(out)) != len(out):
        twice = sorted({it for it in items if items.count(it) > 1})
        raise SystemExit(f"error: {what} gives the same LABEL=PATH twice: {twice}")
    if not repeats and len(set(labels)) != len(labels):
        raise SystemExit(f"error: {what} labels must be distinct, got {labels}")
    return out


def parse_pairs(specs: list[str], labels: list[str]) -> list[tuple[int, int]]:
    """--pair RUN:REFERENCE specs (labels or 0-based indices) -> [(run index, reference index)]."""
    out = []
    for s in specs:
        m = re.fullmatch(r"\s*([^:]+)\s*:\s*([^:]+)\s*", s)
        if not m:
            raise SystemExit(f"error: --pair expects RUN:REFERENCE (labels or 0-based indices), got {s!r}")
        idx = []
        for tok in m.groups():
            if tok in labels:
                idx.append(labels.index(tok))
            elif tok.isdigit() and int(tok) < len(labels):
                idx.append(int(tok))
            else:
                raise SystemExit(f"error: --pair {s!r}: {tok!r} is neither a label ({labels}) nor a run index")
        out.append((idx[0], idx[1]))
    return out


def read_done(path: Path, key) -> dict:
    """An experiment's resume log (evals.jsonl: one JSON record per evaluation) as {key(record): record}; empty
    before the first evaluation."""
    if not Path(path).is_file():
        return {}
    return {key(r): r for r in (json.loads(line) for line in Path(path).read_text().splitlines() if line.strip())}


def jsonable(x):
    """NaN/inf -> None, numpy scalars -> Python, recursively (strict JSON)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    return x


def write_json(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, jsonable(obj), indent=1, allow_nan=False)


def fmt(v: float, nd: int = 2) -> str:
    return "n/a" if v is None or not np.isfinite(v) else f"{v:.{nd}f}"


def fmt_p(p: float) -> str:
    """p-values as the paper prints them (4.42 × 10^-5)."""
    if p is None or not np.isfinite(p):
        return "n/a"
    if p == 0:
        return "< 1e-300"
    if p >= 1e-3:
        return f"{p:.3f}"
    e = int(math.floor(math.log10(p)))
    return f"{p / 10 ** e:.2f}×10^{e}"
