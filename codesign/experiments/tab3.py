"""``python -m codesign.experiments.tab3 RUN_DIR [RUN_DIR ...] [--out-dir D]``: the paper's Tab. III from co-design
records (read-only on them).

Each RUN_DIR is a ``codesign.run`` record (``trials.jsonl`` + ``config.yaml``). Written to ``D``:

* ``table.md``: one row per run -- task, method, the fine-tune each candidate got (robots x iterations, from the
  run's config.yaml), trials done of the budget, best ξ and best fitness ± its standard error, obstacles cleared and
  falls of the best, and the wall time from the record (first to last line, less the time between the invocations of
  a resumed run) split into fine-tune, evaluation and BO;
  then, per task, the paired difference at the ξ that two runs both evaluated (the Sobol points are shared when the
  seeds are), which is what fine-tuning buys on the same legs.
* ``best_so_far.png``: one panel per task, the best-so-far fitness of every run over its trials.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from codesign.experiments.common import load_settings
from codesign.experiments.stats import mean_stderr
from codesign.record import load_run
from codesign.report import hms, summarize
from envs.errors import UserError


def load(run_dir: Path) -> dict:
    meta, events = load_run(run_dir)
    s = summarize(meta, events)
    cfg_path = run_dir / "config.yaml"
    cfg = OmegaConf.load(cfg_path) if cfg_path.exists() else None
    # a method fine-tunes when its trials did: evaluation-only methods record 0 iterations
    fine_tunes = any(int(t.get("iterations") or 0) > 0 for t in s["done"])
    fine_tune = "—"
    if cfg is not None and fine_tunes:
        fine_tune = f"{cfg.env.num_envs} robots x {cfg.runner.max_iterations} it"
        # where the fine-tune's curriculum starts decides what it trains on (levels rise ~1 per episode)
        top = OmegaConf.select(cfg, "env.curriculum.max_init_level")
        fine_tune += f", from levels 0-{top}" if top is not None else ""
    return {"dir": run_dir, "task": meta.get("task"), "method": meta.get("method"), "summary": s,
            "budget": cfg.codesign.n_trials if cfg is not None else None, "fine_tune": fine_tune}


def label(run: dict) -> str:
    """The method and, for a fine-tuning one, its fine-tune: two runs of one method stay apart in the pairs."""
    return run["method"] + (f" ({run['fine_tune']})" if run["fine_tune"] != "—" else "")


def _xi(x) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in x) + ")"


def row(run: dict) -> str:
    s, b = run["summary"], run["summary"]["best"]
    t = s["times"]
    ev = (b or {}).get("eval") or {}
    best = f"**{b['fitness']:.2f} ± {b['stderr']:.2f}**" if b else "—"
    cleared = f"{ev['obstacles_cleared']:.2f}, {100 * ev['fall_rate']:.0f} %" if "obstacles_cleared" in ev else "—"
    budget = f" of {run['budget']}" if run["budget"] else ""
    resumed = f" ({t['invocations']} invocations)" if (t.get("invocations") or 1) > 1 else ""
    return (f"| {run['task']} | {run['method']} | {run['fine_tune']} | {len(s['done'])}{budget} | "
            f"{_xi(b['xi']) if b else '—'} | {best} | {cleared} | {hms(t['running_s'])}{resumed} | "
            f"{hms(t['finetune_s'])} / {hms(t['evaluate_s'])} / {hms(t['bo_s'])} |")


def paired(a: dict, b: dict, decimals: int) -> dict | None:
    """Fitness of ``a`` minus ``b`` at the ξ both evaluated: mean, its standard error over the pairs, and count."""
    key = lambda t: tuple(round(v, decimals) for v in t["xi"])  # noqa: E731
    fb = {key(t): t["fitness"] for t in b["summary"]["done"]}
    diffs = [t["fitness"] - fb[key(t)] for t in a["summary"]["done"] if key(t) in fb]
    if not diffs:
        return None
    mean, se = mean_stderr(diffs)
    return {"n": len(diffs), "mean": mean, "se": se, "min": min(diffs), "max": max(diffs)}


def render(runs: list[dict], decimals: int) -> str:
    lines = ["| task | method | fine-tune per candidate | trials | best ξ | best fitness | best: obstacles cleared, falls "
             "| wall time (record) | fine-tune / evaluation / BO |", "|---|---|---|---|---|---|---|---|---|"]
    lines += [row(r) for r in runs]
    pairs = []
    for i, a in enumerate(runs):
        for b in runs[i + 1:]:
            if a["task"] == b["task"] and (p := paired(a, b, decimals)):
                pairs.append(f"| {a['task']} | {label(a)} − {label(b)} | {p['n']} | {p['mean']:+.2f} ± "
                             f"{p['se']:.2f} | {p['min']:+.2f} to {p['max']:+.2f} |")
    if pairs:
        lines += ["", "Paired at the ξ both runs evaluated (same seed: the Sobol points):", "",
                  "| task | difference | ξ shared | mean ± SE | range |", "|---|---|---|---|---|", *pairs]
    return "\n".join(lines) + "\n"


def plot(runs: list[dict], path: Path) -> None:
    import matplotlib  # about 0.7 s to import: only the plot needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(dict.fromkeys(r["task"] for r in runs))
    fig, axes = plt.subplots(1, len(tasks), figsize=(5.5 * len(tasks), 4), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        for r in (r for r in runs if r["task"] == task):
            done = sorted(r["summary"]["done"], key=lambda t: t["trial"])
            if done:
                ax.step([t["trial"] + 1 for t in done], np.maximum.accumulate([t["fitness"] for t in done]),
                        where="post", lw=2, label=label(r))
        ax.set_title(task)
        ax.set_xlabel("candidates evaluated")
        ax.set_ylabel("best fitness so far")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m codesign.experiments.tab3", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dirs", nargs="+", type=Path)
    settings = load_settings("tab3")
    p.add_argument("--out-dir", type=Path, default=Path(settings["out_dir"]))
    a = p.parse_args(argv)
    try:
        runs = [load(d) for d in a.run_dirs]
    except UserError as e:
        print(f"error: {e}")
        return 2
    a.out_dir.mkdir(parents=True, exist_ok=True)
    table = render(runs, int(settings["xi_decimals"]))
    (a.out_dir / "table.md").write_text(table)
    plot(runs, a.out_dir / "best_so_far.png")
    print(table, end="")
    print(f"[tab3] wrote {a.out_dir / 'table.md'} and {a.out_dir / 'best_so_far.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
