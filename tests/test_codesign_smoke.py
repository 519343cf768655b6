"""End to end on CPU with the real stack (Newton + rsl-rl + BoTorch): smoke pretrain -> co-design -> report,
the Online-PCODP baseline, resume of a finished run, and a small heatmap. Deselect with -m 'not slow'."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from codesign import fitness
from codesign.demo import REPO_ROOT, shipped_checkpoint
from codesign.heatmap import run_heatmap
from codesign.record import RECORD_NAME, finished_trials, read_record
from codesign.run import run_codesign
from envs.config import compose
from envs.errors import UserError
from parkour import api

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[1]
SMALL_BO = ["codesign.bo.num_restarts=2", "codesign.bo.raw_samples=32", "codesign.bo.mc_samples=32"]


@pytest.fixture(scope="module")
def generalist(tmp_path_factory) -> str:
    out = api.pretrain(api.load_config("pretrain", ["experiment=smoke"]), tmp_path_factory.mktemp("pre") / "run")
    return out["checkpoint"]


def test_codesign_cli_end_to_end(generalist, tmp_path):
    run_dir = tmp_path / "cd"
    cmd = [sys.executable, "-m", "codesign.run", "experiment=smoke", f"checkpoint={generalist}", f"run_dir={run_dir}",
           "task=long_jump", "codesign.n_trials=3", "codesign.n_init=2", "codesign.evaluate.env.num_envs=4", *SMALL_BO]
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    meta, events, torn = read_record(run_dir / RECORD_NAME)
    assert torn == 0 and meta["task"] == "long_jump" and meta["method"] == "ours"
    fin = finished_trials(events)
    assert [t["status"] for t in fin] == ["done"] * 3, [t.get("error") for t in fin]
    assert [t["source"] for t in fin] == ["sobol", "sobol", "bo"]
    for t in fin:
        assert Path(t["checkpoint"]).is_file() and str(run_dir) in t["checkpoint"]  # fine-tuned policy kept ...
        assert [p.name for p in Path(t["checkpoint"]).parent.glob("model_*.pt")] == ["model_1.pt"]  # ... alone
        assert not list(Path(t["checkpoint"]).parent.glob("git/*.diff"))  # no copy of the code diff per candidate
        assert t["iterations"] == 2 and t["finetune_s"] > 0 and t["evaluate_s"] > 0
        ev = json.loads((Path(t["trial_dir"]) / "eval.json").read_text())
        assert ev["mean_return"] == pytest.approx(t["fitness"]) and ev["num_envs"] == 4
        assert ev["xi"] == pytest.approx(t["xi"])
    # the co-design's own lines: one per trial, a fine-tune's first and last iteration, nothing of the libraries'
    assert r.stdout.count("[codesign] trial ") == 3 and r.stdout.count("[finetune] it ") == 6, r.stdout
    assert "Learning iteration" not in r.stdout and "Actor Model" not in r.stdout
    text = (run_dir / "report.md").read_text()
    assert "long_jump" in text and (run_dir / "best_so_far.png").exists() and (run_dir / "xi_pairs.png").exists()

    # Rerunning the same command on the finished run re-runs nothing.
    before = (run_dir / RECORD_NAME).read_bytes()
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (run_dir / RECORD_NAME).read_bytes() == before


def test_the_demo_takes_the_configured_checkpoint_not_any_newest_file(tmp_path):
    path, extra = shipped_checkpoint(compose("codesign", []).checkpoint)
    assert path == str(REPO_ROOT / "checkpoints" / "generalist" / "model.pt")
    assert "algo=normal" in extra and "algo.actor.hidden_dims=[512, 256, 128]" in extra  # the checkpoint's layout
    assert shipped_checkpoint(tmp_path / "absent.pt") is None and shipped_checkpoint(None) is None


def test_online_pcodp_evaluates_the_generalist(generalist, tmp_path):
    """Online-PCODP, with each candidate in its own process and a batch of 2 run side by side."""
    cfg = compose("codesign", ["experiment=smoke", f"checkpoint={generalist}", f"run_dir={tmp_path}",
                               "task=high_jump", "codesign.method=online_pcodp", "codesign.n_trials=2",
                               "codesign.n_init=2", "codesign.q=2", "codesign.workers=2",
                               "codesign.candidate_mode=subprocess", "codesign.evaluate.env.num_envs=4",
                               "codesign.report=false"])
    run_codesign(cfg, log=lambda s: None)
    fin = finished_trials(read_record(tmp_path / RECORD_NAME)[1])
    assert [t["status"] for t in fin] == ["done", "done"], [t.get("error") for t in fin]
    for t in fin:
        assert t["iterations"] == 0 and t["finetune_s"] == 0.0 and t["checkpoint"] == generalist
        assert not (Path(t["trial_dir"]) / "finetune").exists()
        assert (Path(t["trial_dir"]) / "result.json").exists()  # it ran in a child process


def test_heatmap_small_grid(generalist, tmp_path):
    cfg = compose("heatmap", ["experiment=smoke", f"checkpoint={generalist}", f"out_dir={tmp_path}",
                              "heatmap.grid=[0.6,1.4,2]"])
    run_heatmap(cfg, log=lambda s: None)
    rows = (tmp_path / "heatmap.csv").read_text().splitlines()
    assert len(rows) == 1 + 4
    cells = [r.split(",") for r in rows[1:]]
    assert [(c[0], c[1]) for c in cells] == [("0.6000", "0.6000"), ("1.4000", "0.6000"), ("0.6000", "1.4000"),
                                            ("1.4000", "1.4000")]
    assert all(c[8] == "done" for c in cells), rows
    assert (tmp_path / "heatmap.png").read_bytes().startswith(b"\x89PNG")


def ours_short(cfg, xi, checkpoint, run_dir, env):
    """docs/extending.md's example of a new co-design method: the generalist fine-tuned on ξ for one iteration."""
    return api.finetune(OmegaConf.merge(cfg, {"runner": {"max_iterations": 1}}), xi, checkpoint, run_dir, env=env)


def test_a_new_codesign_method_is_one_function(generalist, tmp_path, monkeypatch):
    monkeypatch.setitem(fitness.METHODS, "ours_short", fitness.Method(ours_short, "generalist"))
    cfg = compose("codesign", ["experiment=smoke", f"checkpoint={generalist}", f"run_dir={tmp_path}",
                               "task=long_jump", "codesign.method=ours_short", "codesign.n_trials=2",
                               "codesign.n_init=2", "codesign.evaluate.env.num_envs=4", "codesign.report=false"])
    run_codesign(cfg, log=lambda s: None)
    meta, events, _ = read_record(tmp_path / RECORD_NAME)
    fin = finished_trials(events)
    assert meta["method"] == "ours_short" and [t["status"] for t in fin] == ["done"] * 2, [t.get("error") for t in fin]
    for t in fin:  # its policy: one fine-tune iteration in the trial's dir, then the course's evaluation
        assert t["iterations"] == 1 and Path(t["checkpoint"]).name == "model_0.pt"
        assert Path(t["checkpoint"]).is_relative_to(Path(t["trial_dir"])) and t["evaluate_s"] > 0
    with pytest.raises(UserError, match="codesign.method must be one of"):
        run_codesign(compose("codesign", ["experiment=smoke", f"checkpoint={generalist}", f"run_dir={tmp_path / 'x'}",
                                          "codesign.method=ours_longer"]), log=lambda s: None)
