"""parkour.play: a real rollout of the shipped generalist, rendered offscreen on the CPU, as video, GIF and strip."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image

from envs.config import compose

ROOT = Path(__file__).resolve().parents[1]
GENERALIST = ROOT / "checkpoints" / "generalist" / "model.pt"


def _play(*args, env=None):
    return subprocess.run([sys.executable, "-m", "parkour.play", *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT, timeout=600, env={**os.environ, **(env or {})})


@pytest.fixture(scope="module")
def played(tmp_path_factory):
    run = tmp_path_factory.mktemp("play")
    r = _play(f"checkpoint={GENERALIST}", "play.tile_type=gap", "play.level=2", "play.seconds=2", "play.fps=10",
              "play.width=192", "play.height=112", "play.snapshot_every_s=1.0", "play.xi=[[1,1,1,1],[0.8,0.8,1.3,1.3]]",
              "torch_threads=1", f"hydra.run.dir={run}")
    assert r.returncode == 0, r.stderr[-3000:]
    return run


def test_video_frames_show_the_robots_where_the_simulator_has_them(played):
    meta = json.loads((played / "frames.json").read_text())
    reader = imageio_ffmpeg.read_frames(str(played / "play.mp4"))
    info = next(reader)
    w, h = info["size"]
    frames = np.stack([np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]).astype(int)
    assert len(frames) == len(meta["frames"]) == 21                      # 2 s at 10 fps, both ends
    assert frames.std() > 10                                             # not blank
    assert np.abs(frames[-1] - frames[0]).mean() > 2                     # the robots (and the camera) move
    for img, row in zip(frames[::5], meta["frames"][::5]):
        (c0, r0), (c1, r1) = row["pixel"]
        assert 0 <= c0 < w and 0 <= r0 < h and 0 <= c1 < w and 0 <= r1 < h
        p0 = np.median(img[int(r0) - 1:int(r0) + 2, int(c0) - 1:int(c0) + 2].reshape(-1, 3), 0)
        p1 = np.median(img[int(r1) - 1:int(r1) + 2, int(c1) - 1:int(c1) + 2].reshape(-1, 3), 0)
        assert p0[0] - p0[2] > 40, p0                                    # robot 0's trunk is orange there
        assert p1[2] - p1[0] > 30 and p1.sum() < 400, p1                 # robot 1's is blue (darker than the sky)


def test_gif_and_strip_are_written(played):
    gif = Image.open(played / "play.gif")
    assert gif.n_frames == 11 and gif.size[0] == 320
    strip = Image.open(played / "strip.png")
    assert strip.size == (192 * 3, 112)                                  # a picture at 0, 1 and 2 s


@pytest.mark.parametrize("args, message", [
    (["checkpoint=/no/such/model.pt"], "checkpoint not found"),
    ([f"checkpoint={GENERALIST}", "play.xi=[[1,1,1,2.5]]"], "outside"),
    ([f"checkpoint={GENERALIST}", "play.tile_type=stairs"], "play.tile_type"),
    ([f"checkpoint={GENERALIST}", "seed=abc"], "seed"),
    ([f"checkpoint={GENERALIST}", "play.width=101"], "play.width"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, message):
    r = _play(*args, f"hydra.run.dir={tmp_path / 'run'}")
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and message in r.stderr, r.stderr
    assert not (tmp_path / "run").exists()


def test_no_renderer_is_one_line_and_exit_2(tmp_path):
    r = _play(f"checkpoint={GENERALIST}", f"hydra.run.dir={tmp_path / 'run'}", env={"MUJOCO_GL": "nothing"})
    assert r.returncode == 2 and "no offscreen renderer" in r.stderr and r.stderr.strip().count("\n") == 0


def test_the_tile_played_is_named_by_its_type_when_none_is_given():
    from parkour import play  # here, not at the top: importing it sets MUJOCO_GL=egl for the whole test process

    cfg, _ = compose("play", ["task=long_jump"], run_dir=True)
    assert play.tile(cfg, None, 2) == (2, 0, "gap")          # the task's first column, by name (frames.json, log)
    cfg, _ = compose("play", [], run_dir=True)
    level, col, kind = play.tile(cfg, "step", 1)
    assert level == 1 and kind == "step" and col > 0
