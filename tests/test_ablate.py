"""parkour.ablate: two real (smoke-sized) pre-training runs side by side, scored, the loser stopped."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from parkour import ablate
from parkour.checkpoints import list_checkpoints

ROOT = Path(__file__).resolve().parents[1]


def test_score_is_levels_minus_parked_over_the_common_window():
    rows = {"a": [{"it": i, "episode/level/gap": 2.0, "episode/level/step": 0.0, "episode/parked": 0.1}
                  for i in range(10)],
            "b": [{"it": i, "episode/level/gap": 1.0 + i, "episode/level/step": 1.0, "episode/parked": 0.0}
                  for i in range(4)]}
    s = ablate.score(rows, ["gap", "step"], 5.0, 2)
    assert s["a"]["scored"] == [2, 3] and s["b"]["scored"] == [2, 3]          # up to the slowest run's iteration 3
    assert s["a"]["score"] == 1.0 - 0.5
    assert s["b"]["score"] == (3.5 + 1.0) / 2


def test_two_recipes_side_by_side_the_loser_stopped(tmp_path):
    common = "experiment=smoke env.num_envs=4 runner.max_iterations=100000 torch_threads=1"
    r = subprocess.run([sys.executable, "-m", "parkour.ablate", "--out", str(tmp_path / "ab"), "--common", common,
                        "--variant", "ep", "", "--variant", "paper", "env/rewards=paper",
                        "--select-at-iteration", "3", "--stop-all-after-s", "30"], cwd=ROOT, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:] + r.stdout[-2000:]
    sel = json.loads((tmp_path / "ab" / "selection.json").read_text())
    assert set(sel["scores"]) == {"ep", "paper"} and sel["best"] in ("ep", "paper")
    loser = ({"ep", "paper"} - {sel["best"]}).pop()
    its = {n: int(list_checkpoints(tmp_path / "ab" / n)[-1].stem.split("_")[1]) + 1 for n in ("ep", "paper")}
    assert its[loser] >= 3 and its[sel["best"]] > its[loser] + 10       # the loser stopped at the selection
    assert "stopped every run" in r.stdout
    assert "score" in r.stdout
