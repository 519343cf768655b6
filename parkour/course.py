"""The fitness course: the tiles on which a policy's fitness (paper eq. 4) is measured.

A training run climbs its task's terrain curriculum; an evaluation that placed its robots the same way (initial
levels 0..env.curriculum.max_init_level) would score every competent design on the easy rungs alone, where all of
them succeed. The course instead spreads the robots over every level of the task's ladder in a fixed order (the
curriculum off: robot i on level i % rows, column (i // rows) % cols, envs.parkour_env.assign_tiles), with the
obstacle ranges of ``task.course`` merged over ``task.terrain.params`` (conf/task/: a long jump to 1.4 m gaps where
the fine-tune's curriculum stops at 1.2 m). Every candidate of a co-design thus runs the same tiles with the same
seed (common random numbers), and no design clears the whole course.

``evaluate.course`` (conf/job_defaults.yaml) switches it on for every evaluation env (:func:`course_config`);
training envs never see it.
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf, open_dict


def enabled(cfg: DictConfig) -> bool:
    return bool(cfg.evaluate.course)


def course_config(cfg: DictConfig) -> DictConfig:
    """cfg for an evaluation env: on the task's course if evaluate.course, else cfg itself (the training tiles)."""
    if not enabled(cfg):
        return cfg
    out = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    with open_dict(out):
        out.env.curriculum.enabled = False
        out.task.terrain.params = OmegaConf.merge(out.task.terrain.params, out.task.course)
    return out  # type: ignore[return-value]


def describe(cfg: DictConfig) -> dict:
    """What an evaluation with cfg measures: placement, levels, obstacle ranges per tile type, robots, episode."""
    c = course_config(cfg)
    ter, kinds = c.env.terrain, dict(c.task.terrain.proportions)
    params = OmegaConf.to_container(c.task.terrain.params, resolve=True)
    return {
        "course": enabled(cfg),
        "task": str(c.task.name),
        "placement": "every level, fixed order" if not bool(c.env.curriculum.enabled)
        else f"curriculum levels 0-{int(c.env.curriculum.max_init_level)}",
        "levels": int(ter.num_rows),
        "obstacles": {k: params.get(k, {}) for k in kinds if kinds[k] > 0 and k != "flat"},
        "robots": int(c.env.num_envs),
        "episode_s": float(c.env.episode_length_s),
        "seed": int(c.seed),
    }


def summary_line(d: dict) -> str:
    """describe() as one line, e.g. for a report: 'long_jump course: 256 robots over all 10 levels, gap width ...'."""
    rng = "; ".join(f"{kind} " + ", ".join(f"{k} {v[0]:g}-{v[1]:g} m" for k, v in p.items()
                                           if isinstance(v, list) and len(v) == 2)
                    for kind, p in d["obstacles"].items())
    where = "the fitness course" if d["course"] else "the training tiles"
    return (f"{d['task']}, {where}: {d['robots']} robots placed {d['placement']} ({d['levels']} levels), {rng}; "
            f"one {d['episode_s']:g} s episode each, seed {d['seed']}")


def reward_source(cfg: DictConfig, checkpoint: str | None) -> dict:
    """Whether the evaluation's reward (cfg.env.rewards) is the one ``checkpoint`` was trained with, from the run's
    config.yaml beside it (a run dir, or a shipped checkpoint's folder): {"as_trained": True|False|None, "differs":
    [reward keys whose values differ]}; None where no such config is there to compare with."""
    saved = Path(str(checkpoint)).parent / "config.yaml" if checkpoint else None
    trained = OmegaConf.select(OmegaConf.load(saved), "env.rewards") if saved and saved.is_file() else None
    if trained is None:
        return {"as_trained": None, "differs": []}
    ours = OmegaConf.to_container(cfg.env.rewards, resolve=True)
    theirs = OmegaConf.to_container(trained, resolve=True)
    differs = sorted(k for k in set(ours) | set(theirs) if ours.get(k) != theirs.get(k))
    return {"as_trained": not differs, "differs": differs}
