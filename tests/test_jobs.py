"""End-to-end jobs on the real envs.parkour_env.ParkourEnv (experiment=smoke: 4 robots, 2 iterations, tiny terrain).

smoke pretrain (subprocess, the real `python -m` entry point) -> checkpoint -> fine-tune (loads actor and critic, not
the optimizer) -> evaluate JSON; resume after a SIGKILL continues the iteration count; bad input fails with one line.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from envs.errors import UserError
from envs.parkour_env import temporal_xi
from parkour import api, cli, interrupts, jobs, ship
from parkour.checkpoints import list_checkpoints, precheck_algo
from parkour.job_config import resume_overrides, with_xi
from parkour.temporal_dr import schedule_warning

REPO = Path(__file__).resolve().parents[1]
SMOKE = ["experiment=smoke"]


def _python_m(job, args, **kw):
    return subprocess.Popen([sys.executable, "-m", f"parkour.{job}", *args], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, **kw)


@pytest.fixture(scope="module")
def pretrained(tmp_path_factory):
    run = tmp_path_factory.mktemp("jobs") / "pretrain"
    proc = _python_m("pretrain", [*SMOKE, f"hydra.run.dir={run}"])
    out, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0, out[-3000:]
    return run, out


def test_pretrain_writes_run_dir(pretrained):
    run, out = pretrained
    assert [p.name for p in list_checkpoints(run)] == ["model_0.pt", "model_1.pt"]
    assert list(run.glob("events.out.tfevents.*")), "no tensorboard events"
    assert (run / "exported" / "policy.pt").is_file() and (run / "exported" / "policy.onnx").is_file()
    cfg = (run / "config.yaml").read_text()
    assert "name: normal" in cfg and "gamma_reg: 0.99" in cfg and "num_envs: 4" in cfg  # no D-Reg by default
    xi = json.loads((run / "xi.json").read_text())
    assert xi["mode"] == "spatial" and np.asarray(xi["xi"]).shape == (4, 4)
    assert len(np.unique(np.round(xi["xi"], 4), axis=0)) == 4  # spatial DR: every robot its own legs
    ckpt = torch.load(run / "model_1.pt", weights_only=False)
    assert ckpt["iter"] == 1 and ckpt["infos"]["algo"] == "normal"
    assert "[pretrain] it 2/2" in out  # progress output ...
    # ... and only the job's own lines: the libraries' output waits for verbose=true
    for library in ("Learning iteration", "Actor Model", "Storing git diff", "load on device", "torchvision",
                    "FutureWarning", "Warp 1."):
        assert library not in out, library
    rows = [json.loads(l) for l in (run / "progress.jsonl").read_text().splitlines()]
    assert [r["it"] for r in rows] == [0, 1] and rows[0]["Algo/gamma_reg"] == 0.99
    # rsl-rl's record of the code: this repository's commit and changes (runner.git_diff)
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True).stdout.strip()
    diffs = list((run / "git").glob("*.diff"))
    assert [d.name for d in diffs] == [f"{REPO.name}.diff"] and head in diffs[0].read_text()
    # exported JIT policy == the checkpoint's actor (normalizer included)
    jit = torch.jit.load(str(run / "exported" / "policy.pt"))
    info = ckpt["infos"]
    assert info["obs_groups"]["actor"] == ["policy", "privileged"]             # the paper's full state s_t
    x = torch.randn(3, sum(info["obs_dims"][g] for g in info["obs_groups"]["actor"]))
    assert jit(x).shape == (3, 12)


def test_final_checkpoint_only_spaced_progress_lines_and_verbose_library_output(tmp_path, capsys):
    # runner.save_interval=0: no interval save, the final checkpoint only; runner.progress_s: the first and the last
    # iteration's line, none in between within the hour; verbose=true: rsl-rl's own block for every iteration
    cfg = api.load_config("pretrain", [*SMOKE, "runner.max_iterations=3", "runner.save_interval=0",
                                       "runner.progress_s=3600", "verbose=true"])
    out = api.pretrain(cfg, tmp_path / "run")
    assert [p.name for p in list_checkpoints(tmp_path / "run")] == ["model_2.pt"]
    assert out["checkpoint"].endswith("model_2.pt") and out["iterations"] == 3
    printed = capsys.readouterr().out
    assert "[pretrain] it 1/3" in printed and "[pretrain] it 3/3" in printed and "[pretrain] it 2/3" not in printed
    assert printed.count("Learning iteration") == 3 and "Actor Model" in printed
    rows = [json.loads(l) for l in (tmp_path / "run" / "progress.jsonl").read_text().splitlines()]
    assert [r["it"] for r in rows] == [0, 1, 2] and all(r["solver_limit_worlds"] == 0 for r in rows)


class _Probe:
    """Train callback: records the learner right after loading, before the first iteration."""

    def attach(self, runner, cfg):
        self.actor = {k: v.clone() for k, v in runner.alg.actor.state_dict().items()}
        self.critic = {k: v.clone() for k, v in runner.alg.critic.state_dict().items()}
        self.opt_state = runner.alg.optimizer.state_dict()["state"]
        self.lr = runner.alg.optimizer.param_groups[0]["lr"]
        self.start = runner.current_learning_iteration
        self.env_xi = runner.env.xi.detach().cpu().numpy().copy()


def test_finetune_loads_actor_and_critic_not_optimizer_then_evaluate(pretrained, tmp_path, capsys):
    run, _ = pretrained
    ckpt_path = run / "model_1.pt"
    ckpt = torch.load(ckpt_path, weights_only=False)
    assert ckpt["optimizer_state_dict"]["state"], "pretrain checkpoint should carry Adam moments"
    xi = [1.2, 0.8, 1.1, 0.9]
    cfg = api.load_config("finetune", SMOKE)
    cfg = with_xi(api._job_cfg(cfg, "finetune"), xi)
    probe = _Probe()
    out = jobs.train(cfg, tmp_path / "ft", str(ckpt_path), overrides=[], callbacks=[probe])
    for k, v in ckpt["actor_state_dict"].items():
        assert torch.equal(probe.actor[k], v), k
    for k, v in ckpt["critic_state_dict"].items():
        assert torch.equal(probe.critic[k], v), k
    assert probe.opt_state == {} and probe.lr == pytest.approx(2e-4)  # fresh optimizer at the config's lr
    assert probe.start is None  # iterations restart at 0
    np.testing.assert_allclose(probe.env_xi, np.tile(xi, (4, 1)), atol=1e-6)  # identical robots
    assert out["iterations"] == 2 and out["checkpoint"].endswith("model_1.pt")
    assert json.loads((tmp_path / "ft" / "xi.json").read_text())["mode"] == "fixed"

    # evaluate the fine-tuned checkpoint through the CLI front end
    target = tmp_path / "eval.json"
    rc = cli.main("evaluate", [*SMOKE, f"checkpoint={out['checkpoint']}", "morphology.xi=[1.2,0.8,1.1,0.9]",
                               f"hydra.run.dir={tmp_path / 'ev'}", f"evaluate.out_json={target}",
                               "evaluate.progress_s=1e-9"])
    printed = capsys.readouterr().out
    assert rc == 0
    progress = [ln for ln in printed.splitlines() if ln.startswith("[evaluate]")]
    assert progress and "episodes done" in progress[0]    # a long evaluation says how far it is
    res = json.loads(target.read_text())
    assert res["episodes"] == 4 and len(res["returns"]) == 4
    assert res["mean_return"] == pytest.approx(np.mean(res["returns"]))
    assert res["stderr"] == pytest.approx(np.std(res["returns"], ddof=1) / 2)
    for key in ("goals_reached", "falls", "farthest_gap", "highest_platform"):
        assert key in res
    assert '"mean_return"' in printed


def test_resume_after_kill_continues_iteration_count(tmp_path):
    run = tmp_path / "killed"
    # a checkpoint every iteration, so that the kill comes between two
    args = [*SMOKE, "runner.max_iterations=12", "runner.save_interval=1", f"hydra.run.dir={run}"]
    proc = _python_m("pretrain", args, start_new_session=True)
    deadline = time.time() + 240
    while not (run / "model_2.pt").exists():
        assert proc.poll() is None, proc.stdout.read()[-2000:]
        assert time.time() < deadline
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    last = list_checkpoints(run)[-1]
    k = int(last.stem.split("_")[1])
    assert 2 <= k < 11, "the run should have been killed mid-way"

    rc = cli.main("pretrain", [*args, "resume=true"])
    assert rc == 0
    final = torch.load(run / "model_11.pt", weights_only=False)
    assert final["iter"] == 11
    its = [json.loads(l)["it"] for l in (run / "progress.jsonl").read_text().splitlines()]
    assert its[-(11 - k):] == list(range(k + 1, 12))  # the resumed run started right after the last checkpoint
    assert its == list(range(12))  # every iteration once: rows the killed run logged after model_k were set aside


def test_resume_puts_every_robot_back_on_its_terrain_level(tmp_path, monkeypatch, capsys):
    run = tmp_path / "climbed"
    where = f"hydra.run.dir={run}"
    assert cli.main("pretrain", [*SMOKE, "runner.max_iterations=2", where]) == 0
    ck = torch.load(run / "model_1.pt", weights_only=False)
    state = ck["env_state"]
    n = len(state["terrain_levels"])
    assert n == 4 and state["terrain_cols"].shape == (4,)
    # pretend the robots had climbed: a level pattern the curriculum's initial draw would not give
    climbed = torch.tensor([1, 0, 1, 1])
    ck["env_state"] = {**state, "terrain_levels": climbed, "common_step_counter": 123}
    torch.save(ck, run / "model_1.pt")

    seen = {}

    class Probe:  # runs after the checkpoint is loaded, before training goes on
        def attach(self, runner, cfg):
            env = runner.env
            seen.update(levels=env.terrain_levels.cpu().clone(), cols=env.terrain_cols.cpu().clone(),
                        steps=env.common_step_counter, spawn=env.env_spawn[:, :2].cpu().clone(),
                        tile_spawn=env.tile_spawn[env.terrain_levels, env.terrain_cols].cpu().clone())

        def summary(self):
            return {}

    monkeypatch.setattr(api, "_callbacks", lambda cfg: [Probe()])
    assert cli.main("pretrain", [*SMOKE, "runner.max_iterations=3", where, "resume=true"]) == 0
    assert torch.equal(seen["levels"], climbed) and torch.equal(seen["cols"], state["terrain_cols"])
    assert seen["steps"] == 123
    torch.testing.assert_close(seen["spawn"], seen["tile_spawn"])  # respawned on the restored tiles
    assert "mean terrain level 0.75" in capsys.readouterr().out

    # a state of another robot count is refused in one line; the run dir is left as it was
    ck = torch.load(run / "model_2.pt", weights_only=False)
    ck["env_state"]["terrain_levels"] = torch.zeros(5, dtype=torch.long)
    torch.save(ck, run / "model_2.pt")
    before = {p.name: p.stat().st_mtime_ns for p in run.iterdir()}
    err = _fails("pretrain", [*SMOKE, "runner.max_iterations=4", where, "resume=true"], capsys)
    assert "curriculum state of 5 robots, this env has 4" in err
    assert {p.name: p.stat().st_mtime_ns for p in run.iterdir()} == before


def test_resume_may_change_where_and_how_fast_but_not_what(tmp_path):
    (tmp_path / "overrides.json").write_text(json.dumps(["device=cuda:0", "env.num_envs=6144"]))
    got = resume_overrides(tmp_path, ["resume=true", f"hydra.run.dir={tmp_path}", "device=cpu",
                                      "cuda_tf32=false", "torch_threads=1", "env.num_envs=6144"])
    assert got == ["env.num_envs=6144", "device=cpu", "cuda_tf32=false", "torch_threads=1"]
    for changes_the_run in ("env.num_envs=64", "algo.gamma_reg=0.9", "sim.iterations=4"):
        with pytest.raises(UserError, match="would change it"):
            resume_overrides(tmp_path, [changes_the_run])


def _fails(job, args, capsys):
    rc = cli.main(job, args)
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1, err
    return err


def test_bad_input_gives_one_line_and_leaves_run_dirs_alone(pretrained, tmp_path, capsys):
    run, _ = pretrained
    ck = run / "model_1.pt"
    new = tmp_path / "new"
    xi = "morphology.xi=[1,1,1,1]"
    base = [*SMOKE, f"hydra.run.dir={new}"]
    assert "not found" in _fails("finetune", [*base, f"checkpoint={tmp_path / 'nope.pt'}", xi], capsys)
    assert "not readable" in _fails("finetune", [*base, f"checkpoint={run / 'config.yaml'}", xi], capsys)
    assert "algo=normal" in _fails("finetune", [*base, f"checkpoint={ck}", xi, "algo=ppg"], capsys)
    assert "outside the bounds" in _fails("finetune", [*base, f"checkpoint={ck}", "morphology.xi=[1.5,1,1,1]"],
                                          capsys)
    assert "outside the bounds" in _fails("evaluate", [*base, f"checkpoint={ck}", "morphology.xi=[1,1,0.5,1]"],
                                          capsys)
    assert "Could not override 'nonsense'" in _fails("pretrain", [*base, "nonsense=3"], capsys)
    # other observation size: a coarser height scan
    err = _fails("evaluate", [*base, f"checkpoint={ck}", xi, "env.scan.x=[-0.45,1.2,6]"], capsys)
    assert "observation group 'policy'" in err
    assert not new.exists(), "a failed job must not leave a run dir"
    # an existing run dir is never overwritten
    before = {p.name: p.stat().st_mtime_ns for p in run.iterdir()}
    assert "already exists" in _fails("pretrain", [*SMOKE, f"hydra.run.dir={run}"], capsys)
    assert {p.name: p.stat().st_mtime_ns for p in run.iterdir()} == before


def test_temporal_dr_switches_in_place(tmp_path, capsys):
    cfg = api.load_config("pretrain", [*SMOKE, "dr=temporal", "runner.max_iterations=3"])
    out = api.pretrain(cfg, tmp_path / "tdr")
    # 3 iterations over 81 morphologies: far less than an episode each, and the run says so before it trains
    assert "fewer than one" in capsys.readouterr().out
    grid = temporal_xi(cfg.dr)
    assert grid.shape == (81, 4)
    # iterations 0, 1, 2 of 3 use morphologies 0, 27, 54 (each 1/81 of the run)
    assert out["temporal_dr"]["switches"] == 2
    rows = [json.loads(l) for l in (tmp_path / "tdr" / "progress.jsonl").read_text().splitlines()]
    assert [r["DR/temporal_index"] for r in rows] == [0.0, 27.0, 54.0]


def test_temporal_dr_schedule_warning_names_the_iterations_that_give_each_morphology_an_episode():
    # the paper's run: 6000 iterations x 24 steps / 81 = 1778 steps per morphology, more than a 1000-step episode
    assert schedule_warning(6000, 24, 81, 1000) is None
    note = schedule_warning(600, 24, 81, 1000)   # 178 steps each
    assert "178 policy steps" in note and "runner.max_iterations >= 3375" in note
    assert schedule_warning(3375, 24, 81, 1000) is None


def test_ship_strips_the_optimizer_and_the_shipped_policy_fine_tunes(pretrained, tmp_path):
    run, _ = pretrained
    section = tmp_path / "ladder.md"
    section.write_text("**Jump ladder** table here\n")
    out = ship.ship(run, tmp_path / "shipped", None, "test CPU", [section])
    model = torch.load(out / "model.pt", weights_only=False)
    full = torch.load(run / "model_1.pt", weights_only=False)
    assert "optimizer_state_dict" not in model and model["iter"] == 1
    for k, v in full["actor_state_dict"].items():
        assert torch.equal(model["actor_state_dict"][k], v), k
    assert model["infos"]["algo"] == "normal" and model["infos"]["shipped"]["from"] == "model_1.pt"
    text = (out / "MODEL_CARD.md").read_text()
    assert "γ_reg = 0.99 (γ_reg = γ: no discount regularization)" in text and "4 × 8 per iteration" in text and "test CPU" in text
    assert text.rstrip().endswith("**Jump ladder** table here")
    assert (out / "config.yaml").is_file() and (out / "scalars.csv").read_text().startswith("step,wall_time,")
    # a shipped checkpoint is a fine-tuning start point (fresh optimizer), not a resume point
    cfg = with_xi(api._job_cfg(api.load_config("finetune", SMOKE), "finetune"), [1.0, 1.0, 1.0, 1.0])
    res = jobs.train(cfg, tmp_path / "ft", str(out / "model.pt"), overrides=[])
    assert res["iterations"] == 2
    # ... and pre-training goes on from it: in a run dir as model_1.pt, resume=true continues its iteration count
    # (fresh optimizer: there is none to restore)
    cont = tmp_path / "cont"
    cont.mkdir()
    shutil.copy(out / "model.pt", cont / "model_1.pt")
    cfg = api._job_cfg(api.load_config("pretrain", [*SMOKE, "runner.max_iterations=3", "resume=true"]), "pretrain")
    res = jobs.train(cfg, cont)
    assert res["iterations"] == 3 and [p.name for p in list_checkpoints(cont)] == ["model_1.pt", "model_2.pt"]
    assert "optimizer_state_dict" in torch.load(cont / "model_2.pt", weights_only=False)
    # shipping that second leg with --earlier: its scalars follow the first leg's, and the card's time sums both
    two = ship.ship(cont, tmp_path / "two", None, "test CPU", [], earlier=out)
    steps = [int(l.split(",")[0]) for l in (two / "scalars.csv").read_text().splitlines()[1:]]
    assert steps == [0, 1, 2]
    legs = [ship.summary(run, 1)["training_s"], ship.summary(cont, 2)["training_s"]]
    assert f"{sum(legs):.0f} s collection" in (two / "MODEL_CARD.md").read_text() and legs[0] > 0
    with pytest.raises(UserError, match="no model_"):
        ship.ship(tmp_path / "empty", tmp_path / "x", None, "cpu", [])


def test_sigterm_saves_the_last_iteration_and_a_second_one_is_ignored(tmp_path):
    run = tmp_path / "term"
    proc = _python_m("pretrain", [*SMOKE, "runner.max_iterations=500", "runner.save_interval=1000",
                                  f"hydra.run.dir={run}"])
    deadline = time.time() + 240
    while not (run / "progress.jsonl").exists() or len((run / "progress.jsonl").read_text().splitlines()) < 3:
        assert proc.poll() is None and time.time() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130, out[-2000:]
    last_logged = json.loads((run / "progress.jsonl").read_text().splitlines()[-1])["it"]
    assert list_checkpoints(run)[-1].name == f"model_{last_logged}.pt" and last_logged >= 2
    assert f"interrupted after iteration {last_logged}" in out
    assert (run / "exported" / "policy.pt").is_file()


def test_after_the_first_sigterm_further_ones_are_ignored():
    previous = signal.signal(signal.SIGTERM, interrupts._raise_interrupt)
    try:
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        os.kill(os.getpid(), signal.SIGTERM)  # raised KeyboardInterrupt here, mid-save, before the fix
        time.sleep(0.2)
        assert signal.getsignal(signal.SIGTERM) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_a_checkpoint_loads_into_any_algo_of_its_learner_class():
    """normal and dreg are one learner (GammaRegPPO, gamma_reg the only difference): a D-Reg generalist fine-tunes
    under the default algo=normal and back; a PPG job refuses it, naming the algo to pass."""
    dreg = {"infos": {"algo": "dreg", "algo_class": "parkour.algorithms:GammaRegPPO"}}
    for algo in ("normal", "dreg"):
        precheck_algo(dreg, "m.pt", api.load_config("finetune", [*SMOKE, f"algo={algo}"]))
    with pytest.raises(UserError, match="algo=dreg"):
        precheck_algo(dreg, "m.pt", api.load_config("finetune", [*SMOKE, "algo=ppg"]))
    with pytest.raises(UserError, match="algo=dreg"):  # an old checkpoint without its class: names decide
        precheck_algo({"infos": {"algo": "dreg"}}, "m.pt", api.load_config("finetune", SMOKE))
