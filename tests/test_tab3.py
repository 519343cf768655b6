"""Tab. III from two synthetic co-design records of one task (written through TrialRecord, as a run would)."""

from __future__ import annotations

from pathlib import Path

from omegaconf import OmegaConf

from codesign.experiments import tab3
from codesign.record import TrialRecord

NAMES = ["front_thigh", "front_shank", "hind_thigh", "hind_shank"]
SHARED = [[0.8, 0.9, 1.2, 0.6], [1.0, 1.3, 0.6, 1.3], [1.2, 0.7, 1.3, 0.9]]  # the Sobol points both runs drew


def _run(run_dir: Path, method: str, fitness: list[float], own_xi: list[list[float]], robots: int,
         init_level: int = 2) -> Path:
    run_dir.mkdir(parents=True)
    OmegaConf.save(OmegaConf.create({"env": {"num_envs": robots, "curriculum": {"max_init_level": init_level}},
                                     "runner": {"max_iterations": 100},
                                     "codesign": {"n_trials": 30}}), run_dir / "config.yaml")
    meta = {"task": "long_jump", "bounds": [0.6, 1.4], "method": method, "xi_names": NAMES}
    with TrialRecord(run_dir, meta) as rec:
        for i, (f, xi) in enumerate(zip(fitness, SHARED + own_xi)):
            src = "sobol" if i < len(SHARED) else "bo"
            rec.append({"type": "pending", "trial": i, "attempt": 0, "source": src, "xi": xi, "bo_s": 1.0})
            rec.append({"type": "trial", "trial": i, "attempt": 0, "source": src, "xi": xi, "status": "done",
                        "fitness": f, "stderr": 0.5, "finetune_s": 30.0 if method == "ours" else 0.0,
                        "iterations": 100 if method == "ours" else 0,
                        "evaluate_s": 5.0, "wall_s": 35.0, "eval": {"obstacles_cleared": 2.0 + f / 10,
                                                                    "fall_rate": 0.5}})
    return run_dir


def test_table_rows_and_paired_difference_at_the_shared_xi(tmp_path):
    ours = _run(tmp_path / "ours", "ours", [17.0, 18.0, 19.0, 21.0], [[1.4, 1.4, 1.4, 1.4]], robots=2048)
    online = _run(tmp_path / "online", "online_pcodp", [16.0, 16.5, 18.0, 15.0, 14.0],
                  [[0.6, 0.6, 0.6, 0.6], [1.4, 1.4, 1.4, 1.4]], robots=6144)
    runs = [tab3.load(ours), tab3.load(online)]
    text = tab3.render(runs, decimals=6)
    assert "| long_jump | ours | 2048 robots x 100 it, from levels 0-2 | 4 of 30 | (1.40, 1.40, 1.40, 1.40) | **21.00 ± 0.50** |" in text
    assert "| long_jump | online_pcodp | — | 5 of 30 | (1.20, 0.70, 1.30, 0.90) | **18.00 ± 0.50** |" in text
    # pairs: the three Sobol points (+1.0, +1.5, +1.0) and the 1.4⁴ design both runs proposed (21 − 14 = +7)
    p = tab3.paired(runs[0], runs[1], decimals=6)
    assert p["n"] == 4 and abs(p["mean"] - 2.625) < 1e-9 and p["min"] == 1.0 and p["max"] == 7.0
    assert "| long_jump | ours (2048 robots x 100 it, from levels 0-2) − online_pcodp | 4 | +2.62 ±" in text


def test_two_runs_of_one_method_are_told_apart_by_their_fine_tune(tmp_path):
    """Two `ours` runs whose fine-tunes start their curriculum differently: the pair names both settings."""
    low = _run(tmp_path / "low", "ours", [17.0, 18.0, 19.0], [], robots=6144)
    wide = _run(tmp_path / "wide", "ours", [16.0, 17.5, 19.5], [], robots=6144, init_level=9)
    text = tab3.render([tab3.load(low), tab3.load(wide)], decimals=6)
    assert ("| long_jump | ours (6144 robots x 100 it, from levels 0-2) − ours (6144 robots x 100 it, from levels 0-9) "
            "| 3 | +0.33 ±") in text


def test_cli_writes_the_table_and_the_plot(tmp_path):
    ours = _run(tmp_path / "ours", "ours", [17.0, 18.0, 19.0], [], robots=2048)
    out = tmp_path / "out"
    assert tab3.main([str(ours), "--out-dir", str(out)]) == 0
    assert "| long_jump | ours |" in (out / "table.md").read_text()
    assert (out / "best_so_far.png").read_bytes().startswith(b"\x89PNG")
    assert tab3.main([str(tmp_path / "missing")]) == 2
