"""The offline co-design baselines end to end on CPU: experts → shards → TD3-BC / DT → an evaluable policy."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from codesign.experiments import fig6
from codesign.fitness import resolve_checkpoint
from codesign.heatmap import run_heatmap
from codesign.offline import policy as policies
from codesign.offline import run as offline_run
from codesign.offline.dt import DTPolicy
from envs.errors import UserError
from parkour import api

MORPHS = "offline.morphologies=[[0.8,0.8,1.2,1.2],[1.2,1.2,0.8,0.8]]"
TINY = ["experiment=smoke", MORPHS, "offline.collect_steps=30", "offline.save_every=5",
        "offline.td3bc.batch_size=32", "offline.td3bc.hidden=[32,32]", "offline.dt.embed_dim=16",
        "offline.dt.context=4", "offline.dt.batch_size=8", "offline.dt.max_timestep=128"]


@pytest.fixture(scope="module")
def generalist(tmp_path_factory) -> str:
    out = api.pretrain(api.load_config("pretrain", ["experiment=smoke"]), tmp_path_factory.mktemp("pre") / "run")
    return out["checkpoint"]


def _cfg(generalist, out_dir, *extra):
    return api.load_config("offline", [*TINY, f"checkpoint={generalist}", f"out_dir={out_dir}", *extra])


def test_typical_morphologies_are_the_two_diagonals_without_the_centre():
    xis = offline_run.typical_morphologies([0.6, 1.4, 9], (0.6, 1.4))
    assert xis.shape == (16, 4)  # the paper's 16 typical morphologies
    front, hind = xis[:, 0], xis[:, 2]
    assert np.allclose(xis[:, 0], xis[:, 1]) and np.allclose(xis[:, 2], xis[:, 3])
    on_diag = np.isclose(front, hind) | np.isclose(front + hind, 2.0)
    assert on_diag.all()
    assert not (np.isclose(front, 1.0) & np.isclose(hind, 1.0)).any()
    assert len({tuple(np.round(x, 6)) for x in xis}) == 16
    assert offline_run.typical_morphologies([0.6, 1.4, 3], (0.6, 1.4)).shape == (4, 4)  # the corners


def test_td3bc_pipeline_resumes_and_gives_an_evaluable_policy(generalist, tmp_path):
    out = tmp_path / "td3bc"
    offline_run.main_job(_cfg(generalist, out, "offline.expert_iterations=1", "offline.train_steps=10"),
                         log=lambda m: None)
    shard = torch.load(out / "shards" / "m01.pt", weights_only=True)
    assert torch.allclose(shard["xi"], torch.tensor([1.2, 1.2, 0.8, 0.8]).expand_as(shard["xi"]))
    assert (out / "experts" / "m00").is_dir()  # a PPO expert per morphology
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "shards").iterdir()}

    # a longer second session continues the learner; neither experts nor data are recomputed
    lines = []
    model = offline_run.main_job(_cfg(generalist, out, "offline.expert_iterations=1", "offline.train_steps=20"),
                                 log=lines.append)
    assert any("resuming the td3bc learner at step 10" in m for m in lines)
    assert {p.name: p.stat().st_mtime_ns for p in (out / "shards").iterdir()} == stamps
    steps = [json.loads(s)["step"] for s in (out / "progress.jsonl").read_text().splitlines()]
    assert steps == [5, 10, 15, 20]
    ck = policies.read_offline(model)
    assert ck["offline_kind"] == "td3bc" and ck["steps"] == 20

    ev = policies.evaluate(api.load_config("evaluate", ["experiment=smoke", "task=long_jump"]),
                           [1.0, 1.0, 1.0, 1.0], str(model))
    assert ev["episodes"] == 4 and np.isfinite(ev["mean_return"])

    # the heatmap takes the offline model as it takes a generalist; Fig. 6 outlines the cells it was trained on
    hm = tmp_path / "hm"
    run_heatmap(api.load_config("heatmap", ["experiment=smoke", f"checkpoint={model}", f"out_dir={hm}",
                                            "heatmap.grid=[0.8,1.2,2]"]), log=lambda m: None)
    assert json.loads((hm / "trials.jsonl").read_text().splitlines()[0])["method"] == "offline_pcodp"
    assert fig6.main([str(hm), "--labels", "Offline-PCODP", "--out", str(tmp_path / "fig6.png")]) == 0
    header, row = (tmp_path / "fig6.csv").read_text().splitlines()
    cells = np.array([float(r.split(",")[6]) for r in (hm / "heatmap.csv").read_text().splitlines()[1:]])
    assert row.split(",")[-1] == "2"  # (0.8 front, 1.2 hind) and (1.2, 0.8) were trained on
    assert float(row.split(",")[-2]) == pytest.approx(cells[[0, 3]].mean(), abs=1e-3)  # cells (0.8,0.8), (1.2,1.2)

    # another config in the same out_dir is refused and leaves it as it was
    with pytest.raises(UserError, match="morphologies"):
        offline_run.main_job(_cfg(generalist, out, "offline.expert_iterations=1",
                                  "offline.morphologies=[[1.0,1.0,1.0,1.0]]"), log=lambda m: None)
    assert {p.name: p.stat().st_mtime_ns for p in (out / "shards").iterdir()} == stamps


def test_eat_policy_feeds_rewards_back_and_methods_check_the_checkpoint_kind(generalist, tmp_path):
    cfg_eat = _cfg(generalist, tmp_path / "eat", "offline.method=eat", "offline.expert_iterations=0",
                   "offline.train_steps=10")

    def killed_at_step_5(msg):  # Ctrl-C / SIGTERM while the learner runs
        if "step 5 " in msg:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        offline_run.main_job(cfg_eat, log=killed_at_step_5)
    assert not (tmp_path / "eat" / "model.pt").exists()
    lines = []
    model = offline_run.main_job(cfg_eat, log=lines.append)
    assert any("resuming the dt learner at step 5" in m for m in lines)
    seen = []
    observe = DTPolicy.observe

    def spy(self, rewards, dones):
        seen.append(float(rewards.sum()))
        return observe(self, rewards, dones)

    DTPolicy.observe = spy
    try:
        ev = policies.evaluate(api.load_config("evaluate", ["experiment=smoke", "task=long_jump"]),
                               [1.0, 1.0, 1.0, 1.0], str(model))
    finally:
        DTPolicy.observe = observe
    assert len(seen) == ev["steps"]  # the transformer saw every step's reward (its return-to-go conditioning)

    def cfg(ck):
        return OmegaConf.create({"checkpoint": str(ck)})

    assert resolve_checkpoint(cfg(model), "eat") == str(model.resolve())
    with pytest.raises(UserError, match="td3bc"):
        resolve_checkpoint(cfg(model), "offline_pcodp")
    with pytest.raises(UserError, match="codesign.method=eat"):
        resolve_checkpoint(cfg(model), "ours")
    with pytest.raises(UserError, match="dt model"):
        resolve_checkpoint(cfg(generalist), "eat")


def test_bad_learner_key_is_one_line_and_writes_nothing(tmp_path, capsys):
    rc = offline_run.main([*TINY, f"out_dir={tmp_path / 'x'}", "offline.td3bc.alpah=3"])
    assert rc == 2 and not (tmp_path / "x").exists()
    assert "alpah" in capsys.readouterr().err
