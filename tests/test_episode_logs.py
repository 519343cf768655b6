"""Episode logs are averaged over episodes, not steps (parkour.runner.episode_weighted_logs).

With env.reset_in_graph (the default on CUDA) the env logs every step, zeros where no episode ended; rsl-rl's logger
alone would average those zeros in.
"""

from __future__ import annotations

import glob

import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from envs.parkour_env import ParkourEnv
from parkour.runner import ParkourRunner, episode_weighted_logs
from parkour.train_cfg import build_train_cfg
from tests.algo_helpers import algo_cfg
from tests.synthetic_vec_env import PointMassVecEnv


def _log(n, fell, level):
    return {"episodes_done": torch.tensor(float(n)), "fell": torch.tensor(fell), "terrain_level": torch.tensor(level)}


def test_per_episode_keys_are_weighted_by_the_episodes_of_each_step():
    steps = [_log(3, 1 / 3, 1.0), _log(0, 0.0, 2.0), _log(1, 1.0, 3.0), {}]   # {}: the eager path's empty step
    (out,) = episode_weighted_logs(steps, ParkourEnv.LOG_PER_STEP_KEYS)
    assert out["fell"].item() == pytest.approx(2 / 4)            # 2 falls in 4 episodes (rsl-rl alone: 4/9)
    assert out["terrain_level"].item() == pytest.approx(2.0)     # a mean over robots: over steps, as before
    assert out["episodes_done"].item() == pytest.approx(4 / 3)   # episodes per step
    # an iteration without any episode end logs no per-episode key at all, rather than zeros
    (none,) = episode_weighted_logs([_log(0, 0.0, 1.0)] * 3, ParkourEnv.LOG_PER_STEP_KEYS)
    assert set(none) == {"episodes_done", "terrain_level"}
    # logs without the episode count (another env) pass unchanged
    other = [{"terminated": torch.tensor(0.5)}, {"terminated": torch.tensor(0.0)}]
    assert episode_weighted_logs(other, ParkourEnv.LOG_PER_STEP_KEYS) == other


class _EveryThirdStepEnds(PointMassVecEnv):
    """Logs like ParkourEnv with reset_in_graph: every step, one fall ending in every third step, zeros otherwise."""

    LOG_PER_STEP_KEYS = ParkourEnv.LOG_PER_STEP_KEYS

    def __init__(self, **kw):
        super().__init__(**kw)
        self.t = 0

    def step(self, actions):
        obs, rew, dones, extras = super().step(actions)
        self.t += 1
        n = 1.0 if self.t % 3 == 0 else 0.0
        extras["log"] = {"fell": torch.tensor(n), "episodes_done": torch.tensor(n), "terrain_level": torch.tensor(0.5)}
        return obs, rew, dones, extras


def test_the_runner_logs_episode_means(tmp_path):
    cfg = algo_cfg("dreg")
    env = _EveryThirdStepEnds(num_envs=4)
    runner = ParkourRunner(env, build_train_cfg(cfg["algo"], cfg["runner"]), str(tmp_path), "cpu", meta={},
                           job="train", verbose=True, progress_s=0.0, git_diff=True)
    runner.learn(2)
    ea = EventAccumulator(glob.glob(str(tmp_path / "events.*"))[0])
    ea.Reload()
    fell = [e.value for e in ea.Scalars("Episode/fell")]
    assert fell == pytest.approx([1.0, 1.0])     # every episode that ended fell; rsl-rl alone logs 1/3
    assert [e.value for e in ea.Scalars("Episode/terrain_level")] == pytest.approx([0.5, 0.5])
