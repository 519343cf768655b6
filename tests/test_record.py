"""trials.jsonl: resume after a real kill, torn last line, mismatched records refused, subprocess candidates."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from codesign.fitness import ParkourFitness
from codesign.loop import CodesignLoop
from codesign.record import RECORD_NAME, TornRecordWarning, TrialRecord, read_record
from codesign.space import SearchSpace
from envs.errors import UserError
from tests.conf import fast_bo, loop_settings

REPO = Path(__file__).resolve().parents[1]
SPACE = SearchSpace.from_bounds([0.6, 1.4], limits=[0.6, 1.4])
META = {"task": "synthetic", "bounds": SPACE.bounds, "method": "ours", "xi_names": list(SPACE.names)}
FAST_BO = fast_bo(num_restarts=4, raw_samples=64, mc_samples=64)
N_TRIALS = 7


def bowl(xi):
    return {"fitness": float(5.0 - np.sum((np.asarray(xi) - 1.1) ** 2)), "stderr": 0.01}


def _loop(run_dir, fitness, n_trials=N_TRIALS):
    rec = TrialRecord(run_dir, META)
    return rec, CodesignLoop(rec, SPACE, fitness, loop_settings(n_trials=n_trials, n_init=3, seed=5), FAST_BO,
                             log=lambda s: None)


CHILD = textwrap.dedent(f"""
    import sys, time, numpy as np
    from pathlib import Path
    sys.path.insert(0, {str(REPO)!r})
    from codesign.loop import CodesignLoop
    from tests.conf import loop_settings
    from codesign.record import TrialRecord
    from codesign.space import SearchSpace
    space = SearchSpace.from_bounds([0.6, 1.4], limits=[0.6, 1.4])
    meta = {META!r}
    def fitness(xi, trial_dir):
        if trial_dir.name == "0004":
            time.sleep(120)          # in flight when the parent kills us
        return {{"fitness": float(5.0 - np.sum((np.asarray(xi) - 1.1) ** 2)), "stderr": 0.01}}
    rec = TrialRecord(Path(sys.argv[1]), meta)
    CodesignLoop(rec, space, fitness, loop_settings(n_trials={N_TRIALS}, n_init=3, seed=5), {FAST_BO!r},
                 log=lambda s: None).run()
""")


def _events(run_dir):
    return read_record(run_dir / RECORD_NAME)[1]


def test_resume_after_sigkill_neither_repeats_nor_loses(tmp_path):
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    run_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, str(script), str(run_dir)])
    try:
        deadline = time.time() + 90
        while time.time() < deadline:  # wait until trial 4 is in flight
            if (run_dir / RECORD_NAME).exists() and any(
                    e.get("type") == "pending" and e["trial"] == 4 for e in _events(run_dir)):
                break
            assert proc.poll() is None, "child exited early"
            time.sleep(0.1)
        else:
            pytest.fail("child never reached trial 4")
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    before = _events(run_dir)
    done_before = {e["trial"]: e for e in before if e["type"] == "trial"}
    assert sorted(done_before) == [0, 1, 2, 3]
    xi4 = next(e["xi"] for e in before if e["type"] == "pending" and e["trial"] == 4)

    calls = []

    def fitness(xi, trial_dir):
        calls.append((trial_dir.name, list(map(float, xi))))
        return bowl(xi)

    rec, loop = _loop(run_dir, fitness)
    with rec:
        fin = loop.run()
    assert [t["trial"] for t in fin] == list(range(N_TRIALS))
    names = [c[0] for c in calls]
    assert names == ["0004-retry1", "0005", "0006"]  # nothing finished is repeated; the in-flight one restarts
    assert calls[0][1] == xi4  # ... with the ξ it was started with
    for t in range(4):  # finished trials are untouched
        assert fin[t] == done_before[t]
    assert fin[4]["attempt"] == 1 and fin[4]["source"] == "bo"
    after = _events(run_dir)[len(before):]  # the resumed invocation starts with its marker, before the restart
    assert after[0]["type"] == "resume" and after[1]["type"] == "pending" and after[1]["trial"] == 4

    # A third invocation with nothing left to do runs nothing and leaves the record as it was.
    finished = (run_dir / RECORD_NAME).read_bytes()
    rec, loop = _loop(run_dir, fitness)
    with rec:
        loop.run()
    assert len(calls) == 3 and (run_dir / RECORD_NAME).read_bytes() == finished


def test_interrupt_in_fitness_leaves_a_pending_trial(tmp_path):
    def interrupted(xi, trial_dir):
        if trial_dir.name == "0002":
            raise KeyboardInterrupt
        return bowl(xi)

    rec, loop = _loop(tmp_path, interrupted)
    with rec, pytest.raises(KeyboardInterrupt):
        loop.run()
    with TrialRecord(tmp_path, META) as rec:
        assert [p["trial"] for p in rec.pending()] == [2]
        assert [t["trial"] for t in rec.finished()] == [0, 1]


def test_torn_last_line_is_ignored_and_set_aside(tmp_path):
    rec, loop = _loop(tmp_path, bowl, n_trials=4)
    with rec:
        loop.run()
    path = tmp_path / RECORD_NAME
    good = path.read_bytes()
    torn = b'{"type": "trial", "trial": 4, "status": "do'
    path.write_bytes(good + torn)  # what a kill in the middle of write() leaves
    with pytest.warns(TornRecordWarning):
        meta, events, n_torn = read_record(path)
    assert n_torn == len(torn) and len([e for e in events if e["type"] == "trial"]) == 4

    with pytest.warns(TornRecordWarning):
        rec, loop = _loop(tmp_path, bowl, n_trials=6)
    with rec:
        fin = loop.run()
    assert [t["trial"] for t in fin] == list(range(6))
    assert path.read_bytes().startswith(good)  # earlier lines untouched
    assert (tmp_path / "trials.jsonl.torn").read_bytes() == torn + b"\n"  # the torn bytes are kept, not lost
    for line in path.read_text().splitlines():
        json.loads(line)


def test_damaged_middle_line_is_an_error(tmp_path):
    rec, loop = _loop(tmp_path, bowl, n_trials=3)
    with rec:
        loop.run()
    path = tmp_path / RECORD_NAME
    lines = path.read_text().splitlines(keepends=True)
    lines[2] = "garbage\n"
    path.write_text("".join(lines))
    with pytest.raises(UserError, match="line 3"):
        TrialRecord(tmp_path, META)


@pytest.mark.parametrize("key,value", [("task", "high_jump"), ("bounds", [0.8, 1.2]), ("method", "online_pcodp")])
def test_mismatched_record_is_refused_and_untouched(tmp_path, key, value):
    rec, loop = _loop(tmp_path, bowl, n_trials=3)
    with rec:
        loop.run()
    before = (tmp_path / RECORD_NAME).read_bytes()
    with pytest.raises(UserError, match=key):
        TrialRecord(tmp_path, {**META, key: value})
    assert (tmp_path / RECORD_NAME).read_bytes() == before
    with pytest.raises(UserError, match="resume"):
        TrialRecord(tmp_path, META, resume=False)
    assert (tmp_path / RECORD_NAME).read_bytes() == before


def test_second_process_on_same_run_dir_is_refused(tmp_path):
    with TrialRecord(tmp_path, META):
        with pytest.raises(UserError, match="another co-design process"):
            TrialRecord(tmp_path, META)


def test_cli_refuses_mismatched_record(tmp_path):
    """python -m codesign.run on a run dir of another task: one line on stderr, exit != 0, record unchanged."""
    ckpt = tmp_path / "model.pt"
    torch.save({"actor_state_dict": {}}, ckpt)  # readable; the record check refuses the run before it is used
    run_dir = tmp_path / "run"
    with TrialRecord(run_dir, {**META, "task": "high_jump", "method": "online_pcodp"}):
        pass
    before = (run_dir / RECORD_NAME).read_bytes()
    files_before = sorted(p.name for p in run_dir.iterdir())
    r = subprocess.run([sys.executable, "-m", "codesign.run", f"run_dir={run_dir}", f"checkpoint={ckpt}",
                        "task=long_jump", "codesign.method=online_pcodp"], cwd=REPO, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode != 0
    err = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and "high_jump" in err[0] and "long_jump" in err[0], r.stderr
    assert (run_dir / RECORD_NAME).read_bytes() == before
    assert sorted(p.name for p in run_dir.iterdir()) == files_before


# ---- subprocess candidates: a crash in the child is a failed trial, not a dead loop ------------------------------

def crashing_candidate(cfg, xi, method, checkpoint, trial_dir):
    if xi[0] < 1.0:
        os.kill(os.getpid(), signal.SIGSEGV)  # a hard crash no try/except can catch
    if xi[1] < 1.0:
        raise RuntimeError("diverged")
    return {"fitness": float(sum(xi)), "stderr": 0.1, "finetune_s": 0.01, "evaluate_s": 0.02, "iterations": 3}


def test_subprocess_candidate_crash_is_a_failed_trial(tmp_path, monkeypatch):
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(REPO / "tests"), str(REPO)]))
    fit = ParkourFitness(OmegaConf.create({"codesign": {}}), "ours", None, mode="subprocess", timeout_s=60,
                         target="test_record:crashing_candidate")
    with TrialRecord(tmp_path, META) as rec:
        fin = CodesignLoop(rec, SPACE, fit, loop_settings(n_trials=4, n_init=4, seed=5), FAST_BO,
                           log=lambda s: None).run()
    by = {t["trial"]: t for t in fin}
    assert len(fin) == 4
    for t in fin:
        xi = t["xi"]
        if xi[0] < 1.0:
            assert t["status"] == "failed" and "signal 11" in t["error"]
        elif xi[1] < 1.0:
            assert t["status"] == "failed" and "diverged" in t["error"]
        else:
            assert t["status"] == "done" and t["fitness"] == pytest.approx(sum(xi)) and t["iterations"] == 3
    assert {t["status"] for t in by.values()} >= {"failed"}


@pytest.mark.parametrize("module,args,msg", [
    ("codesign.run", ["checkpoint=/nonexistent/model.pt"], "does not exist"),
    ("codesign.run", ["checkpoint=CKPT", "morphology.bounds=[1.3,0.7]"], "inverted"),
    ("codesign.run", ["checkpoint=CKPT", "morphology.bounds=[0.4,1.4]"], "outside the template limits"),
    ("codesign.run", ["checkpoint=CKPT", "codesign.method=bogus"], "codesign.method"),
    ("codesign.heatmap", ["checkpoint=/nonexistent/model.pt"], "does not exist"),
    ("codesign.heatmap", ["checkpoint=CKPT", "heatmap.grid=[1.4,0.6,9]"], "inverted"),
])
def test_cli_bad_input_is_one_line_and_writes_nothing(tmp_path, module, args, msg):
    ckpt = tmp_path / "model.pt"
    torch.save({"actor_state_dict": {}}, ckpt)
    out = tmp_path / "out"
    key = "run_dir" if module == "codesign.run" else "out_dir"
    args = [a.replace("CKPT", str(ckpt)) for a in args] + [f"{key}={out}"]
    r = subprocess.run([sys.executable, "-m", module, *args], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    err = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and msg in err[0], r.stderr
    assert not out.exists()
