"""parkour.diagnose: robots placed per tile type as asked, and the report of a real (shipped) checkpoint."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from envs import terrain as T
from envs.errors import UserError
from parkour import diagnose as D

ROOT = Path(__file__).resolve().parents[1]
GENERALIST = ROOT / "checkpoints" / "generalist" / "model.pt"
# 4 levels x 5 columns: gap, platform, hurdle, step, flat
TILES = np.tile(np.array([T.TYPE_ID[t] for t in ("gap", "platform", "hurdle", "step", "flat")]), (4, 1))


def test_spread_puts_as_many_robots_on_each_type_over_every_level():
    lv, col = D.place(TILES, 40, "spread", 0, None, None, 0)
    kind = TILES[lv, col]
    assert np.bincount(kind, minlength=5).tolist() == [8] * 5
    for t in range(5):
        assert sorted(set(lv[kind == t].tolist())) == [0, 1, 2, 3]


def test_level_and_types_select_the_tiles():
    lv, col = D.place(TILES, 12, "level", 2, ["platform", "step"], None, 0)
    assert (lv == 2).all() and set(TILES[lv, col].tolist()) == {T.TYPE_ID["platform"], T.TYPE_ID["step"]}
    with pytest.raises(UserError, match="stairs"):
        D.place(TILES, 4, "level", 0, ["stairs"], None, 0)
    with pytest.raises(UserError, match="levels 0..3"):
        D.place(TILES, 4, "level", 4, None, None, 0)


def test_training_samples_the_saved_robots_tiles():
    saved = {"terrain_levels": np.array([3, 3, 1, 0]), "terrain_cols": np.array([0, 0, 1, 4])}
    lv, col = D.place(TILES, 50, "training", 0, ["gap", "platform"], saved, 0)
    assert set(zip(lv.tolist(), col.tolist())) == {(3, 0), (1, 1)}
    with pytest.raises(UserError, match="no curriculum state"):
        D.place(TILES, 4, "training", 0, None, None, 0)



def test_the_training_curriculum_is_read_with_the_terrain_it_was_trained_on():
    """A checkpoint trained on platforms only (its saved tile types) is reported as platform robots, not as the
    types this task's terrain has at the same levels and columns; its tiles cannot be replayed on another terrain."""
    trained = np.full_like(TILES, T.TYPE_ID["platform"])
    saved = {"terrain_levels": np.array([0, 1, 2, 3]), "terrain_cols": np.array([0, 1, 2, 3]), "tile_type": trained}
    report = D.training_curriculum({"env_state": saved}, TILES)
    assert list(report) == ["platform"] and report["platform"]["robots"] == 4
    assert set(D.training_curriculum({"env_state": {k: saved[k] for k in ("terrain_levels", "terrain_cols")}},
                                     TILES)) == {"gap", "platform", "hurdle", "step"}
    with pytest.raises(UserError, match="another terrain"):
        D.place(TILES, 4, "training", 0, None, saved, 0)
    lv, col = D.place(trained, 4, "training", 0, None, saved, 0)          # on its own terrain it replays them
    assert len(lv) == 4 and set(zip(lv.tolist(), col.tolist())) <= {(0, 0), (1, 1), (2, 2), (3, 3)}



def test_foot_lift_is_how_far_the_feet_rise_in_the_first_episode_over_ground_not_pits():
    """Robot 0 swings its feet 2 -> 10 cm over flat ground, robot 1 shuffles 2 -> 4 cm and then, in a second episode
    (its step counter went back), flies up: lifts 0.08 and 0.02 m. Heights over a pit do not count."""
    n, T_ = 2, 200
    pit = torch.zeros(T_, dtype=torch.bool)
    pit[50:60] = True                                              # robot 0 is over a pit at these steps
    env = SimpleNamespace(num_envs=n, device="cpu", episode_length_buf=torch.zeros(n, dtype=torch.long),
                          sim=SimpleNamespace(base_pos=torch.tensor([[0.0, 0.0, 0.3], [0.0, 1.0, 0.3]]),
                                              foot_pos=torch.zeros(n, 4, 3)))
    env.sampler = SimpleNamespace(heights=lambda xy: torch.where(xy[..., 0] > 0.5, -1.0, 0.0))
    probe = D.FootLift(env, lambda obs: None)
    for k in range(T_):
        phase = 0.5 - 0.5 * np.cos(2 * np.pi * k / 20)
        env.sim.foot_pos[0, :, 2] = 0.02 + 0.08 * phase + (0.7 if pit[k] else 0.0)
        env.sim.foot_pos[0, :, 0] = 1.0 if pit[k] else 0.0
        env.sim.foot_pos[1, :, 2] = (0.02 + 0.02 * phase) if k < 150 else 0.5
        env.episode_length_buf = torch.tensor([k, k if k < 150 else k - 150])
        probe(None)
    lift = probe.lift(np.array([0, 1]))
    assert lift[0] == pytest.approx(0.08, abs=0.005) and lift[1] == pytest.approx(0.02, abs=0.002)


def _run(*args):
    return subprocess.run([sys.executable, "-m", "parkour.diagnose", *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT, timeout=600)


def test_bad_input_is_one_line_and_exit_2(tmp_path):
    r = _run(tmp_path / "missing.pt", f"hydra.run.dir={tmp_path / 'run'}")
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "checkpoint not found" in r.stderr
    r = _run(GENERALIST, "diagnose.tiles=everywhere", f"hydra.run.dir={tmp_path / 'run2'}")
    assert r.returncode == 2 and "diagnose.tiles" in r.stderr
    r = _run(GENERALIST, "env.num_envs=abc", f"hydra.run.dir={tmp_path / 'run3'}")
    assert r.returncode == 2 and "env.num_envs" in r.stderr and r.stderr.strip().count("\n") == 0
    assert not (tmp_path / "run3").exists()


def test_diagnose_reports_every_tile_type_of_the_shipped_generalist(tmp_path):
    r = _run(GENERALIST, "env.num_envs=5", "env.episode_length_s=0.3", "torch_threads=1", f"hydra.run.dir={tmp_path}")
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads((tmp_path / "diagnose.json").read_text())
    per = doc["evaluation"]["per_type"]
    assert sorted(per) == sorted(T.TILE_TYPES) and all(v["episodes"] == 1 for v in per.values())
    assert all(0.0 <= v["foot_lift"] < 0.5 for v in per.values()) and "foot lift" in r.stdout
    # the checkpoint's own curriculum: every robot it saved, per tile type
    cur = doc["training_curriculum"]
    saved = torch.load(GENERALIST, map_location="cpu", weights_only=False)["env_state"]["terrain_levels"]
    assert sum(v["robots"] for v in cur.values()) == len(saved)
    assert "training curriculum" in r.stdout and "platform" in r.stdout
    # the shipped policy does parkour: its training left no obstacle type behind (a generalist that parks at every
    # platform has its platform robots at level 0)
    assert all(cur[t]["mean_level"] >= 6.0 for t in ("gap", "platform", "hurdle", "step")), cur
