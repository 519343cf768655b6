"""codesign.pipeline: pre-training then co-design from its last checkpoint, checked up front, stopped by SIGTERM
with its last iteration saved, resumed by the same command, and not rerun once finished."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from codesign import pipeline
from parkour.checkpoints import list_checkpoints

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("stage, overrides, message", [
    ("--codesign", "codesign.n_trial=3", "Did you mean codesign.n_trials"),
    ("--pretrain", "runner.max_iterations=-1", "runner.max_iterations"),
    ("--codesign", "checkpoint=elsewhere.pt", "hands the pre-training's last checkpoint"),
])
def test_bad_input_of_either_stage_stops_before_anything_is_written(tmp_path, capsys, stage, overrides, message):
    assert pipeline.main(["--out", str(tmp_path / "p"), stage, overrides]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "p").exists()


@pytest.mark.slow
def test_stopped_pretraining_resumes_then_the_codesign_uses_its_last_checkpoint(tmp_path):
    out = tmp_path / "p"
    cmd = [sys.executable, "-m", "codesign.pipeline", "--out", str(out),
           "--pretrain", "experiment=smoke runner.max_iterations=60",
           "--codesign", "experiment=smoke codesign.n_trials=1 codesign.n_init=1"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    progress = out / "pretrain" / "progress.jsonl"
    deadline = time.monotonic() + 300
    while not (progress.is_file() and len(progress.read_text().splitlines()) >= 3):
        assert proc.poll() is None and time.monotonic() < deadline, proc.stdout.read()[-3000:]
        time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    log = proc.communicate(timeout=300)[0]
    assert proc.returncode != 0 and "rerun the same command to resume it" in log, log[-3000:]
    state = json.loads((out / "pipeline.json").read_text())
    assert not state["stages"]["pretrain"]["done"] and "codesign" not in state["stages"]
    stopped_at = int(list_checkpoints(out / "pretrain")[-1].stem.split("_")[1])
    assert 2 <= stopped_at < 59                                     # the stage saved the iteration it stopped at

    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert f"resuming {out / 'pretrain'} from model_{stopped_at}.pt" in r.stdout
    generalist = out / "pretrain" / "model_59.pt"
    assert generalist.is_file()
    rows = [json.loads(line) for line in (out / "codesign" / "trials.jsonl").read_text().splitlines()]
    meta, done = rows[0], [t for t in rows if t["type"] == "trial" and t["status"] == "done"]
    assert meta["type"] == "meta" and meta["checkpoint"] == str(generalist)   # candidates start from this pre-training
    assert len(done) == 1 and Path(done[0]["trial_dir"]).parent == out / "codesign" / "trials"
    state = json.loads((out / "pipeline.json").read_text())
    assert [len(state["stages"][s]["invocations"]) for s in ("pretrain", "codesign")] == [2, 1]
    assert state["total_s"] == pytest.approx(state["stages"]["pretrain"]["wall_s"]
                                             + state["stages"]["codesign"]["wall_s"], abs=0.2)

    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)   # finished: nothing is rerun
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "[pipeline] pretrain:" not in r.stdout and "1 finished trial(s) in the record" in r.stdout
