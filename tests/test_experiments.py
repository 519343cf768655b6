"""Section III experiments: statistics, curve CSV/plots on synthetic inputs, then one tiny real DR comparison and
jump ladder on CPU (experiment=smoke, 4 robots) with a 2-iteration smoke-pretrained policy."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps
from torch.utils.tensorboard import SummaryWriter

from codesign.experiments import checkpoint_returns, curves, dr_comparison, jump_ladder
from codesign.experiments import common as C
from codesign.experiments import stats as S
from envs import terrain as T
from envs.errors import UserError
from parkour import api
from parkour.checkpoints import list_checkpoints
from parkour.course import course_config
from parkour.runlog import break_at_gaps, moving_average, read_curve

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# ----------------------------------------------------------------------------------------------------- statistics
def test_mean_stderr_and_welch_match_textbook_formulas():
    rng = np.random.default_rng(3)
    a, b = rng.normal(15.6, 6.7, 100), rng.normal(9.9, 3.7, 80)
    m, se = S.mean_stderr(a)
    assert m == pytest.approx(a.sum() / 100)
    assert se == pytest.approx(math.sqrt(((a - m) ** 2).sum() / 99) / 10)
    # Welch by hand: t = (ma - mb) / sqrt(va/na + vb/nb), Welch-Satterthwaite dof, two-sided p
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    t = (a.mean() - b.mean()) / math.sqrt(va + vb)
    dof = (va + vb) ** 2 / (va ** 2 / (a.size - 1) + vb ** 2 / (b.size - 1))
    p = 2 * sps.t.sf(abs(t), dof)
    got_t, got_p = S.welch_t(a, b)
    assert got_t == pytest.approx(t, rel=1e-10) and got_p == pytest.approx(p, rel=1e-8)
    ref = sps.ttest_ind(a, b, equal_var=False)
    assert (got_t, got_p) == pytest.approx((ref.statistic, ref.pvalue))
    assert S.welch_t(a, b)[1] < S.welch_t(a, a + rng.normal(0, 0.01, a.size))[1]  # a real difference is significant
    # non-finite values (a failed evaluation) are dropped; too few values -> nan
    assert S.mean_stderr([1.0, np.nan, 3.0]) == pytest.approx((2.0, 1.0))
    assert all(math.isnan(v) for v in S.welch_t([1.0], [2.0, 3.0]))


def test_paired_t_matches_scipy_and_drops_missing_pairs():
    rng = np.random.default_rng(0)
    base = rng.normal(10, 3, 50)  # per-morphology difficulty, shared by both policies
    a, b = base + 1.0 + rng.normal(0, 0.5, 50), base + rng.normal(0, 0.5, 50)
    ref = sps.ttest_rel(a, b)
    assert S.paired_t(a, b) == pytest.approx((ref.statistic, ref.pvalue))
    # same morphologies: pairing removes the shared difficulty, so it is far more sensitive than Welch here
    assert S.paired_t(a, b)[1] < S.welch_t(a, b)[1]
    a2 = a.copy()
    a2[7] = np.nan
    keep = np.arange(50) != 7
    assert S.paired_t(a2, b) == pytest.approx(tuple(sps.ttest_rel(a[keep], b[keep])))
    assert all(math.isnan(v) for v in S.paired_t(a, a))


def test_curve_statistics():
    assert S.last_k_mean([np.nan, 1, 2, 3, 4], 2) == 3.5
    assert S.last_k_mean([1, 2], 100) == 1.5
    assert S.pct_gap(10.288, 10.0) == pytest.approx(2.88)
    assert S.pct_gap(9.8, 10.0) == pytest.approx(-2.0)
    assert math.isnan(S.pct_gap(1.0, 0.0))
    assert np.allclose(moving_average([1, 2, 3, 4], 2), [1, 1.5, 2.5, 3.5])
    assert np.allclose(moving_average([1, 2, 3], 1), [1, 2, 3])
    # r = 10 (1 - exp(-it / tau)) reaches 95 % of the way from r(0) = 0 to F at it = -tau ln(1 - 0.95 F / 10)
    its = np.arange(3000)
    for tau in (30.0, 600.0):
        r = 10 * (1 - np.exp(-its / tau))
        final = S.last_k_mean(r, 100)
        got = S.convergence_iteration(its, r, final, 0.95, 1)
        assert got == math.ceil(-tau * math.log(1 - 0.95 * final / 10))
    assert S.convergence_iteration(its, np.zeros(3000), 0.0, 0.95, 5) == 0
    # a decreasing curve (a loss) converges downwards
    assert S.convergence_iteration(its, 10 * np.exp(-its / 50.0), 0.0, 0.95, 1) == pytest.approx(50 * math.log(20),
                                                                                                  abs=1)


def test_ladder_rates_counts_attempts_per_rung():
    # 5 episodes on tiles with 3 obstacles; the top of the ladder is capped (0.9 repeated)
    vals = np.array([[0.1, 0.2, 0.3],
                     [0.1, 0.2, 0.3],
                     [0.1, 0.2, 0.3],
                     [0.7, 0.9, 0.9],
                     [0.0, 0.0, 0.0]])                  # another tile type: no rung
    cleared = np.array([3, 1, 2, 1, 0])
    fell = np.array([False, True, False, True, True])  # ep 2 timed out after clearing two obstacles
    rows = {r["value"]: r for r in S.ladder_rates(vals, cleared, fell)}
    assert sorted(rows) == [0.1, 0.2, 0.3, 0.7, 0.9]
    assert (rows[0.1]["tiles"], rows[0.1]["reached"], rows[0.1]["cleared"]) == (3, 3, 3)
    assert (rows[0.2]["reached"], rows[0.2]["cleared"]) == (3, 2)           # ep 1 fell at 0.2
    assert (rows[0.3]["reached"], rows[0.3]["cleared"]) == (1, 1)           # ep 2's time-out is no attempt
    assert rows[0.3]["rate"] == 1.0 and rows[0.3]["rate_tile"] == pytest.approx(1 / 3)
    assert (rows[0.9]["tiles"], rows[0.9]["reached"], rows[0.9]["cleared"]) == (1, 1, 0)  # 2nd copy never reached
    strict = {r["value"]: r for r in S.ladder_rates(vals, cleared, fell, timeout_is_failure=True)}
    assert (strict[0.3]["reached"], strict[0.3]["rate"]) == (2, 0.5)
    assert (rows[0.2]["fell"], rows[0.3]["timed_out"], rows[0.3]["parked"]) == (1, 1, 0)
    parked = {r["value"]: r for r in S.ladder_rates(vals, cleared, fell, True, parked=np.array([0, 0, 1, 0, 0]))}
    assert (parked[0.3]["parked"], parked[0.3]["timed_out"], parked[0.3]["reached"]) == (1, 0, 2)
    ladder = S.ladder_rates(vals, cleared, fell)
    assert S.best_cleared(ladder, 0.8, 1) == 0.7          # 0.7: 1/1; 0.9: 0/1
    assert S.best_cleared(ladder, 0.8, 2) == 0.1          # 0.2 is 2/3 < 80 %; 0.3 and 0.7 have too few attempts
    assert S.best_cleared(ladder, 0.6, 2) == 0.2
    assert S.best_cleared(ladder, 0.8, 2, key="rate_tile") == 0.1
    assert S.best_cleared([], 0.8, 1) == 0.0
    with pytest.raises(ValueError):
        S.ladder_rates(vals, cleared[:3], fell)


def test_ladder_rates_counts_every_copy_of_a_repeated_value():
    # widths are whole grid cells, so a tile repeats them: a fall at the second 0.2 m gap is a failed attempt at 0.2
    vals = np.array([[0.1, 0.2, 0.2, 0.3],
                     [0.1, 0.2, 0.2, 0.3],
                     [0.1, 0.2, 0.2, 0.3]])
    cleared = np.array([2, 4, 3])
    fell = np.array([True, False, True])
    rows = {r["value"]: r for r in S.ladder_rates(vals, cleared, fell)}
    assert (rows[0.2]["tiles"], rows[0.2]["reached"], rows[0.2]["cleared"]) == (3, 6, 5)
    assert rows[0.2]["rate"] == pytest.approx(5 / 6)
    assert rows[0.2]["rate_tile"] == pytest.approx(2 / 3)     # ep 0 fell at the second copy
    assert (rows[0.3]["reached"], rows[0.3]["cleared"]) == (2, 1)


def test_dr_summary_and_table_on_synthetic_fitness():
    rng = np.random.default_rng(1)
    fit = {"spatial": rng.normal(15.58, 6.7, 100), "temporal": rng.normal(3.51, 3.0, 100),
           "none": rng.normal(9.91, 3.7, 100)}
    labels = list(fit)
    summ = dr_comparison.summarize(labels, fit)
    for lab in ("temporal", "none"):
        ref = sps.ttest_ind(fit["spatial"], fit[lab], equal_var=False)
        assert (summ[lab]["welch_t"], summ[lab]["welch_p"]) == pytest.approx((ref.statistic, ref.pvalue))
        assert summ[lab]["welch_p"] < 0.05
    assert "welch_p" not in summ["spatial"]
    meta = {"num_envs": 256, "task": "parkour", "num_morphologies": 100, "bounds": [0.6, 1.4], "xi_seed": 0,
            "alpha": 0.05}
    md = dr_comparison.markdown_table(labels, summ, meta, "Table II")
    assert md.startswith("**Table II**")
    m, se = S.mean_stderr(fit["spatial"])
    assert f"| Mean value ± SE | {m:.2f} ± {se:.2f} |" in md
    assert C.fmt_p(summ["none"]["welch_p"]) in md and "| morphologies | 100 | 100 | 100 |" in md
    assert C.fmt_p(4.42e-5) == "4.42×10^-5" and C.fmt_p(0.5) == "0.500" and C.fmt_p(float("nan")) == "n/a"


def test_dr_seeds_of_one_policy_are_pooled_per_xi_and_their_means_compared():
    rng = np.random.default_rng(2)
    base = rng.normal(10.0, 2.0, 50)   # what a ξ is worth, whoever walks it
    runs = {("spatial", 1): base + 3.0 + rng.normal(0, 0.5, 50), ("spatial", 2): base + 2.0 + rng.normal(0, 0.5, 50),
            ("none", 1): base + rng.normal(0, 0.5, 50), ("none", 2): base + 0.5 + rng.normal(0, 0.5, 50),
            ("temporal", 1): base - 4.0 + rng.normal(0, 0.5, 50)}
    labels, fit, seed_means = dr_comparison.pool_seeds([k[0] for k in runs], list(runs.values()))
    assert labels == ["spatial", "none", "temporal"]
    assert np.allclose(fit["spatial"], (runs["spatial", 1] + runs["spatial", 2]) / 2)
    assert np.array_equal(fit["temporal"], runs["temporal", 1])
    assert seed_means["none"] == pytest.approx([runs["none", 1].mean(), runs["none", 2].mean()])
    summ = dr_comparison.summarize(labels, fit, seed_means)
    ref = sps.ttest_ind(seed_means["spatial"], seed_means["none"], equal_var=False)
    assert (summ["none"]["seed_welch_t"], summ["none"]["seed_welch_p"]) == pytest.approx((ref.statistic, ref.pvalue))
    assert summ["none"]["paired_p"] == pytest.approx(sps.ttest_rel(fit["spatial"], fit["none"]).pvalue)
    assert "seed_welch_p" not in summ["temporal"]          # one seed: no test over seed means
    assert summ["spatial"]["seeds"] == 2 and summ["temporal"]["seeds"] == 1
    meta = {"num_envs": 10, "task": "long_jump", "num_morphologies": 50, "bounds": [0.6, 1.4], "xi_seed": 0,
            "alpha": 0.05}
    md = dr_comparison.markdown_table(labels, summ, meta, "Table II")
    assert "| seeds | 2 | 2 | 1 |" in md and "per ξ the mean over its seeds" in md
    assert f"| P-value vs spatial (Welch over the seed means) | — | {C.fmt_p(ref.pvalue)} | — |" in md
    assert "seeds" not in dr_comparison.markdown_table(labels, dr_comparison.summarize(labels, fit), meta, "T")
    cks = [("spatial", "a.pt"), ("spatial", "b.pt"), ("none", "c.pt")]
    assert [dr_comparison._column(cks, i) for i in range(3)] == ["spatial_1", "spatial_2", "none"]
    assert C.parse_labelled(["s=a.pt", "s=b.pt"], repeats=True) == [("s", "a.pt"), ("s", "b.pt")]
    with pytest.raises(SystemExit, match="twice"):
        C.parse_labelled(["s=a.pt", "s=a.pt"], repeats=True)
    with pytest.raises(SystemExit, match="distinct"):
        C.parse_labelled(["s=a.pt", "s=b.pt"])


# ---------------------------------------------------------------------------------------------------------- curves
def _fake_run(d: Path, rewards, none_first: int = 2, resumed_at: int | None = None) -> None:
    d.mkdir(parents=True)
    lines = []
    for it, r in enumerate(rewards):
        lines.append(json.dumps({"it": it, "mean_reward": None if it < none_first else float(r), "collect_s": 0.1}))
    if resumed_at is not None:  # a resumed run re-logs an iteration: the later row wins
        lines.append(json.dumps({"it": resumed_at, "mean_reward": 123.0}))
    (d / "progress.jsonl").write_text("\n".join(lines) + '\n{"it": 9999, "mean_rew')  # last line cut by a kill


def test_curves_cli_from_progress_jsonl(tmp_path, capsys):
    its = np.arange(300)
    ft = 10.2 * (1 - np.exp(-its / 20.0))
    std = 10.0 * (1 - np.exp(-its / 120.0))
    _fake_run(tmp_path / "ft", ft)
    _fake_run(tmp_path / "std", std, resumed_at=150)
    out = tmp_path / "fig5.png"
    assert curves.main([str(tmp_path / "ft"), str(tmp_path / "std"), "--labels", "finetune", "standard",
                        "--out", str(out), "--pair", "finetune:standard", "--last-k", "100", "--smooth", "5"]) == 0
    assert out.read_bytes()[:8] == PNG_MAGIC
    text = capsys.readouterr().out
    rows = list(csv.DictReader(open(out.with_suffix(".csv"))))
    run = {r["label"]: r for r in rows if r["kind"] == "run"}
    std_v = std.copy()
    std_v[150] = 123.0
    assert float(run["finetune"]["last_k_mean"]) == pytest.approx(ft[-100:].mean())
    assert float(run["standard"]["last_k_mean"]) == pytest.approx(std_v[-100:].mean())
    assert int(run["finetune"]["points"]) == 298 and int(run["finetune"]["iterations"]) == 300
    assert int(run["finetune"]["converged_at"]) < int(run["standard"]["converged_at"])  # fine-tuning is faster
    assert float(run["finetune"]["train_s"]) == pytest.approx(0.1 * 300)  # collect_s per iteration, none repeated
    gap = [r for r in rows if r["kind"] == "gap"][0]
    want = 100 * (ft[-100:].mean() - std_v[-100:].mean()) / std_v[-100:].mean()
    assert (gap["label"], gap["reference"]) == ("finetune", "standard")
    assert float(gap["gap_pct"]) == pytest.approx(want)
    assert f"gap {want:.2f} %" in text
    with pytest.raises(SystemExit):
        curves.main([str(tmp_path / "ft"), "--labels", "a", "b"])
    with pytest.raises(SystemExit):
        curves.main([str(tmp_path / "ft"), str(tmp_path / "std"), "--pair", "ft:nope"])


def test_curves_tensorboard_fallback_and_scalar_export(tmp_path, capsys):
    run = tmp_path / "tb_only"
    w = SummaryWriter(str(run))
    for it in range(40):
        w.add_scalar("Training/mean_reward", 0.5 * it, it)
        if it % 2 == 0:
            w.add_scalar("Loss/value", 1.0 / (it + 1), it)
        w.add_scalar("Training/mean_reward/time", 0.5 * it, 3 * it)  # rsl-rl: against elapsed seconds
    w.close()
    its, v, src = read_curve(run, "mean_reward", "Training/mean_reward")
    assert src == "tensorboard" and its.tolist() == list(range(40)) and np.allclose(v, 0.5 * its)
    export = tmp_path / "csv"
    assert curves.main([str(run), "--labels", "tb run", "--export-csv", str(export), "--last-k", "10"]) == 0
    assert f"= {0.5 * np.arange(30, 40).mean():.4f}" in capsys.readouterr().out
    rows = list(csv.DictReader(open(export / "tb_run.scalars.csv")))
    assert len(rows) == 40 and set(rows[0]) == {"step", "wall_time", "Loss/value", "Training/mean_reward"}
    assert float(rows[3]["Training/mean_reward"]) == 1.5 and rows[3]["Loss/value"] == ""
    assert float(rows[4]["Loss/value"]) == pytest.approx(0.2)
    by_s = list(csv.DictReader(open(export / "tb_run.scalars.time.csv")))
    assert [int(r["seconds"]) for r in by_s] == list(range(0, 120, 3))
    with pytest.raises(SystemExit, match="no tag"):
        read_curve(run, "mean_reward", "Train/nope")


# ---------------------------------------------------------------------------------------------- tiny real runs
SMOKE = ["experiment=smoke"]


@pytest.fixture(scope="module")
def smoke_policies(tmp_path_factory):
    """The first and last checkpoints of a smoke pre-training (2 iterations, one checkpoint each): two policies."""
    run = tmp_path_factory.mktemp("exp") / "pretrain"
    api.pretrain(api.load_config("pretrain", SMOKE + ["runner.save_interval=1"]), run)
    ckpts = list_checkpoints(run)
    assert len(ckpts) >= 2, ckpts
    return ckpts[0], ckpts[-1]


def test_dr_comparison_real_run_is_paired_and_resumable(smoke_policies, tmp_path):
    p0, p1 = smoke_policies
    settings = C.load_settings("dr_comparison")
    # "again" (the same policy as "spatial") is evaluated after "none" has moved the reused env's curriculum and
    # random generator: identical fitness shows every (policy, ξ) starts from the same env state
    cks = [("spatial", str(p1)), ("none", str(p0)), ("again", str(p1))]
    out = tmp_path / "drc"
    res = dr_comparison.run(cks, 2, SMOKE, out, 0, settings, log=lambda *_: None)
    f = {k: np.asarray(v) for k, v in res["fitness"].items()}
    assert np.all(np.isfinite(f["spatial"])) and f["spatial"].shape == (2,)
    assert np.array_equal(f["again"], f["spatial"])
    assert not np.array_equal(f["none"], f["spatial"])
    xi = np.asarray(res["xi"])
    assert np.allclose(xi, C.sample_xi(2, (0.6, 1.4), 0)) and np.all((xi >= 0.6) & (xi <= 1.4))
    ref = sps.ttest_ind(f["spatial"], f["none"], equal_var=False)
    assert res["summary"]["none"]["welch_p"] == pytest.approx(ref.pvalue)
    assert (out / "table.md").read_text().count("|") > 10
    lines = (out / "evals.jsonl").read_text().splitlines()
    assert len(lines) == 6 and json.loads(lines[0])["episodes"] == 4
    rows = list(csv.DictReader(open(out / "per_morphology.csv")))
    assert float(rows[1]["none_fitness"]) == pytest.approx(f["none"][1])
    json.loads((out / "results.json").read_text())  # strict JSON (NaN -> null)
    # rerun: nothing is evaluated again, same numbers
    again = dr_comparison.run(cks, 2, SMOKE, out, 0, settings, log=lambda *_: None)
    assert all(t["evaluated"] == 0 for t in again["timing"].values())
    assert again["fitness"] == res["fitness"]
    with pytest.raises(SystemExit, match="another --out-dir"):
        dr_comparison.run(cks, 2, SMOKE + ["env.num_envs=2"], out, 0, settings, log=lambda *_: None)


def test_many_morphologies_in_one_simulation(smoke_policies, tmp_path):
    """evaluate_many: robot j has ξ_{j // k} on course level j % rows, so with k = rows every ξ runs every level;
    dr_comparison's batched mode keeps one record per ξ and refuses to mix with one-evaluation-per-ξ results."""
    _, p1 = smoke_policies
    cfg = api.load_config("evaluate", SMOKE)
    rows = int(cfg.env.terrain.num_rows)
    xis = [[0.6, 0.6, 0.6, 0.6], [1.0, 1.0, 1.0, 1.0], [1.4, 1.4, 1.4, 1.4]]
    ev = api.evaluate_many(cfg, xis, str(p1))
    assert ev["robots_per_xi"] == rows and ev["num_envs"] == 3 * rows
    assert ev["levels"] == [list(range(rows))] * 3
    assert len(ev["fitness"]) == 3 and np.all(np.isfinite(ev["fitness"])) and np.all(np.isfinite(ev["stderr"]))
    assert np.allclose(ev["robot_xi"], np.repeat(xis, rows, axis=0))  # the simulated legs, robot by robot
    with pytest.raises(UserError, match="two robots"):
        api.evaluate_many(cfg, xis, str(p1), robots_per_xi=1)

    settings = C.load_settings("dr_comparison")
    # "b" has two seeds, the second of them the policy "a": pooled per ξ, each seed also kept on its own
    cks = [("a", str(p1)), ("b", str(smoke_policies[0])), ("b", str(p1))]
    out = tmp_path / "batched"
    res = dr_comparison.run(cks, 3, SMOKE, out, 0, settings, log=lambda *_: None, robots_per_xi=2)
    lines = [json.loads(x) for x in (out / "evals.jsonl").read_text().splitlines()]
    assert len(lines) == 9 and all(r["episodes"] == 2 for r in lines)
    assert np.all(np.isfinite(res["fitness"]["a"])) and "welch_p" in res["summary"]["b"]
    per_run = res["fitness_per_run"]
    assert per_run["b_2"] == res["fitness"]["a"]               # same policy, same ξ, same course: same fitness
    assert np.allclose(res["fitness"]["b"], (np.asarray(per_run["b_1"]) + per_run["b_2"]) / 2)
    assert res["summary"]["b"]["seeds"] == 2 and "seed_welch_p" not in res["summary"]["b"]  # "a": one seed
    assert "b_2_fitness" in open(out / "per_morphology.csv").readline()
    again = dr_comparison.run(cks, 3, SMOKE, out, 0, settings, log=lambda *_: None, robots_per_xi=2)
    assert all(t["evaluated"] == 0 for t in again["timing"].values()) and again["fitness"] == res["fitness"]
    with pytest.raises(SystemExit, match="another --out-dir"):
        dr_comparison.run(cks, 3, SMOKE, out, 0, settings, log=lambda *_: None)


def test_jump_ladder_real_run_reads_the_terrain_ladder(smoke_policies, tmp_path):
    _, p1 = smoke_policies
    settings = C.load_settings("jump_ladder")
    out = tmp_path / "jl"
    doc = jump_ladder.run(str(p1), np.array([[1.0, 1.0, 1.0, 1.0]]), 4, SMOKE, out, settings,
                          tasks={"high_jump": "platform"}, log=lambda *_: None)
    r = doc["results"]["high_jump"][0]
    # the rungs are exactly the platform heights of the smoke terrain's fitness course (2 levels x 2 obstacles,
    # ladder, capped)
    cfg = course_config(api.load_config("evaluate", SMOKE + ["task=high_jump"]))
    ter = T.generate(cfg.env.terrain, cfg.task.terrain)
    assert [g["value"] for g in r["rungs"]] == sorted(set(np.round(ter.obstacle_value.ravel(), 3).tolist()))
    # curriculum off, 4 robots: ids % rows levels x 2 columns -> every tile once, so every rung on 2 tiles
    assert all(g["tiles"] == 2 and 0 <= g["cleared"] <= g["reached"] <= 2 for g in r["rungs"])
    assert r["attempts"] == 4 and r["episodes"] == 4 and r["best"] in [0.0] + [g["value"] for g in r["rungs"]]
    assert "| [1.00, 1.00, 1.00, 1.00] |" in (out / "ladder.md").read_text()
    assert len(list(csv.DictReader(open(out / "rungs.csv")))) == len(r["rungs"])


def test_checkpoint_returns_converged_at():
    cr = checkpoint_returns
    se = [0.5, 0.5, 0.5, 0.5]
    # within 2 x 0.71 of the last from iteration 100 on
    assert cr.converged_at([0, 50, 100, 400], [10.0, 17.0, 19.6, 20.0], se, 2.0) == 100
    # 50 is close to the last but 100 is not: converged only from 400 (it must stay close)
    assert cr.converged_at([0, 50, 100, 400], [10.0, 19.9, 17.0, 20.0], se, 2.0) == 400
    assert cr.converged_at([0, 50, 100, 400], [19.5, 19.9, 20.3, 20.0], se, 2.0) == 0
    assert cr.converged_at([7], [1.0], [0.1], 2.0) == 7


def test_checkpoint_returns_real_run(smoke_policies, tmp_path):
    """Every checkpoint of a run on its own fixed morphology, the start as iteration 0, one env restored before each
    evaluation (two labels of one run score the same), a rerun evaluates nothing again."""
    p0, p1 = smoke_policies
    run = p1.parent
    out = tmp_path / "cr"
    assert checkpoint_returns.main(["--run", f"a={run}", "--run", f"b={run}", "--start", f"a={p0}",
                                    "--xi", "1", "1", "1", "1", "--pair", "a:b", "--out-dir", str(out), *SMOKE]) == 0
    rows = list(csv.DictReader(open(out / "returns.csv")))
    a = [r for r in rows if r["run"] == "a"]
    b = [r for r in rows if r["run"] == "b"]
    its = [int(r["iteration"]) for r in b]
    assert its == sorted(its) and len(b) == len(list_checkpoints(run))
    assert [int(r["iteration"]) for r in a] == [0] + [i for i in its if i > 0]
    assert a[-1]["mean_return"] == b[-1]["mean_return"] and math.isfinite(float(a[-1]["mean_return"]))
    assert "gap 0.00 %" in (out / "summary.md").read_text()
    assert (out / "returns.png").read_bytes()[:8] == PNG_MAGIC
    n = len((out / "evals.jsonl").read_text().splitlines())
    assert n == len(a) + len(b)
    assert checkpoint_returns.main(["--run", f"a={run}", "--xi", "1", "1", "1", "1", "--out-dir", str(out),
                                    *SMOKE]) == 0
    assert len((out / "evals.jsonl").read_text().splitlines()) == n
    # a Spatial-DR run fixes no morphology: without --xi that is one error line, exit 2, nothing written
    assert checkpoint_returns.main(["--run", f"a={run}", "--out-dir", str(tmp_path / "none"), *SMOKE]) == 2
    assert not (tmp_path / "none").exists()
    assert checkpoint_returns.main(["--run", f"a={run}", "--start", "a=/missing.pt", "--xi", "1", "1", "1", "1",
                                    "--out-dir", str(tmp_path / "none"), *SMOKE]) == 2
    assert not (tmp_path / "none").exists()


def test_cli_argument_errors(tmp_path):
    assert C.parse_labelled(["spatial=/a/model_1.pt", "/b/run/model_2.pt"]) == [
        ("spatial", "/a/model_1.pt"), ("run/model_2.pt", "/b/run/model_2.pt")]
    with pytest.raises(SystemExit):
        C.parse_labelled(["a=/x.pt", "a=/y.pt"])
    with pytest.raises(SystemExit):
        C.parse_overrides(["device=cpu", "oops"])
    with pytest.raises(SystemExit):  # one policy is no comparison
        dr_comparison.main(["--checkpoint", "a=/x.pt"])
    assert dr_comparison.main(["--checkpoint", "a=/missing.pt", "--checkpoint", "b=/missing.pt",
                               "--out-dir", str(tmp_path / "o")]) == 2   # one-line error, exit 2
    assert not (tmp_path / "o").exists()


def test_plotted_curve_breaks_where_iterations_are_missing():
    # a log that lost iterations 3-5 (rows lost before they were copied back) must not be bridged by a line
    x, y = break_at_gaps([0, 1, 2, 6, 7], [1.0, 2.0, 3.0, 7.0, 8.0])
    assert np.isnan(x[3]) and np.isnan(y[3])
    assert np.array_equal(x[~np.isnan(x)], [0, 1, 2, 6, 7]) and np.array_equal(y[~np.isnan(y)], [1, 2, 3, 7, 8])
    x, y = break_at_gaps(np.arange(5), np.arange(5.0))
    assert not np.isnan(x).any() and len(y) == 5
