"""``python -m codesign.heatmap checkpoint=PATH``: the paper's Fig. 6, fitness of one policy over 81 morphologies.

A 9 × 9 grid (``heatmap.grid`` = [lo, hi, n]): the front legs' value v_F = ξ_FT = ξ_FS on the x axis, the hind legs'
v_H = ξ_HT = ξ_HS on the y axis, i.e. ξ = [v_F, v_F, v_H, v_H]. Every cell is the evaluation of the given policy on
that ξ (the generalist as is, like Online-PCODP in Fig. 6(a); an offline baseline's model of
``python -m codesign.offline``, Fig. 6(b, c)), or, with ``heatmap.finetune=true``, of the policy fine-tuned on that
ξ first (Fig. 6(d), ours). Written to ``out_dir``: heatmap.csv, heatmap.png and the record
trials.jsonl the two are rebuilt from; rerunning the command resumes, re-evaluating no finished cell.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path
from typing import Callable

import numpy as np
from omegaconf import DictConfig, OmegaConf, open_dict

from codesign.config import check_values, cli_main
from codesign.fitness import ParkourFitness, check_candidate_configs, resolve_checkpoint
from codesign.grid import cell_xi, grid_values
from codesign.loop import CodesignLoop, LoopSettings
from codesign.offline.policy import METHOD_OF, read_offline
from codesign.paths import checkpoint_path
from codesign.record import TrialRecord, finished_trials, load_run
from codesign.run import task_name
from codesign.space import SearchSpace
from envs.config import compose
from envs.errors import UserError
from parkour.fileio import atomic_open

IDENTITY = ("task", "bounds", "method", "xi_names", "grid", "checkpoint")


class GridLoop(CodesignLoop):
    """The co-design loop's record / resume / failure handling, with grid cells instead of BO proposals.
    Trial k is cell (hind index k // n, front index k % n)."""

    def __init__(self, *a, values: np.ndarray, **kw):
        super().__init__(*a, **kw)
        self.values = values

    def _propose(self, next_id: int):
        n = len(self.values)
        ids = range(next_id, min(next_id + self.s.q, n * n))
        xis = np.array([cell_xi(self.values[k % n], self.values[k // n]) for k in ids])
        return self.space.to_unit(xis), "grid", 0.0


def heatmap_matrix(meta: dict, events: list[dict]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lo, hi = meta["bounds"]
    n = int(meta["grid"])
    values = np.linspace(lo, hi, n)
    m = np.full((n, n), np.nan)  # [hind index, front index]
    for t in finished_trials(events):
        if t["status"] == "done":
            m[t["trial"] // n, t["trial"] % n] = t["fitness"]
    return values, values, m


def draw(ax, front, hind, m, title: str, vmin=None, vmax=None, marks=None):
    """One heatmap panel: cell values written in, failed / missing cells grey with ×; ``marks``: ξ cells to outline
    (an offline baseline's training morphologies). Returns the image for a colorbar."""
    import matplotlib  # about 0.7 s to import: only the plots need it
    from matplotlib.patches import Rectangle

    n = len(front)
    step = front[1] - front[0]
    ext = (front[0] - step / 2, front[-1] + step / 2, hind[0] - step / 2, hind[-1] + step / 2)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="lightgrey")  # failed / missing cells
    im = ax.imshow(np.ma.masked_invalid(m), origin="lower", extent=ext, cmap=cmap, aspect="equal", vmin=vmin,
                   vmax=vmax)
    finite = m[np.isfinite(m)]
    lo = finite.min() if vmin is None and finite.size else (vmin or 0.0)
    hi = finite.max() if vmax is None and finite.size else (vmax or 0.0)
    mid = float(np.mean([lo, hi]))
    for i in range(n):
        for j in range(n):
            v = m[i, j]
            ax.text(front[j], hind[i], "×" if not np.isfinite(v) else f"{v:.3g}", ha="center", va="center",
                    fontsize=7, color="black" if (not np.isfinite(v) or v > mid) else "white")
    for f, h in marks or ():  # a cell of this grid is outlined; a ξ between cells (a finer grid's) is a dot
        if np.isclose(front, f).any() and np.isclose(hind, h).any():
            ax.add_patch(Rectangle((f - step / 2, h - step / 2), step, step, fill=False, edgecolor="red", lw=1.5))
        else:
            ax.plot([f], [h], "o", color="red", ms=4)
    ax.set_xticks(front)
    ax.set_yticks(hind)
    ax.set_xticklabels([f"{v:.1f}" for v in front])
    ax.set_yticklabels([f"{v:.1f}" for v in hind])
    ax.set_xlabel("front legs  ξ_FT = ξ_FS")
    ax.set_ylabel("hind legs  ξ_HT = ξ_HS")
    ax.set_title(title, fontsize=10)
    return im


def write_outputs(out_dir: Path, title: str | None = None) -> tuple[Path, Path]:
    import matplotlib  # about 0.7 s to import: only the plots need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    meta, events = load_run(out_dir)
    front, hind, m = heatmap_matrix(meta, events)
    n = len(front)
    csv_path = Path(out_dir) / "heatmap.csv"
    with atomic_open(csv_path, newline="") as f:
        w = csv.writer(f)
        w.writerow(["front", "hind", *meta["xi_names"], "fitness", "stderr", "status", "goals_reached", "falls",
                    "iterations", "finetune_s", "evaluate_s", "checkpoint", "error"])
        by_id = {t["trial"]: t for t in finished_trials(events)}
        for k in range(n * n):
            t = by_id.get(k)
            xi = cell_xi(front[k % n], hind[k // n])
            if t is None:
                w.writerow([f"{xi[0]:.4f}", f"{xi[2]:.4f}", *xi, "", "", "missing", "", "", "", "", "", "", ""])
                continue
            ev = t.get("eval") or {}
            err = (t.get("error") or "").splitlines()[0] if t.get("error") else ""
            w.writerow([f"{xi[0]:.4f}", f"{xi[2]:.4f}", *t["xi"], t.get("fitness"), t.get("stderr"), t["status"],
                        ev.get("goals_reached"), ev.get("falls"), t.get("iterations"), t.get("finetune_s"),
                        t.get("evaluate_s"), t.get("checkpoint"), err])

    fig, ax = plt.subplots(figsize=(7.5, 6.2), layout="constrained")
    im = draw(ax, front, hind, m, title or f"{meta['task']}: {meta['method']}  ({Path(str(meta['checkpoint'])).name})")
    fig.colorbar(im, ax=ax, label="fitness (mean undiscounted return)")
    png = Path(out_dir) / "heatmap.png"
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return csv_path, png


def _evaluate_method(checkpoint) -> str:
    """online_pcodp for a PPO generalist; offline_pcodp / eat for a model of python -m codesign.offline (Fig. 6(b, c))."""
    path = checkpoint_path(checkpoint) if checkpoint else None
    try:
        ck = read_offline(path) if path is not None and path.is_file() else None
    except UserError:
        ck = None  # resolve_checkpoint says what is wrong with it
    return "online_pcodp" if ck is None else METHOD_OF[ck["offline_kind"]]


def run_heatmap(cfg: DictConfig, fitness: Callable | None = None, log: Callable[[str], None] = print) -> Path:
    check_values(cfg)
    hm = cfg.heatmap
    values = grid_values(hm.grid, hm.limits)
    finetune = bool(hm.finetune)
    method = "ours" if finetune else _evaluate_method(cfg.get("checkpoint"))
    checkpoint = resolve_checkpoint(cfg, method)
    space = SearchSpace(float(values[0]), float(values[-1]))
    label = "finetuned" if finetune else "generalist" if method == "online_pcodp" else method
    meta = {"task": task_name(cfg), "bounds": space.bounds, "method": label,
            "xi_names": list(space.names), "grid": len(values), "checkpoint": checkpoint}
    out_dir = Path(str(cfg.out_dir or f"runs/heatmap/{meta['task']}-{meta['method']}")).expanduser().resolve()
    if fitness is None:
        fcfg = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
        with open_dict(fcfg):  # evaluate_candidate reads its per-half overrides from codesign.{finetune,evaluate}
            fcfg.codesign = {"finetune": hm.finetune_overrides or {}, "evaluate": {}}
        check_candidate_configs(fcfg, method)
        fitness = ParkourFitness(fcfg, method, checkpoint, mode=str(hm.candidate_mode),
                                 timeout_s=hm.candidate_timeout_s, reuse_env=bool(hm.reuse_env))
    n_cells = len(values) ** 2
    workers = int(hm.workers)
    if workers > 1 and str(hm.candidate_mode) != "subprocess":
        raise UserError("heatmap.workers > 1 needs heatmap.candidate_mode=subprocess")
    with TrialRecord(out_dir, meta, resume=bool(cfg.resume), identity_keys=IDENTITY) as record:
        log(f"[heatmap] {n_cells} cells, task={meta['task']} policy={checkpoint} "
            f"({'fine-tuned per cell' if finetune else 'as is'}) -> {out_dir}")
        settings = LoopSettings(n_trials=n_cells, n_init=n_cells, q=workers, workers=workers, seed=int(cfg.seed),
                                max_consecutive_failures=int(hm.max_consecutive_failures),
                                retry_failed=bool(hm.retry_failed))
        GridLoop(record, space, fitness, settings, values=values, log=log).run()
    csv_path, png = write_outputs(out_dir, hm.title)
    log(f"[heatmap] {csv_path}\n[heatmap] {png}")
    return out_dir


def main(argv: list[str] | None = None) -> int:
    """Composed with Hydra's compose API, as codesign.run: bad input is one line on stderr and exit status 2."""
    return cli_main("codesign.heatmap", "heatmap", __doc__, argv,
                    lambda args: run_heatmap(compose("heatmap", args)),
                    "rerun the same command to resume (cells in flight stay pending)")


if __name__ == "__main__":
    sys.exit(main())
