"""The real BoTorch loop (SingleTaskGP + qLogNEI) on cheap known objectives injected as the fitness."""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest

from codesign.loop import CodesignLoop
from codesign.record import TrialRecord
from codesign.space import SearchSpace
from envs.errors import UserError
from tests.conf import fast_bo, loop_settings

OPT = np.array([0.8, 1.2, 1.1, 0.7])  # interior optimum, away from the Sobol points' typical spread
FAST_BO = fast_bo(num_restarts=6, raw_samples=128, mc_samples=128)


def bowl(xi):
    """Smooth objective with a single maximum at OPT (value 10); evaluation stderr reported like the real one."""
    return {"fitness": float(10.0 - 20.0 * np.sum((np.asarray(xi) - OPT) ** 2)), "stderr": 0.05}


def _meta(space, task="synthetic", method="ours"):
    return {"task": task, "bounds": space.bounds, "method": method, "xi_names": list(space.names)}


def _run(tmp_path, fitness, **kw):
    space = SearchSpace.from_bounds([0.6, 1.4], limits=[0.6, 1.4])
    settings = loop_settings(**{"n_trials": 12, "n_init": 5, "seed": 3, **kw})
    with TrialRecord(tmp_path, _meta(space)) as rec:
        CodesignLoop(rec, space, fitness, settings, FAST_BO, log=lambda s: None).run()
        return rec.finished(), rec.events


def test_bo_finds_the_optimum_region(tmp_path):
    fin, _ = _run(tmp_path, bowl)
    assert [t["trial"] for t in fin] == list(range(12))
    assert [t["source"] for t in fin] == ["sobol"] * 5 + ["bo"] * 7
    ys = np.array([t["fitness"] for t in fin])
    best = fin[int(np.argmax(ys))]
    # 7 random points would land within 0.15 of OPT with probability ~4 %; the GP + qLogNEI should get there.
    assert np.linalg.norm(np.asarray(best["xi"]) - OPT) < 0.15, best["xi"]
    assert best["source"] == "bo"
    assert ys[5:].max() > ys[:5].max() + 0.5  # BO improved on the initial design
    for t in fin:  # every ξ stays in the bounds and its unit-cube image is consistent
        assert all(0.6 <= v <= 1.4 for v in t["xi"])
        np.testing.assert_allclose(np.asarray(t["xi_unit"]) * 0.8 + 0.6, t["xi"], atol=1e-12)


def test_sobol_design_is_deterministic_in_seed(tmp_path):
    a, _ = _run(tmp_path / "a", bowl, n_trials=5)
    b, _ = _run(tmp_path / "b", bowl, n_trials=5)
    c, _ = _run(tmp_path / "c", bowl, n_trials=5, seed=4)
    assert [t["xi"] for t in a] == [t["xi"] for t in b]
    assert [t["xi"] for t in a] != [t["xi"] for t in c]


def test_failed_candidate_is_recorded_and_skipped(tmp_path):
    calls = []

    def flaky(xi, trial_dir):
        calls.append(trial_dir.name)
        if trial_dir.name == "0001":
            raise RuntimeError("simulated fine-tune crash")
        if trial_dir.name == "0006":
            return {"fitness": float("nan")}
        return bowl(xi)

    fin, events = _run(tmp_path, flaky, n_trials=8)
    status = {t["trial"]: t["status"] for t in fin}
    assert status == {i: ("failed" if i in (1, 6) else "done") for i in range(8)}
    assert "simulated fine-tune crash" in fin[1]["error"]
    assert "finite" in fin[6]["error"]
    assert calls == [f"{i:04d}" for i in range(8)]  # each trial ran once; the loop went on after the failures
    # the record is valid JSON throughout (NaN never written)
    for line in (tmp_path / "trials.jsonl").read_text().splitlines():
        json.loads(line)


def test_all_failing_keeps_sampling_sobol(tmp_path):
    def broken(xi):
        raise ValueError("always broken")

    fin, _ = _run(tmp_path, broken, n_trials=7)
    assert len(fin) == 7 and all(t["status"] == "failed" for t in fin)
    assert all(t["source"] == "sobol" for t in fin)  # no GP on zero observations
    assert len({tuple(t["xi"]) for t in fin}) == 7  # continues the Sobol sequence, no repeats


def test_q_batch_proposes_distinct_points_together(tmp_path):
    fin, events = _run(tmp_path, bowl, n_trials=8, n_init=2, q=3)
    assert len(fin) == 8
    # Every batch writes all its pending lines before the first of its results: rounds are [0,1], [2,3,4], [5,6,7].
    kinds = [(e["type"], e["trial"]) for e in events]
    for batch in ([0, 1], [2, 3, 4], [5, 6, 7]):
        first_result = kinds.index(("trial", batch[0]))
        assert all(kinds.index(("pending", t)) < first_result for t in batch)
    bo_pts = np.array([t["xi"] for t in fin[2:]])
    for batch in (bo_pts[:3], bo_pts[3:]):
        d = np.linalg.norm(batch[:, None] - batch[None], axis=-1)[np.triu_indices(3, 1)]
        assert d.min() > 1e-3  # qLogNEI spreads a batch, it does not propose the same point thrice


def test_batch_workers_run_side_by_side(tmp_path):
    spans, lock = [], threading.Lock()

    def slow(xi):
        t0 = time.perf_counter()
        time.sleep(0.4)
        with lock:
            spans.append((t0, time.perf_counter()))
        return bowl(xi)

    _run(tmp_path, slow, n_trials=2, n_init=2, q=2, workers=2)
    (a0, a1), (b0, b1) = sorted(spans)
    assert b0 < a1  # overlapping: the two candidates of the batch ran concurrently


def test_inferred_noise_when_stderr_missing(tmp_path):
    fin, _ = _run(tmp_path, lambda xi: {"fitness": bowl(xi)["fitness"]}, n_trials=7)
    assert all(t["status"] == "done" and t["stderr"] is None for t in fin)


def test_bad_settings_and_bounds():
    with pytest.raises(UserError, match="inverted"):
        SearchSpace.from_bounds([1.2, 0.8], limits=[0.6, 1.4])
    with pytest.raises(UserError, match="outside the template limits"):
        SearchSpace.from_bounds([0.5, 1.4], limits=[0.6, 1.4])
    with pytest.raises(UserError):
        loop_settings(n_trials=0, n_init=1, seed=0).check()


def test_failed_policy_worst_steers_away_from_crashing_region(tmp_path):
    """Fitness rises with ξ_0 but fine-tunes crash beyond 1.2: 'skip' keeps asking there, 'worst' learns not to."""
    def cliff(xi):
        if xi[0] > 1.2:
            raise RuntimeError("crash")
        return {"fitness": float(5 * xi[0] - np.sum((np.asarray(xi[1:]) - 1.0) ** 2)), "stderr": 0.05}

    space = SearchSpace.from_bounds([0.6, 1.4], limits=[0.6, 1.4])
    n_failed = {}
    for policy in ("skip", "worst"):
        with TrialRecord(tmp_path / policy, _meta(space)) as rec:
            fin = CodesignLoop(rec, space, cliff, loop_settings(n_trials=13, n_init=5, seed=0),
                               {**FAST_BO, "failed_policy": policy}, log=lambda s: None).run()
        n_failed[policy] = sum(t["status"] == "failed" for t in fin[5:])
    assert n_failed["worst"] <= 3 and n_failed["worst"] < n_failed["skip"], n_failed


def test_failure_streak_stops_the_run_and_resume_continues(tmp_path):
    def broken(xi):
        raise RuntimeError("checkpoint layout mismatch")

    space = SearchSpace.from_bounds([0.6, 1.4], limits=[0.6, 1.4])
    settings = loop_settings(n_trials=10, n_init=3, seed=1, max_consecutive_failures=3)
    with TrialRecord(tmp_path, _meta(space)) as rec:
        with pytest.raises(UserError, match="3 trials in a row failed.*layout mismatch"):
            CodesignLoop(rec, space, broken, settings, FAST_BO, log=lambda s: None).run()
        assert len(rec.finished()) == 3 and not rec.pending()
    with TrialRecord(tmp_path, _meta(space)) as rec:  # fixed: the run goes on from trial 3
        fin = CodesignLoop(rec, space, bowl, settings, FAST_BO, log=lambda s: None).run()
    assert [t["status"] for t in fin] == ["failed"] * 3 + ["done"] * 7


def test_retry_failed_reruns_only_the_failed_trials_with_their_own_xi(tmp_path):
    def flaky(xi):  # a crash for some ξ (e.g. a diverged simulation), fine once fixed
        if xi[0] > 1.0:
            raise RuntimeError("diverged")
        return bowl(xi)

    space = SearchSpace.from_bounds([0.6, 1.4], limits=[0.6, 1.4])
    with TrialRecord(tmp_path, _meta(space)) as rec:
        first = CodesignLoop(rec, space, flaky, loop_settings(n_trials=6, n_init=6, seed=2), FAST_BO,
                             log=lambda s: None).run()
    failed = {t["trial"]: t["xi"] for t in first if t["status"] == "failed"}
    assert failed and len(failed) < 6
    with TrialRecord(tmp_path, _meta(space)) as rec:  # a plain resume keeps them failed
        assert CodesignLoop(rec, space, bowl, loop_settings(n_trials=6, n_init=6, seed=2), FAST_BO,
                            log=lambda s: None).run() == first
    with TrialRecord(tmp_path, _meta(space)) as rec:
        fin = CodesignLoop(rec, space, bowl, loop_settings(n_trials=6, n_init=6, seed=2, retry_failed=True), FAST_BO,
                           log=lambda s: None).run()
    assert [t["status"] for t in fin] == ["done"] * 6
    for t in fin:
        if t["trial"] in failed:  # re-run on the same ξ, as a new attempt in its own dir
            assert t["xi"] == failed[t["trial"]] and t["attempt"] == 1 and t["trial_dir"].endswith("-retry1")
        else:
            assert t == next(f for f in first if f["trial"] == t["trial"])  # finished trials are never rerun
    with TrialRecord(tmp_path, _meta(space)) as rec:  # nothing left to retry
        assert CodesignLoop(rec, space, flaky, loop_settings(n_trials=6, n_init=6, seed=2, retry_failed=True),
                            FAST_BO, log=lambda s: None).run() == fin
