"""``python -m codesign.report RUN_DIR``: report.md + PNG plots from a co-design record (read-only on the record).

Plots: ``best_so_far.png`` (best fitness after each trial, every trial's fitness, failures marked) and
``xi_pairs.png`` (fitness against each of the six pairs of ξ coordinates; with enough trials the GP posterior mean on
the 2-D slice through the best ξ is drawn underneath, so one sees what the model believes, not only where it looked).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import itertools
import math
import sys
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from codesign.bo import posterior_mean
from codesign.record import finished_trials, load_run, pending_trials
from codesign.space import SearchSpace
from envs.config import compose
from envs.errors import UserError, one_line
from parkour.course import summary_line
from parkour.fileio import atomic_write_text


def _num(v, fmt=".4g") -> str:
    return "—" if v is None else format(float(v), fmt)


def _invocation_starts(events: list[dict]) -> list[bool]:
    """Per record line, whether it is the first of a resumed invocation: a ``resume`` line, or, before the record's
    first ``resume`` line (written by code that did not mark resumes yet), the restart of an attempt that has no
    final line, which only a resume does. A record resumed by both kinds of code has both kinds of start."""
    first_resume = next((i for i, e in enumerate(events) if e.get("type") == "resume"), len(events))
    finals = {(e["trial"], e.get("attempt", 0)) for e in events if e.get("type") == "trial"}
    return [e.get("type") == "resume" if i >= first_resume else
            (e.get("type") == "pending" and e.get("attempt", 0) > 0 and (e["trial"], e["attempt"] - 1) not in finals)
            for i, e in enumerate(events)]


def summarize(meta: dict, events: list[dict]) -> dict:
    fin = finished_trials(events)
    done = [t for t in fin if t["status"] == "done"]
    failed = [t for t in fin if t["status"] == "failed"]
    finals = [e for e in events if e.get("type") == "trial"]  # every attempt's timings count, retries too
    first_pending = {}
    for e in events:
        if e.get("type") == "pending" and e.get("attempt", 0) == 0:
            first_pending.setdefault(e["trial"], e)
    times = {
        "finetune_s": sum(float(e.get("finetune_s") or 0.0) for e in finals),
        "evaluate_s": sum(float(e.get("evaluate_s") or 0.0) for e in finals),
        "bo_s": sum(float(e.get("bo_s") or 0.0) for e in first_pending.values()),
        "trial_wall_s": sum(float(e.get("wall_s") or 0.0) for e in finals),
    }
    try:
        stamped = [(_dt.datetime.fromisoformat(e.get("time") or e.get("created")), start)
                   for e, start in zip([meta, *events], [False, *_invocation_starts(events)])
                   if e.get("time") or e.get("created")]
        ts = [t for t, _ in stamped]
        times["elapsed_s"] = (max(ts) - min(ts)).total_seconds() if ts else 0.0
        gaps = [(t - stamped[i - 1][0]).total_seconds() for i, (t, start) in enumerate(stamped) if i > 0 and start]
        times["invocations"] = 1 + len(gaps)
        times["running_s"] = times["elapsed_s"] - sum(gaps)
    except (TypeError, ValueError):
        times["elapsed_s"] = times["running_s"] = None
        times["invocations"] = None
    ranked = sorted(done, key=lambda t: -t["fitness"])
    return {"meta": meta, "finished": fin, "done": done, "failed": failed, "pending": pending_trials(events),
            "ranked": ranked, "best": ranked[0] if ranked else None, "times": times}


def _eval(trial: dict, key: str):
    """One of the evaluation's statistics of a trial line (under "eval", codesign.loop), or None."""
    return (trial.get("eval") or {}).get(key)


def _pct(v) -> str:
    return "—" if v is None else f"{100 * float(v):.0f} %"


def separation(a: dict, b: dict) -> float | None:
    """How many standard errors of their difference apart two trials' fitness values are (None without stderrs)."""
    sa, sb = a.get("stderr"), b.get("stderr")
    if sa is None or sb is None or (sa == 0 and sb == 0):
        return None
    return (a["fitness"] - b["fitness"]) / math.hypot(float(sa), float(sb))


# two designs' fitness values this many standard errors of their difference apart are called different
DISTINCT_SE = 2.0


def top_two_separation(summary: dict) -> float | None:
    """separation() of the two best finished trials of summarize()'s summary; None with fewer than two."""
    ranked = summary["ranked"]
    return separation(ranked[0], ranked[1]) if len(ranked) >= 2 else None


def fitness_section(summary: dict) -> list[str]:
    """What the fitness measured: the course, its reward against the policy's training reward, obstacles cleared
    and falls per trial, and whether the two best designs differ beyond the evaluation noise."""
    fit, done = summary["meta"].get("fitness"), summary["done"]
    lines = ["## What the fitness measured", ""]
    if fit is None:
        return lines + ["The record does not say (written by an earlier version).", ""]
    lines.append(f"- course: {summary_line(fit)}")
    rew = fit.get("reward") or {}
    if rew.get("as_trained") is None:
        lines.append("- reward: `env.rewards` of the run; the checkpoint has no config.yaml beside it to compare with")
    elif rew["as_trained"]:
        lines.append("- reward: the one the pretrained checkpoint was trained with (its config.yaml)")
    else:
        lines.append(f"- reward: **not** the one the pretrained checkpoint was trained with (differs in "
                     f"{', '.join(rew['differs'])}; its config.yaml)")
    if done:
        cleared = [v for t in done if (v := _eval(t, "obstacles_cleared")) is not None]
        falls = [v for t in done if (v := _eval(t, "fall_rate")) is not None]
        if cleared:
            lines.append(f"- obstacles cleared per robot: {min(cleared):.2f} to {max(cleared):.2f} over the "
                         f"{len(done)} trials (mean {np.mean(cleared):.2f})"
                         + (f"; falls {_pct(min(falls))} to {_pct(max(falls))}" if falls else ""))
        if cleared and max(cleared) == 0.0:
            lines.append("- **no robot of any trial cleared an obstacle: the ranking is of walking on the run-up, "
                         "a pipeline check rather than a co-design**")
    ranked = summary["ranked"]
    if len(ranked) >= 2:
        z = top_two_separation(summary)
        if z is None:
            lines.append("- best against second best: no standard errors recorded")
        else:
            verdict = ("beyond the evaluation noise" if z > DISTINCT_SE
                       else f"**within the evaluation noise** (< {DISTINCT_SE:g} SE)")
            lines.append(f"- best against second best: {ranked[0]['fitness'] - ranked[1]['fitness']:.3g} apart, "
                         f"{z:.2f} standard errors: {verdict}")
    return lines + [""]


def hms(s) -> str:
    if s is None:
        return "—"
    s = float(s)
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{int(h)} h {int(m)} min {sec:.0f} s" if h else (f"{int(m)} min {sec:.1f} s" if m else f"{sec:.1f} s")


def plot_best_so_far(summary: dict, path: Path) -> None:
    import matplotlib  # about 0.7 s to import: only the plots need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    fin = summary["finished"]
    ids = [t["trial"] for t in fin if t["status"] == "done"]
    ys = [t["fitness"] for t in fin if t["status"] == "done"]
    if ids:
        order = np.argsort(ids)
        ids_s, ys_s = np.asarray(ids)[order], np.asarray(ys)[order]
        ax.step(ids_s, np.maximum.accumulate(ys_s), where="post", color="C0", lw=2, label="best so far")
        sob = [t for t in fin if t["status"] == "done" and t["source"] == "sobol"]
        bo_ = [t for t in fin if t["status"] == "done" and t["source"] != "sobol"]
        for group, style, lab in ((sob, dict(marker="s", color="C2"), "Sobol"), (bo_, dict(marker="o", color="C1"), "qLogNEI")):
            if group:
                ax.errorbar([t["trial"] for t in group], [t["fitness"] for t in group],
                            yerr=[t.get("stderr") or 0.0 for t in group], ls="none", ms=5, label=lab, **style)
    failed = [t["trial"] for t in summary["failed"]]
    if failed:
        y0 = min(ys) if ys else 0.0
        ax.plot(failed, [y0] * len(failed), "rx", ms=8, label="failed")
    ax.set_xlabel("trial")
    ax.set_ylabel("fitness (mean undiscounted return)")
    ax.set_title(f"{summary['meta'].get('task')} — {summary['meta'].get('method')}")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_xi_pairs(summary: dict, path: Path, bo_cfg: dict) -> None:
    import matplotlib  # about 0.7 s to import: only the plots need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    meta = summary["meta"]
    space = SearchSpace(*meta["bounds"], names=tuple(meta["xi_names"]))
    done = summary["done"]
    X = np.array([t["xi"] for t in done]).reshape(-1, space.dim)
    y = np.array([t["fitness"] for t in done])
    se = [t.get("stderr") for t in done]
    stderr = None if any(s is None for s in se) else np.array(se, dtype=float)
    pairs = list(itertools.combinations(range(space.dim), 2))
    fig, axes = plt.subplots(2, 3, figsize=(13, 8), layout="constrained")
    vmin, vmax = (float(y.min()), float(y.max())) if len(y) else (0.0, 1.0)
    best = np.asarray(summary["best"]["xi"]) if summary["best"] else None
    grid = np.linspace(0.0, 1.0, 40)
    sc = None
    for ax, (i, j) in zip(axes.ravel(), pairs):
        if len(y) >= 3 and best is not None:  # GP mean on the (i, j) slice through the best ξ
            try:
                gi, gj = np.meshgrid(grid, grid)
                u = np.tile(space.to_unit(best), (gi.size, 1))
                u[:, i], u[:, j] = gi.ravel(), gj.ravel()
                mean, _ = posterior_mean(space.to_unit(X), y, stderr, u, bo_cfg)
                ax.contourf(space.from_unit(gi), space.from_unit(gj), mean.reshape(gi.shape), levels=15,
                            cmap="viridis", alpha=0.35, vmin=vmin, vmax=vmax)
            except Exception as e:  # the plot of the data must not depend on the GP fitting
                ax.text(0.02, 0.02, f"GP slice unavailable: {type(e).__name__}", transform=ax.transAxes, fontsize=7)
        if len(y):
            sc = ax.scatter(X[:, i], X[:, j], c=y, cmap="viridis", vmin=vmin, vmax=vmax, edgecolors="k", s=45)
        for t in summary["failed"]:
            ax.plot(t["xi"][i], t["xi"][j], "rx", ms=8)
        if best is not None:
            ax.plot(best[i], best[j], marker="*", color="red", ms=16, mec="k")
        ax.set_xlim(space.lo, space.hi)
        ax.set_ylim(space.lo, space.hi)
        ax.set_xlabel(f"ξ {space.names[i]}")
        ax.set_ylabel(f"ξ {space.names[j]}")
    if sc is not None:
        fig.colorbar(sc, ax=axes.ravel().tolist(), label="fitness")
    fig.suptitle(f"fitness over ξ pairs ({meta.get('task')}, {meta.get('method')}); ★ best, × failed; "
                 "shading: GP mean on the slice through ★")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def render_markdown(summary: dict) -> str:
    meta, best, t = summary["meta"], summary["best"], summary["times"]
    names = meta["xi_names"]
    lines = [f"# Co-design report: {meta.get('task')}", "",
             f"- task: **{meta.get('task')}**", f"- method: **{meta.get('method')}**",
             f"- search space: ξ ∈ [{meta['bounds'][0]:g}, {meta['bounds'][1]:g}]⁴ ({', '.join(names)})",
             f"- pretrained checkpoint: `{meta.get('checkpoint')}`",
             f"- trials: {len(summary['finished'])} finished ({len(summary['done'])} done, "
             f"{len(summary['failed'])} failed), {len(summary['pending'])} in flight / interrupted",
             f"- fine-tune iterations: {sum(int(tr.get('iterations') or 0) for tr in summary['finished'])} in total", ""]
    lines += fitness_section(summary)
    lines += ["## Best morphology", ""]
    if best:
        se = f" ± {best['stderr']:.3g}" if best.get("stderr") is not None else ""
        lines += [f"Trial {best['trial']} ({best['source']}): fitness **{best['fitness']:.4g}{se}**", "",
                  "| " + " | ".join(names) + " |", "|" + "---|" * len(names),
                  "| " + " | ".join(f"{v:.3f}" for v in best["xi"]) + " |", "",
                  f"Policy: `{best.get('checkpoint')}`", ""]
        gp = summary.get("gp_best")
        if gp is not None and gp["trial"] != best["trial"]:
            lines += [f"The GP posterior mean (which discounts lucky evaluations) ranks trial {gp['trial']} first: "
                      f"ξ = [{', '.join(f'{v:.3f}' for v in gp['xi'])}], posterior mean {gp['mean']:.4g} "
                      f"(observed {gp['fitness']:.4g}).", ""]
    else:
        lines += ["No successful trial yet.", ""]
    lines += ["## Top 5 trials", "", "| rank | trial | source | " + " | ".join(names) +
              " | fitness | stderr | obstacles cleared | falls | iterations | fine-tune | evaluate |",
              "|" + "---|" * (len(names) + 10)]
    for r, tr in enumerate(summary["ranked"][:5], 1):
        lines.append(f"| {r} | {tr['trial']} | {tr['source']} | " + " | ".join(f"{v:.3f}" for v in tr["xi"]) +
                     f" | {tr['fitness']:.4g} | {_num(tr.get('stderr'), '.3g')} | "
                     f"{_num(_eval(tr, 'obstacles_cleared'), '.2f')} | {_pct(_eval(tr, 'fall_rate'))} | "
                     f"{tr.get('iterations') or 0} | {hms(tr.get('finetune_s'))} | {hms(tr.get('evaluate_s'))} |")
    total = t["finetune_s"] + t["evaluate_s"] + t["bo_s"]
    lines += ["", "## Wall time", "", "| part | time | share |", "|---|---|---|"]
    for key, label in (("finetune_s", "fine-tune"), ("evaluate_s", "evaluate"), ("bo_s", "BO (GP fit + qLogNEI)")):
        share = f"{100 * t[key] / total:.1f} %" if total > 0 else "—"
        lines.append(f"| {label} | {hms(t[key])} | {share} |")
    lines += [f"| sum | {hms(total)} | |", f"| elapsed, first to last record line | {hms(t['elapsed_s'])} | |"]
    if (t.get("invocations") or 1) > 1:
        lines += [f"| running: elapsed less the time between its {t['invocations']} invocations "
                  f"(each resume's first line after the last line before it) | {hms(t['running_s'])} | |"]
    lines += [""]
    if summary["failed"]:
        lines += ["## Failed trials", ""]
        for tr in summary["failed"]:
            err = (tr.get("error") or "").splitlines()[0] if tr.get("error") else "?"
            lines.append(f"- trial {tr['trial']} ξ=[{', '.join(f'{v:.3f}' for v in tr['xi'])}]: {err}")
        lines.append("")
    if summary["pending"]:
        lines += ["## Interrupted (will restart on resume)", ""]
        lines += [f"- trial {p['trial']} ξ=[{', '.join(f'{v:.3f}' for v in p['xi'])}]" for p in summary["pending"]]
        lines.append("")
    lines += ["## Plots", "", "![best so far](best_so_far.png)", "", "![fitness over ξ pairs](xi_pairs.png)", ""]
    return "\n".join(lines)


def _gp_best(summary: dict, bo_cfg: dict) -> dict | None:
    """The finished trial with the highest GP posterior mean (needs >= 3 successful trials)."""
    done = summary["done"]
    if len(done) < 3:
        return None
    try:
        meta = summary["meta"]
        space = SearchSpace(*meta["bounds"], names=tuple(meta["xi_names"]))
        u = np.array([space.to_unit(t["xi"]) for t in done])
        y = np.array([t["fitness"] for t in done])
        se = [t.get("stderr") for t in done]
        mean, _ = posterior_mean(u, y, None if any(v is None for v in se) else np.array(se, float), u, bo_cfg)
    except Exception:
        return None
    k = int(np.argmax(mean))
    return {**done[k], "mean": float(mean[k])}


def run_bo_settings(run_dir: Path) -> dict:
    """The GP settings the run used (codesign.bo of its config.yaml), else those of conf/codesign/default.yaml."""
    saved = Path(run_dir) / "config.yaml"
    cfg = OmegaConf.load(saved) if saved.is_file() else None
    bo = OmegaConf.select(cfg, "codesign.bo") if cfg is not None else None
    return OmegaConf.to_container(bo if bo is not None else compose("codesign/default").bo, resolve=True)


def write_report(run_dir: Path, bo_cfg: dict | None = None) -> Path:
    """report.md and its plots in run_dir; ``bo_cfg`` None: the run's own GP settings (run_bo_settings)."""
    run_dir = Path(run_dir)
    bo_cfg = run_bo_settings(run_dir) if bo_cfg is None else bo_cfg
    meta, events = load_run(run_dir)
    summary = summarize(meta, events)
    summary["gp_best"] = _gp_best(summary, bo_cfg)
    plot_best_so_far(summary, run_dir / "best_so_far.png")
    plot_xi_pairs(summary, run_dir / "xi_pairs.png", bo_cfg)
    out = run_dir / "report.md"
    atomic_write_text(out, render_markdown(summary))
    return out


def write_video(run_dir: Path, overrides=(), log=print) -> dict:
    """best_vs_nominal.mp4 / .gif / _strip.png in run_dir: the best candidate with its policy (left) and the nominal
    robot with the run's generalist (right), each alone on the same tile of the task's first column (parkour.play,
    conf/play.yaml; ``overrides`` of it, e.g. play.level=6), and a link to them in report.md."""
    from parkour import play as P  # MuJoCo's renderer and the video writers: only --video needs them

    meta, events = load_run(Path(run_dir))
    best = summarize(meta, events)["best"]
    if best is None:
        raise UserError(f"{run_dir}: no finished trial to show")
    task = str(meta.get("task"))
    # on the course the fitness ran on (play.tile_type null: the task's first column, long_jump: gaps)
    common = [f"task={task}", "evaluate.course=true", *overrides]
    recs = []
    shown = ((best.get("checkpoint") or meta["checkpoint"], best["xi"], f"best: trial {best['trial']}, its policy"),
             (meta["checkpoint"], [1.0] * 4, "nominal: the generalist"))
    for k, (ckpt, xi, label) in enumerate(shown):
        label = f"{label}, xi = {[round(float(v), 2) for v in xi]}"
        try:
            cfg, _ = compose("play", [f"checkpoint={ckpt}", f"play.xi=[{list(map(float, xi))}]", *common,
                                      f"play.colour_offset={k}", f"play.label='{label}'"], run_dir=True)
            recs.append(P.record(cfg))
        except UserError as e:
            raise UserError(f"video: {one_line(e)}") from None
    out = P.write(P.side_by_side(recs), cfg.play, Path(run_dir), stem="best_vs_nominal")
    report = Path(run_dir) / "report.md"
    if report.is_file() and "best_vs_nominal" not in report.read_text():
        atomic_write_text(report, report.read_text() + (
            f"## The best candidate against the nominal robot\n\nOn the fitness course, level "
            f"{cfg.play.level} of the task's first column. Left (orange): trial {best['trial']}, ξ = "
            f"{[round(v, 3) for v in best['xi']]}, its policy; right (blue): the nominal robot, the generalist "
            f"([video](best_vs_nominal.mp4)).\n\n![best vs nominal](best_vs_nominal_strip.png)\n"))
    log("[codesign.report] " + ", ".join(f"{k} {v}" for k, v in out.items()))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--video", action="store_true",
                    help="also render the best candidate against the nominal robot (parkour.play, a few minutes on "
                         "a CPU)")
    ap.add_argument("play_overrides", nargs="*", metavar="key=value", help="with --video: overrides of conf/play.yaml")
    args = ap.parse_intermixed_args(argv)
    try:
        out = write_report(args.run_dir)
        if args.video:
            write_video(args.run_dir, args.play_overrides)
    except UserError as e:
        print(f"codesign.report: error: {e}", file=sys.stderr)
        return 2
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
