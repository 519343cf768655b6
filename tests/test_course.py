"""The fitness course (parkour/course.py): evaluations run every level of the task's ladder, past the training
range, on the same tiles for every candidate; training envs keep the curriculum."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from codesign.fitness import EnvCache, fitness_meta, role_config
from envs.config import compose
from parkour import api
from parkour.course import course_config, describe, reward_source

SMOKE = ["experiment=smoke", "env.num_envs=8"]


def test_course_config_spreads_the_robots_and_widens_the_ladder_only_for_evaluations():
    cfg = api.load_config("evaluate", [*SMOKE, "task=long_jump"])
    assert bool(cfg.env.curriculum.enabled) and list(cfg.task.terrain.params.gap.width) == [0.1, 1.2]
    on = course_config(cfg)
    assert not bool(on.env.curriculum.enabled)
    assert list(on.task.terrain.params.gap.width) == [0.1, 1.4]
    assert float(on.task.terrain.params.gap.landing) == 0.5          # the rest of the task's params stay
    off = OmegaConf.merge(cfg, {"evaluate": {"course": False}})
    assert course_config(off) is off                                   # the training tiles
    high = course_config(api.load_config("evaluate", [*SMOKE, "task=high_jump"]))
    assert list(high.task.terrain.params.platform.height) == [0.1, 0.9]
    d = describe(cfg)
    assert d["course"] and d["placement"] == "every level, fixed order" and d["obstacles"]["gap"]["width"] == [0.1, 1.4]


def _tiles(env):
    return (env.terrain_levels.cpu().numpy().copy(), env.terrain_cols.cpu().numpy().copy(),
            env.tile_value.cpu().numpy().copy())


def test_every_candidate_is_evaluated_on_the_same_course_tiles_past_the_training_range():
    """The co-design's evaluation env (EnvCache, as api.evaluate builds its own): robots over both levels of the
    smoke terrain, gaps wider than the fine-tune's curriculum ever shows, identical for two candidates' ξ; the
    fine-tune env of the same config keeps the curriculum's initial levels and the training range."""
    cfg = compose("codesign", [*SMOKE, "task=long_jump", "codesign.evaluate.env.num_envs=8"])
    ev_a = EnvCache().get("evaluate", role_config(cfg, "evaluate"), [1.0] * 4)
    ev_b = EnvCache().get("evaluate", role_config(cfg, "evaluate"), [0.7, 0.8, 1.3, 1.2])
    for a, b in zip(_tiles(ev_a), _tiles(ev_b)):
        np.testing.assert_array_equal(a, b)
    levels, _, values = _tiles(ev_a)
    rows = int(cfg.env.terrain.num_rows)
    np.testing.assert_array_equal(levels, np.arange(8) % rows)        # every level, in a fixed order
    assert values.max() == pytest.approx(1.4, abs=1e-6)               # the course's widest gap
    ft = EnvCache().get("finetune", role_config(cfg, "finetune"), [1.0] * 4)
    assert _tiles(ft)[2].max() <= 1.2 + 1e-6                          # the curriculum's terrain is untouched
    assert bool(ft.curriculum) and not bool(ev_a.curriculum)


def test_fitness_meta_says_whether_the_reward_is_the_policys_own(tmp_path):
    cfg = api.load_config("evaluate", SMOKE)
    ck = tmp_path / "model_1.pt"
    torch.save({}, ck)
    assert reward_source(cfg, str(ck)) == {"as_trained": None, "differs": []}   # nothing to compare with
    OmegaConf.save(cfg, tmp_path / "config.yaml")
    assert reward_source(cfg, str(ck))["as_trained"] is True
    paper = api.load_config("evaluate", [*SMOKE, "env/rewards=paper"])
    OmegaConf.save(paper, tmp_path / "config.yaml")
    rs = reward_source(cfg, str(ck))
    assert rs["as_trained"] is False and "goal_tracking_normalized" in rs["differs"]
    meta = fitness_meta(compose("codesign", [*SMOKE, "codesign.evaluate.env.num_envs=16"]), str(ck))
    assert meta["robots"] == 16 and meta["reward"]["as_trained"] is False
