"""report.md + PNG plots from a synthetic record (written through TrialRecord, as a run would)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from PIL import Image

from codesign.record import TrialRecord
from codesign.report import summarize, write_report

REPO = Path(__file__).resolve().parents[1]
NAMES = ["front_thigh", "front_shank", "hind_thigh", "hind_shank"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _synthetic_run(run_dir: Path) -> None:
    meta = {"task": "long_jump", "bounds": [0.6, 1.4], "method": "ours", "xi_names": NAMES,
            "checkpoint": "/ckpt/model_6000.pt"}
    fitness = [3.0, 7.5, None, 12.25, 6.0, 11.0, 9.0]  # trial 2 failed
    with TrialRecord(run_dir, meta) as rec:
        for i, f in enumerate(fitness):
            xi = [0.6 + 0.1 * i, 1.0, 1.4 - 0.1 * i, 0.9 + 0.05 * i]
            src = "sobol" if i < 3 else "bo"
            rec.append({"type": "pending", "trial": i, "attempt": 0, "source": src, "xi": xi,
                        "xi_unit": [(v - 0.6) / 0.8 for v in xi], "bo_s": 2.0 if src == "bo" else 0.0})
            base = {"type": "trial", "trial": i, "attempt": 0, "source": src, "xi": xi, "iterations": 400,
                    "finetune_s": 100.0, "evaluate_s": 10.0, "wall_s": 110.0}
            if f is None:
                rec.append({**base, "status": "failed", "fitness": None, "error": "RuntimeError: NaN in actor loss"})
            else:
                rec.append({**base, "status": "done", "fitness": f, "stderr": 0.25, "checkpoint": f"/run/{i}.pt"})
        rec.append({"type": "pending", "trial": 7, "attempt": 0, "source": "bo", "xi": [1.0] * 4,
                    "xi_unit": [0.5] * 4, "bo_s": 2.0})  # in flight when the run stopped


def test_report_from_synthetic_record(tmp_path):
    _synthetic_run(tmp_path)
    before = (tmp_path / "trials.jsonl").read_bytes()
    out = write_report(tmp_path)
    text = out.read_text()
    assert (tmp_path / "trials.jsonl").read_bytes() == before  # reports never touch the record
    assert "long_jump" in text and "ours" in text
    # best trial 3: ξ = [0.9, 1.0, 1.1, 1.05], fitness 12.25
    assert "Trial 3 (bo): fitness **12.25 ± 0.25**" in text
    assert "| 0.900 | 1.000 | 1.100 | 1.050 |" in text
    top = [ln for ln in text.splitlines() if ln.startswith("| ") and ln.split("|")[1].strip().isdigit()]
    assert [int(ln.split("|")[2]) for ln in top] == [3, 5, 6, 1, 4]  # top 5 by fitness, failed one excluded
    # wall time: 7 trials × 100 s fine-tune, 7 × 10 s evaluate, 5 BO proposals (the in-flight one too) × 2 s
    assert "| fine-tune | 11 min 40.0 s |" in text
    assert "| evaluate | 1 min 10.0 s |" in text
    assert "| BO (GP fit + qLogNEI) | 10.0 s |" in text
    assert "NaN in actor loss" in text and "Interrupted" in text
    for name in ("best_so_far.png", "xi_pairs.png"):
        data = (tmp_path / name).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 10_000
        assert f"({name})" in text


def test_report_cli(tmp_path):
    _synthetic_run(tmp_path)
    r = subprocess.run([sys.executable, "-m", "codesign.report", str(tmp_path)], cwd=REPO, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().endswith("report.md")
    r = subprocess.run([sys.executable, "-m", "codesign.report", str(tmp_path / "nope")], cwd=REPO,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "does not exist" in r.stderr and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("n_done", [0, 1])
def test_report_with_almost_nothing(tmp_path, n_done):
    with TrialRecord(tmp_path, {"task": "high_jump", "bounds": [0.6, 1.4], "method": "online_pcodp",
                                "xi_names": NAMES}) as rec:
        for i in range(n_done):
            rec.append({"type": "trial", "trial": i, "attempt": 0, "source": "sobol", "xi": [1.0] * 4,
                        "status": "done", "fitness": 1.0, "stderr": None})
    text = write_report(tmp_path).read_text()
    assert "high_jump" in text
    assert ("No successful trial yet." in text) == (n_done == 0)
    assert (tmp_path / "xi_pairs.png").exists() and (tmp_path / "best_so_far.png").exists()


def test_report_video_shows_the_best_candidate_beside_the_nominal_robot(tmp_path):
    """--video: the best trial's ξ with its policy and the nominal robot with the generalist, side by side."""
    generalist = REPO / "checkpoints" / "generalist" / "model.pt"
    meta = {"task": "long_jump", "bounds": [0.6, 1.4], "method": "online_pcodp", "xi_names": NAMES,
            "checkpoint": str(generalist)}
    with TrialRecord(tmp_path, meta) as rec:
        xi = [0.8, 0.8, 1.3, 1.3]
        rec.append({"type": "pending", "trial": 0, "attempt": 0, "source": "sobol", "xi": xi, "xi_unit": [0.5] * 4})
        rec.append({"type": "trial", "trial": 0, "attempt": 0, "source": "sobol", "xi": xi, "status": "done",
                    "fitness": 5.0, "stderr": 0.1, "checkpoint": str(generalist)})
    r = subprocess.run([sys.executable, "-m", "codesign.report", str(tmp_path), "--video", "play.seconds=0.4",
                        "play.fps=10", "play.width=96", "play.height=64", "play.snapshot_every_s=0.2",
                        "torch_threads=1"], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    strip = Image.open(tmp_path / "best_vs_nominal_strip.png")
    assert strip.size == (3 * 2 * 96, 64)                           # 0, 0.2, 0.4 s; two robots' pictures each
    assert (tmp_path / "best_vs_nominal.mp4").stat().st_size > 1000
    text = (tmp_path / "report.md").read_text()
    assert "best_vs_nominal.mp4" in text and "On the fitness course" in text and "(orange)" in text


@pytest.mark.parametrize("gap, cleared, verdict", [(3.0, 2.5, "beyond the evaluation noise"),
                                                   (0.2, 0.0, "within the evaluation noise")])
def test_report_says_what_the_fitness_measured(tmp_path, gap, cleared, verdict):
    """The course and reward from the record's meta, obstacles cleared and falls per trial, and whether the best two
    differ beyond noise; a fitness of robots that cleared nothing is called a pipeline check."""
    course = {"course": True, "task": "long_jump", "placement": "every level, fixed order", "levels": 10,
              "obstacles": {"gap": {"width": [0.1, 1.4]}}, "robots": 256, "episode_s": 20.0, "seed": 1,
              "reward": {"as_trained": False, "differs": ["scales"]}}
    meta = {"task": "long_jump", "bounds": [0.6, 1.4], "method": "ours", "xi_names": NAMES, "checkpoint": "/c.pt",
            "fitness": course}
    with TrialRecord(tmp_path, meta) as rec:
        for i, f in enumerate([10.0, 10.0 + gap]):
            xi = [0.8 + 0.2 * i] * 4
            rec.append({"type": "pending", "trial": i, "attempt": 0, "source": "sobol", "xi": xi,
                        "xi_unit": [0.5] * 4})
            rec.append({"type": "trial", "trial": i, "attempt": 0, "source": "sobol", "xi": xi, "status": "done",
                        "fitness": f, "stderr": 0.5, "eval": {"obstacles_cleared": cleared, "fall_rate": 0.25}})
    text = write_report(tmp_path).read_text()
    assert "256 robots placed every level, fixed order (10 levels), gap width 0.1-1.4 m; one 20 s episode" in text
    assert "**not** the one the pretrained checkpoint was trained with (differs in scales" in text
    assert f"| {cleared:.2f} | 25 % |" in text and verdict in text
    assert ("pipeline check" in text) == (cleared == 0.0)


def _timed(events: list[tuple[str, dict]]) -> list[dict]:
    return [{"time": f"2026-01-01T{hms}+00:00", **e} for hms, e in events]


@pytest.mark.parametrize("marker", ["resume_line", "restart_only"])
def test_running_time_leaves_out_the_time_between_invocations(marker):
    """A run stopped with trial 1 in flight and resumed two hours later: the report's running time is the two
    invocations' spans (100 s each), not the two hours; records without resume lines are read from the restart."""
    xi = {"xi": [1.0] * 4, "xi_unit": [0.5] * 4, "source": "sobol"}
    first = [("10:00:00", {"type": "pending", "trial": 0, "attempt": 0, **xi}),
             ("10:01:40", {"type": "trial", "trial": 0, "attempt": 0, "status": "done", "fitness": 1.0, **xi}),
             ("10:01:40", {"type": "pending", "trial": 1, "attempt": 0, **xi})]  # killed in flight
    second = [("12:00:00", {"type": "pending", "trial": 1, "attempt": 1, **xi}),
              ("12:01:40", {"type": "trial", "trial": 1, "attempt": 1, "status": "done", "fitness": 2.0, **xi})]
    if marker == "resume_line":
        second = [("12:00:00", {"type": "resume"})] + second
    meta = {"type": "meta", "created": "2026-01-01T10:00:00+00:00", "task": "long_jump"}
    t = summarize(meta, _timed(first + second))["times"]
    assert t["elapsed_s"] == 2 * 3600 + 100
    assert t["invocations"] == 2 and t["running_s"] == 200

    # stopped again with trial 2 in flight, resumed by code that writes resume lines: a restart before the record's
    # first resume line still counts as a start
    third = [("12:01:40", {"type": "pending", "trial": 2, "attempt": 0, **xi}),
             ("18:00:00", {"type": "resume"}),
             ("18:00:00", {"type": "pending", "trial": 2, "attempt": 1, **xi}),
             ("18:01:40", {"type": "trial", "trial": 2, "attempt": 1, "status": "done", "fitness": 3.0, **xi})]
    t = summarize(meta, _timed(first + second + third))["times"]
    assert t["invocations"] == 3 and t["running_s"] == 300

    # one invocation, with a failed trial re-run by retry_failed: nothing is left out
    retry = [("10:02:00", {"type": "trial", "trial": 1, "attempt": 0, "status": "failed", "fitness": None, **xi}),
             ("10:02:00", {"type": "retry", "trial": 1, "attempt": 0, **xi}),
             ("10:02:00", {"type": "pending", "trial": 1, "attempt": 1, **xi}),
             ("10:03:00", {"type": "trial", "trial": 1, "attempt": 1, "status": "done", "fitness": 2.0, **xi})]
    t = summarize(meta, _timed(first + retry))["times"]
    assert t["invocations"] == 1 and t["running_s"] == t["elapsed_s"] == 180
