"""q-batch dispatch of co-design candidates through submitit (codesign/dispatch.py), on CPU.

The candidates are real submitit LocalExecutor jobs (separate processes, submitit's own pickling, logs and result
files) running a cheap injected fitness instead of fine-tune + evaluate; the loop, the record and run_codesign are
the real ones.  SLURM itself is not available here: its test only renders the sbatch script SlurmExecutor would submit.
"""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cloudpickle
import numpy as np
import pytest

from codesign import bo
from codesign.dispatch import SubmititDispatch, build_dispatch
from codesign.record import TrialRecord, read_record
from codesign.run import run_codesign
from codesign.space import SearchSpace
from envs.config import compose
from envs.errors import TrialError, UserError

# The job processes unpickle these functions; pytest's module name is not importable there, so ship them by value.
cloudpickle.register_pickle_by_value(sys.modules[__name__])

REPO = Path(__file__).resolve().parents[1]
FAST = ["codesign.method=scratch", "codesign.report=false", "codesign.dispatcher.results_timeout_s=1",
        "codesign.dispatcher.poll_s=0.2"]


def bowl(xi):
    return float(10.0 - 20.0 * np.sum((np.asarray(xi) - 1.0) ** 2))


def slow_bowl(xi, trial_dir):
    # long enough that the two jobs of a batch must overlap if they run side by side, even when one process starts
    # seconds after the other (2 cores, both importing torch: a 1.5 s sleep once missed the overlap by 0.35 s)
    time.sleep(4.0)
    return {"fitness": bowl(xi), "stderr": 0.05, "pid": os.getpid()}


def flaky(xi, trial_dir):
    """Trial 1 raises (with the timings it reached), trial 2's process dies outright, the others succeed."""
    name = Path(trial_dir).name
    if name == "0001":
        raise TrialError("fine-tune failed: boom", finetune_s=1.5, iterations=3)
    if name == "0002":
        os._exit(9)  # no exception, no result file: a segfault / OOM kill as submitit sees it
    return {"fitness": bowl(xi), "stderr": 0.05, "pid": os.getpid()}


def _cfg(run_dir, *extra):
    return compose("codesign", [*FAST, f"run_dir={run_dir}", *extra])


def _finals(run_dir):
    _, events, _ = read_record(Path(run_dir) / "trials.jsonl")
    return sorted((e for e in events if e.get("type") == "trial"), key=lambda e: e["trial"]), events


def test_q2_batch_runs_as_parallel_submitit_jobs(tmp_path):
    run = tmp_path / "run"
    cfg = _cfg(run, "codesign.dispatch=submitit_local", "codesign.q=2", "codesign.n_trials=4", "codesign.n_init=4")
    run_codesign(cfg, fitness=slow_bowl, log=lambda s: None)
    finals, _ = _finals(run)
    assert [t["trial"] for t in finals] == [0, 1, 2, 3] and all(t["status"] == "done" for t in finals)
    for t in finals:
        assert t["fitness"] == pytest.approx(bowl(t["xi"]))      # the job's result, through submitit's pickle
        assert t["eval"]["pid"] != os.getpid()                    # computed in another process
        assert t["eval"]["cuda_visible_devices"] == ""           # submitit_local with 0 GPUs per job: a CPU job
        d = json.loads((Path(t["trial_dir"]) / "dispatch.json").read_text())
        assert Path(d["stdout"]).exists() and d["mode"] == "submitit_local"
    for a, b in ((finals[0], finals[1]), (finals[2], finals[3])):  # each q=2 batch ran side by side
        assert max(a["eval"]["job_start"], b["eval"]["job_start"]) < min(a["eval"]["job_end"], b["eval"]["job_end"])
    assert finals[1]["eval"]["job_start"] < finals[2]["eval"]["job_start"]  # batches one after the other


def test_failed_and_dead_jobs_are_failed_trials_and_resume_neither_repeats_nor_loses(tmp_path):
    run = tmp_path / "run"
    common = ["codesign.dispatch=submitit_local", "codesign.q=2", "seed=5"]  # every trial a Sobol point
    run_codesign(_cfg(run, *common, "codesign.n_trials=4", "codesign.n_init=4"), fitness=flaky, log=lambda s: None)
    finals, _ = _finals(run)
    assert [(t["trial"], t["status"]) for t in finals] == [(0, "done"), (1, "failed"), (2, "failed"), (3, "done")]
    assert "boom" in finals[1]["error"] and finals[1]["finetune_s"] == 1.5 and finals[1]["iterations"] == 3
    assert "died without a result" in finals[2]["error"]
    first = {t["trial"]: t for t in finals}

    # A kill of the co-design process while trial 4 was in flight leaves its pending line and nothing else.
    space = SearchSpace.from_bounds([0.6, 1.4], limits=[0.6, 1.4])
    meta, _, _ = read_record(run / "trials.jsonl")
    u = bo.sobol_points(5, space.dim, 5)[4]
    xi4 = [round(float(v), 12) for v in space.from_unit(u[None])[0]]
    with TrialRecord(run, {k: meta[k] for k in ("task", "bounds", "method", "xi_names")}) as rec:
        rec.append({"type": "pending", "trial": 4, "attempt": 0, "source": "sobol", "xi": xi4,
                    "xi_unit": [float(v) for v in u], "bo_s": 0.0})

    run_codesign(_cfg(run, *common, "codesign.n_trials=6", "codesign.n_init=6"), fitness=flaky, log=lambda s: None)
    finals, events = _finals(run)
    assert [t["trial"] for t in finals] == [0, 1, 2, 3, 4, 5]                # nothing lost
    assert sorted(e["trial"] for e in events if e.get("type") == "trial") == [0, 1, 2, 3, 4, 5]  # nothing twice
    for k in range(4):                                                          # finished ones untouched
        assert finals[k] == first[k]
    assert finals[4]["attempt"] == 1 and finals[4]["xi"] == xi4 and finals[4]["status"] == "done"
    assert Path(finals[4]["trial_dir"]).name == "0004-retry1"
    assert finals[5]["status"] == "done"
    assert not (run / "trials" / "0001-retry1").exists()                      # a failed trial is final


# A co-design process whose candidates sleep; the test SIGKILLs it while both jobs of its q=2 batch are in flight.
KILLED_RUN = r"""
import signal, sys, time
signal.signal(signal.SIGINT, signal.default_int_handler)  # Ctrl-C even when started in the background
from codesign.run import run_codesign
from envs.config import compose

def sleepy(xi, trial_dir):
    time.sleep(300)
    return {"fitness": 0.0}

run_codesign(compose("codesign", sys.argv[1:]), fitness=sleepy)
"""


def _start_and_stop_run(tmp_path, run, args, sig):
    """Start a co-design run of sleeping candidates, send it sig once both jobs of its batch are submitted."""
    log = open(tmp_path / "run.log", "w")  # a file, not a pipe: orphaned jobs inherit it and keep it open
    proc = subprocess.Popen([sys.executable, "-c", KILLED_RUN, *FAST, f"run_dir={run}", *args], cwd=REPO,
                            stdout=log, stderr=subprocess.STDOUT, text=True)
    infos = [run / "trials" / f"000{i}" / "dispatch.json" for i in (0, 1)]
    deadline = time.time() + 180
    while not all(p.exists() for p in infos) and proc.poll() is None and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(0.5)  # dispatch.json is written right after submit; let the controllers start
    t0 = time.time()
    proc.send_signal(sig)
    proc.wait(timeout=60)
    log.close()
    out = (tmp_path / "run.log").read_text()
    assert all(p.exists() for p in infos), out[-3000:]
    return [json.loads(p.read_text()) for p in infos], time.time() - t0, out


def _alive(jobs):
    """Per job: is any process of it (the local controller or its task) still running?"""
    procs = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            procs.append(Path(f"/proc/{pid}/cmdline").read_bytes())
        except OSError:
            pass
    return [any(b"submitit" in c and j["folder"].encode() in c for c in procs) for j in jobs]


def test_interrupted_codesign_run_cancels_its_jobs_and_keeps_their_trials_pending(tmp_path):
    run = tmp_path / "run"
    args = ["codesign.dispatch=submitit_local", "codesign.q=2", "codesign.n_trials=2", "codesign.n_init=2"]
    jobs, stop_s, out = _start_and_stop_run(tmp_path, run, args, signal.SIGINT)
    assert stop_s < 30 and "KeyboardInterrupt" in out, out[-2000:]  # did not wait out the 300 s candidates
    deadline = time.time() + 20
    while any(_alive(jobs)) and time.time() < deadline:
        time.sleep(0.2)
    assert not any(_alive(jobs))
    finals, events = _finals(run)
    assert finals == [] and sorted(e["trial"] for e in events if e["type"] == "pending") == [0, 1]  # in flight


def test_killed_codesign_run_resumes_in_flight_trials_and_stops_their_orphan_jobs(tmp_path):
    run = tmp_path / "run"
    args = ["codesign.dispatch=submitit_local", "codesign.q=2", "codesign.n_trials=2", "codesign.n_init=2"]
    jobs, _, _ = _start_and_stop_run(tmp_path, run, args, signal.SIGKILL)
    assert all(_alive(jobs))  # the kill left them computing

    run_codesign(_cfg(run, *args), fitness=slow_bowl, log=lambda s: None)
    finals, events = _finals(run)
    assert [(t["trial"], t["attempt"], t["status"]) for t in finals] == [(0, 1, "done"), (1, 1, "done")]
    assert sorted(e["trial"] for e in events if e.get("type") == "trial") == [0, 1]
    pend = {e["trial"]: e["xi"] for e in events if e.get("type") == "pending" and e["attempt"] == 0}
    assert [t["xi"] for t in finals] == [pend[0], pend[1]]  # the same ξ, re-run
    deadline = time.time() + 20
    while any(_alive(jobs)) and time.time() < deadline:
        time.sleep(0.2)
    assert not any(_alive(jobs))  # orphans (controllers and their tasks) stopped by the retry


def test_gpus_mode_gives_each_candidate_its_own_gpu(tmp_path):
    run = tmp_path / "run"
    cfg = _cfg(run, "codesign.dispatch=gpus", "codesign.dispatcher.gpus=[0,1]", "device=cuda:0", "codesign.q=2",
               "codesign.n_trials=2", "codesign.n_init=2")
    run_codesign(cfg, fitness=slow_bowl, log=lambda s: None)
    finals, _ = _finals(run)
    assert sorted(t["eval"]["cuda_visible_devices"] for t in finals) == ["0", "1"]


def test_gpu_pool_queues_candidates_beyond_the_gpus(tmp_path):
    dsp = SubmititDispatch(slow_bowl, "gpus", timeout_min=10, gpus=[3], gpus_per_job=0, slurm={}, results_timeout_s=1,
                           poll_s=0.2)
    with ThreadPoolExecutor(2) as ex:
        a, b = ex.map(lambda i: dsp([1.0, 1.0, 1.0, 1.0], tmp_path / f"t{i}"), range(2))
    assert a["cuda_visible_devices"] == b["cuda_visible_devices"] == "3"
    assert min(a["job_end"], b["job_end"]) <= max(a["job_start"], b["job_start"])  # one GPU: one after the other


def test_dispatch_config_errors(tmp_path):
    with pytest.raises(UserError, match="device=cuda:0"):
        build_dispatch(_cfg(tmp_path, "codesign.dispatch=gpus", "codesign.dispatcher.gpus=[0]"), slow_bowl)
    with pytest.raises(UserError, match="dispatch must be one of"):
        build_dispatch(_cfg(tmp_path, "codesign.dispatch=cloud"), slow_bowl)
    with pytest.raises(UserError, match="hides every GPU"):
        build_dispatch(_cfg(tmp_path, "codesign.dispatch=submitit_local", "device=cuda:0"), slow_bowl)
    assert build_dispatch(_cfg(tmp_path), slow_bowl) is None  # dispatch=local: today's path, no wrapper


def test_slurm_executor_gets_partition_time_and_gpus(tmp_path, monkeypatch):
    # SlurmExecutor refuses to exist without srun on PATH; a stub lets it render the sbatch script (never submitted).
    bindir = tmp_path / "bin"
    bindir.mkdir()
    (bindir / "srun").write_text("#!/bin/sh\nexit 1\n")
    (bindir / "srun").chmod(stat.S_IRWXU)
    monkeypatch.setenv("PATH", f"{bindir}{os.pathsep}{os.environ['PATH']}")
    cfg = _cfg(tmp_path, "codesign.dispatch=slurm", "device=cuda:0", "codesign.dispatcher.slurm.partition=gpu",
               "codesign.dispatcher.slurm.time_min=45", "codesign.dispatcher.slurm.cpus_per_task=6",
               "codesign.dispatcher.slurm.mem_gb=32", "+codesign.dispatcher.slurm.additional_parameters.gres=gpu:a100:1",
               "codesign.dispatcher.slurm.setup=[module load cuda]")
    dsp = build_dispatch(cfg, slow_bowl)
    text = dsp.executor(tmp_path / "sub")._make_submission_file_text("python -m job", "uid")
    for line in ("#SBATCH --partition=gpu", "#SBATCH --time=45", "#SBATCH --gpus-per-node=1",
                 "#SBATCH --cpus-per-task=6", "#SBATCH --mem=32GB", "#SBATCH --gres=gpu:a100:1",
                 "#SBATCH --job-name=codesign-candidate", "module load cuda"):
        assert line in text, (line, text)
    with pytest.raises(UserError, match="device=cuda:0"):
        build_dispatch(_cfg(tmp_path, "codesign.dispatch=slurm"), slow_bowl)  # device=cpu but a GPU per job
