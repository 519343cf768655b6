"""Bad input to every job is one line on stderr and exit status 2, before any work: no run dir is made and nothing
existing is written over. Most cases call the CLI front ends in-process; a few go through the real `python -m`
entry points. Every case stops at validation, so the file runs in well under a minute on CPU."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from codesign import run as codesign_run
from codesign.config import cli_main
from codesign.offline import policy as policies
from codesign.record import RECORD_NAME, TrialRecord, finished_trials, pending_trials, read_record
from codesign.space import SearchSpace
from envs.errors import UserError
from parkour import api, cli, diagnose, jobs
from parkour.checkpoints import read_checkpoint

REPO = Path(__file__).resolve().parents[1]
GENERALIST = REPO / "checkpoints" / "generalist" / "model.pt"
SMOKE = ["experiment=smoke"]
XI = "morphology.xi=[1,1,1,1]"
# what each job needs besides the value under test
NEEDS = {"pretrain": [], "finetune": [f"checkpoint={GENERALIST}", XI], "evaluate": [f"checkpoint={GENERALIST}", XI]}


def _fails(job, args, capsys) -> str:
    rc = cli.main(job, args)
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1, err
    return err


def _python_m(module, args, timeout=120):
    return subprocess.run([sys.executable, "-m", module, *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout)


def _one_line_exit_2(r) -> str:
    err = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(err) == 1, (r.returncode, r.stdout[-2000:], r.stderr[-3000:])
    return err[0]


# ---- 1. runner.max_iterations ---------------------------------------------------------------------------------
@pytest.mark.parametrize("job", ["pretrain", "finetune"])
@pytest.mark.parametrize("value", ["-1", "0", "abc"])
def test_max_iterations_must_be_a_positive_integer(job, value, tmp_path, capsys):
    run = tmp_path / "run"
    err = _fails(job, [*SMOKE, *NEEDS[job], f"runner.max_iterations={value}", f"hydra.run.dir={run}"], capsys)
    assert "runner.max_iterations" in err
    assert not run.exists()


def test_max_iterations_entry_point(tmp_path):
    run = tmp_path / "run"
    r = _python_m("parkour.pretrain", [*SMOKE, "runner.max_iterations=abc", f"hydra.run.dir={run}"])
    assert "runner.max_iterations" in _one_line_exit_2(r)
    assert not run.exists()


# ---- 2. types, ranges, device, ξ: checked right after composing -------------------------------------------------
CASES = [("env.num_envs=abc", "env.num_envs"), ("env.num_envs=0", "env.num_envs"), ("env.num_envs=-5", "env.num_envs"),
         ("seed=abc", "seed"), ("morphology.xi=abc", "ξ")]
if not torch.cuda.is_available():
    CASES.append(("device=cuda:0", "CUDA"))


@pytest.mark.parametrize("job", ["pretrain", "finetune", "evaluate"])
@pytest.mark.parametrize("override,msg", CASES)
def test_config_values_are_validated_before_any_work(job, override, msg, tmp_path, capsys):
    run = tmp_path / "run"
    args = [a for a in NEEDS[job] if a.split("=")[0] != override.split("=")[0]]
    err = _fails(job, [*SMOKE, *args, override, f"hydra.run.dir={run}"], capsys)
    assert msg in err
    assert not run.exists()


@pytest.mark.parametrize("module,override,msg", [
    ("parkour.finetune", "env.num_envs=abc", "env.num_envs"),
    ("parkour.evaluate", "device=cuda:0" if not torch.cuda.is_available() else "device=cuda:99", "CUDA"),
])
def test_config_values_entry_point(module, override, msg, tmp_path):
    run = tmp_path / "run"
    r = _python_m(module, [*SMOKE, f"checkpoint={GENERALIST}", XI, override, f"hydra.run.dir={run}"])
    assert msg in _one_line_exit_2(r)
    assert not run.exists()


CODESIGN_CASES = [*CASES, ("runner.max_iterations=-1", "runner.max_iterations"),
                  ("codesign.n_trials=abc", "codesign.n_trials")]


@pytest.mark.parametrize("override,msg", CODESIGN_CASES)
def test_codesign_checks_its_candidates_configs_before_the_first_candidate(override, msg, tmp_path, capsys):
    # A bad value in a candidate's fine-tune or evaluation would otherwise fail every trial in turn.
    run = tmp_path / "run"
    assert codesign_run.main([*SMOKE, f"run_dir={run}", override]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and msg in err, err
    assert not run.exists()


@pytest.mark.parametrize("job,override,msg", [
    ("pretrain", "env.episode_length_s=-1", "env.episode_length_s must be a number > 0"),
    ("finetune", "algo.gamma_reg=high", "algo.gamma_reg must be a number in (0, 1]"),
    ("evaluate", "evaluate.max_steps=five", "evaluate.max_steps must be null"),
    ("play", "play.seconds=five", "play.seconds must be a number > 0"),
    ("diagnose", "diagnose.level=-1", "diagnose.level must be an integer >= 0"),
    ("pretrain", "env.num_env=4", "Did you mean env.num_envs?"),
    ("finetune", "runner.num_steps_per_env=0", "runner.num_steps_per_env"),
])
def test_a_bad_number_anywhere_is_one_line_naming_the_key_and_nothing_is_written(job, override, msg, tmp_path,
                                                                                 capsys):
    from parkour import play  # here, not at the top: importing it sets MUJOCO_GL=egl for the whole test process

    run = tmp_path / "run"
    args = [*SMOKE, *(NEEDS.get(job) or [f"checkpoint={GENERALIST}"]), override, f"hydra.run.dir={run}"]
    if job == "diagnose":
        rc = diagnose.main([str(GENERALIST), *SMOKE, override, f"hydra.run.dir={run}"])
    else:
        rc = play.main(args) if job == "play" else cli.main(job, args)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and msg in err, err
    assert not run.exists()


def test_more_initial_sobol_points_than_trials_is_refused(tmp_path, capsys):
    run = tmp_path / "run"
    assert codesign_run.main([*SMOKE, f"run_dir={run}", "codesign.n_trials=3", "codesign.n_init=8"]) == 2
    err = capsys.readouterr().err.strip()
    assert "codesign.n_init (8) must not exceed codesign.n_trials (3)" in err and len(err.splitlines()) == 1
    assert not run.exists()


# ---- 3. evaluate.out_json is never replaced ---------------------------------------------------------------------
def test_evaluate_refuses_an_existing_out_json(tmp_path, capsys):
    target = tmp_path / "eval.json"
    target.write_text('{"mean_return": 1.0}')
    run = tmp_path / "run"
    err = _fails("evaluate", [*SMOKE, *NEEDS["evaluate"], f"evaluate.out_json={target}", f"hydra.run.dir={run}"],
                 capsys)
    assert "already exists" in err
    assert target.read_text() == '{"mean_return": 1.0}'
    assert not run.exists()


# ---- 4. non-finite weights and results ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def nan_checkpoint(tmp_path_factory) -> Path:
    ckpt = torch.load(GENERALIST, map_location="cpu", weights_only=False)
    ckpt["actor_state_dict"]["mlp.0.weight"][0, 0] = float("nan")
    path = tmp_path_factory.mktemp("nan") / "model.pt"
    torch.save(ckpt, path)
    return path


def test_checkpoint_with_nan_weights_is_refused(nan_checkpoint, tmp_path, capsys):
    with pytest.raises(UserError, match="non-finite"):
        read_checkpoint(nan_checkpoint)
    read_checkpoint(GENERALIST)  # the shipped one is fine
    run = tmp_path / "run"
    err = _fails("finetune", [*SMOKE, f"checkpoint={nan_checkpoint}", XI, f"hydra.run.dir={run}"], capsys)
    assert "non-finite" in err and not run.exists()


def test_evaluate_entry_point_refuses_nan_weights(nan_checkpoint, tmp_path):
    run, target = tmp_path / "run", tmp_path / "eval.json"
    # the generalist's network sizes, so that only the NaN stands in the way
    nets = ["algo.actor.hidden_dims=[512,256,128]", "algo.critic.hidden_dims=[512,256,128]"]
    r = _python_m("parkour.evaluate", [*SMOKE, *nets, f"checkpoint={nan_checkpoint}", XI,
                                       f"evaluate.out_json={target}", f"hydra.run.dir={run}"])
    assert "non-finite" in _one_line_exit_2(r)
    assert not run.exists() and not target.exists()


def test_a_non_finite_mean_return_is_not_written(tmp_path):
    target = tmp_path / "eval.json"
    for bad in (float("nan"), float("inf"), None):
        with pytest.raises(UserError, match="not a finite number"):
            jobs.write_eval_json(target, {"mean_return": bad})
        assert not target.exists()
    jobs.write_eval_json(target, {"mean_return": 1.5})
    assert json.loads(target.read_text())["mean_return"] == 1.5


# ---- 5. codesign.run / codesign.heatmap: unknown overrides ------------------------------------------------------
@pytest.mark.parametrize("module,key", [("codesign.run", "run_dir"), ("codesign.heatmap", "out_dir")])
def test_codesign_unknown_override_is_one_line_exit_2(module, key, tmp_path):
    out = tmp_path / "out"
    r = _python_m(module, [*SMOKE, "codesign.bogus=1" if module == "codesign.run" else "heatmap.bogus=1",
                           f"{key}={out}"])
    assert "bogus" in _one_line_exit_2(r)
    assert not out.exists()


# ---- 6. an interrupted fine-tune inside a co-design trial -------------------------------------------------------
def _fake_evaluate(returns):
    def evaluate(cfg, xi, checkpoint, out_json=None, env=None):
        out = {"mean_return": returns, "stderr": 0.1, "episodes": 4}
        if out_json is not None:  # as parkour.api.evaluate does
            Path(out_json).parent.mkdir(parents=True, exist_ok=True)
            Path(out_json).write_text(json.dumps(out))
        return out
    return evaluate


def _codesign_args(run, *extra):
    return [*SMOKE, f"run_dir={run}", "codesign.n_trials=2", "codesign.n_init=2", "codesign.reuse_env=false",
            "codesign.report=false", *extra]


def test_interrupted_finetune_leaves_the_trial_pending(tmp_path, monkeypatch, capsys):
    def interrupted_finetune(cfg, xi, checkpoint, run_dir, overrides=None, env=None):
        return {"interrupted": True, "checkpoint": str(Path(run_dir) / "model_0.pt"), "iterations": 1}

    def finished_finetune(cfg, xi, checkpoint, run_dir, overrides=None, env=None):
        return {"interrupted": False, "checkpoint": str(Path(run_dir) / "model_1.pt"), "iterations": 2}

    run = tmp_path / "cd"
    monkeypatch.setattr(policies, "evaluate", _fake_evaluate(1.0))
    monkeypatch.setattr(api, "finetune", interrupted_finetune)
    assert codesign_run.main(_codesign_args(run)) == 130
    assert "interrupted" in capsys.readouterr().err
    _, events, _ = read_record(run / RECORD_NAME)
    assert finished_trials(events) == []                       # not done, not failed: nothing for the GP
    assert [p["trial"] for p in pending_trials(events)] == [0]  # left for the next run
    assert not (run / "trials" / "0000" / "eval.json").exists()  # the part-trained policy was not evaluated

    monkeypatch.setattr(api, "finetune", finished_finetune)
    assert codesign_run.main(_codesign_args(run)) == 0
    fin = finished_trials(read_record(run / RECORD_NAME)[1])
    assert [(t["trial"], t["attempt"], t["status"]) for t in fin] == [(0, 1, "done"), (1, 0, "done")]


def test_non_finite_fitness_is_a_failed_trial_and_no_result_file(tmp_path, monkeypatch):
    run = tmp_path / "cd"
    monkeypatch.setattr(policies, "evaluate", _fake_evaluate(math.nan))
    assert codesign_run.main(_codesign_args(run, "codesign.method=online_pcodp")) == 0
    fin = finished_trials(read_record(run / RECORD_NAME)[1])
    assert [t["status"] for t in fin] == ["failed", "failed"]
    assert all("not a finite number" in t["error"] for t in fin)
    assert not any((Path(t["trial_dir"]) / "eval.json").exists() for t in fin)


def test_sigterm_stops_a_codesign_cli_as_ctrl_c_does(capsys):
    # A scheduler's kill or `timeout` sends SIGTERM: the candidate in flight must stay pending (the KeyboardInterrupt
    # path, tested with SIGINT in test_dispatch), not die half-recorded.
    def body(argv):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(10)  # interrupted long before

    t0 = time.monotonic()
    assert cli_main("codesign.run", "codesign", "doc", [], body, "rerun to resume") == 130
    assert time.monotonic() - t0 < 5
    assert capsys.readouterr().err.strip() == "codesign.run: interrupted; rerun to resume"
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handler is put back



def test_tool_clis_refuse_a_directory_as_out_and_a_missing_gpu(tmp_path):
    r = _python_m("envs.morphology", ["--xi", "1", "1", "1", "1", "--out", str(tmp_path)])
    assert "is a directory" in _one_line_exit_2(r)
    assert list(tmp_path.iterdir()) == []
    if not torch.cuda.is_available():
        r = _python_m("envs.stand", ["--xi", "1", "1", "1", "1", "--device", "cuda:0"])
        assert "CUDA" in _one_line_exit_2(r)


def test_a_run_dir_with_trials_but_no_record_is_refused(tmp_path):
    # An emptied or deleted trials.jsonl must not start a new run over the old trial directories.
    (tmp_path / "trials" / "0000").mkdir(parents=True)
    (tmp_path / RECORD_NAME).write_text("")
    meta = {"task": "t", "bounds": SearchSpace.from_bounds([0.6, 1.4], limits=[0.6, 1.4]).bounds, "method": "ours"}
    with pytest.raises(UserError, match="no record"):
        TrialRecord(tmp_path, meta)
    assert (tmp_path / RECORD_NAME).read_text() == "" and (tmp_path / "trials" / "0000").is_dir()


def test_a_run_dir_that_cannot_be_created_is_refused_before_the_evaluation(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    err = _fails("evaluate", [*SMOKE, *NEEDS["evaluate"], f"hydra.run.dir={blocker / 'run'}"], capsys)
    assert "is not a directory" in err
    assert blocker.read_text() == "not a directory"


def test_a_record_line_with_a_xi_of_another_length_is_one_clear_error(tmp_path):
    space = SearchSpace.from_bounds([0.6, 1.4], limits=[0.6, 1.4])
    meta = {"task": "t", "bounds": space.bounds, "method": "ours", "xi_names": list(space.names)}
    with TrialRecord(tmp_path, meta) as rec:
        rec.append({"type": "pending", "trial": 0, "attempt": 0, "source": "sobol", "xi": [1.0, 1.0],
                    "xi_unit": [0.5, 0.5], "bo_s": 0.0})
    with pytest.raises(UserError, match="record damaged"):
        read_record(tmp_path / RECORD_NAME)
