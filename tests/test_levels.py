"""codesign.experiments.levels on synthetic progress.jsonl files: 2 arms x 2 seeds with known values."""

from __future__ import annotations

import gzip
import json
import math

import pytest

from codesign.experiments import levels
from codesign.experiments.common import load_settings

TYPES = ["gap", "platform", "hurdle", "step"]


def _run(path, offset: float, iterations: int):
    """Level of type k = k + it/100 + offset, parked 0.1 (1 + offset), reward it/10 + 10 offset; iteration 190 is
    logged twice (a killed run logged it, its resume again) and only the last row counts."""
    path.mkdir(parents=True)
    row = lambda it, o: {"it": it, "mean_reward": it / 10 + 10 * o, "episode/parked": 0.1 * (1 + o),  # noqa: E731
                         **{f"episode/level/{t}": k + it / 100 + o for k, t in enumerate(TYPES)}}
    lines = [row(it, offset) for it in range(iterations)]
    lines.insert(190, row(190, 100.0))  # before the real one, as a resume appends it
    (path / "progress.jsonl").write_text("".join(json.dumps(r) + "\n" for r in lines))
    return path


@pytest.fixture
def runs(tmp_path):
    # arm A: offsets 0 and 1, both 400 iterations; arm B: offsets 2 and 4, the second stopped after 300
    return [_run(tmp_path / "a0", 0, 400), _run(tmp_path / "a1", 1, 400),
            _run(tmp_path / "b0", 2, 400), _run(tmp_path / "b1", 4, 300)]


def test_the_table_pools_seeds_at_each_mark(runs, tmp_path, capsys):
    out, csv = tmp_path / "t.md", tmp_path / "t.csv"
    assert levels.main([*map(str, runs), "--labels", "A", "A", "B", "B", "--at", "200", "400", "600",
                        "--window", "21", "--out", str(out), "--csv", str(csv)]) == 0
    printed = capsys.readouterr().out
    lines = {tuple(c.strip() for c in ln.strip("|").split("|")[:3]): [c.strip() for c in ln.strip("|").split("|")]
             for ln in out.read_text().splitlines() if ln.startswith("| ") and not ln.startswith("| arm")}
    assert out.read_text() in printed
    pw = float(load_settings("ablate")["parked_weight"])
    # mark 200: iterations 179..199, mean it/100 = 1.89; arm A's seeds are 1 apart -> standard error 0.5
    a = lines[("A", "2", "200")]
    assert a[3:7] == ["2.39 ± 0.50", "3.39 ± 0.50", "4.39 ± 0.50", "5.39 ± 0.50"]
    assert a[7] == "15.0 ± 5.0"              # parked 0.1 and 0.2
    assert a[8] == "23.90 ± 5.00"            # reward 18.9 and 28.9
    scores = [1.5 + 1.89 + o - pw * 0.1 * (1 + o) for o in (0, 1)]
    se = abs(scores[1] - scores[0]) / 2
    assert a[9] == f"{sum(scores) / 2:.2f} ± {se:.2f}"
    assert lines[("B", "2", "200")][3] == "4.89 ± 1.00"   # offsets 2 and 4
    # mark 400: B's second seed stopped at 300, the other one alone has no ±
    b = lines[("B", "1 of 2", "400")]
    assert b[3] == "5.89" and b[7] == "30.0"
    assert lines[("A", "2", "400")][3] == "4.39 ± 0.50"
    # mark 600: nobody got there
    for arm in "AB":
        assert lines[(arm, "0 of 2", "600")][3:] == [levels.DASH] * 7
    rows = csv.read_text().splitlines()
    assert rows[0].startswith("arm,seeds,runs,iteration,gap,gap_se,")
    first = rows[1].split(",")
    assert first[:4] == ["A", "2", "2", "200"] and math.isclose(float(first[4]), 2.39)
    assert math.isclose(float(first[5]), 0.5)


def test_one_label_per_run_and_a_progress_log_each(runs, tmp_path):
    with pytest.raises(SystemExit, match="4 run dirs but 3 labels"):
        levels.main([*map(str, runs), "--labels", "A", "A", "B"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit, match="no progress.jsonl in .*empty"):
        levels.main([str(runs[0]), str(tmp_path / "empty"), "--labels", "A", "B"])


def test_an_archived_run_is_read_from_its_gzipped_progress_log(runs, tmp_path, capsys):
    """Records (docs/records) and shipped checkpoints keep progress.jsonl.gz: the same table as the plain log."""
    plain = runs[0]
    packed = tmp_path / "packed"
    packed.mkdir()
    (packed / "progress.jsonl.gz").write_bytes(gzip.compress((plain / "progress.jsonl").read_bytes()))
    assert levels.main([str(plain), "--labels", "A", "--at", "200"]) == 0
    want = capsys.readouterr().out
    assert levels.main([str(packed), "--labels", "A", "--at", "200"]) == 0
    assert capsys.readouterr().out == want and "| A | 1 | 200 | 1.90 |" in want  # gap: 0 + 0.01 x mean(180..199)
