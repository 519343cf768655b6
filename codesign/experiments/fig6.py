"""``python -m codesign.experiments.fig6 DIR [DIR ...] --labels a b ... --out fig6.png``: the paper's Fig. 6.

Heatmap runs (``python -m codesign.heatmap``: Online-PCODP = the generalist as is, Offline-PCODP / EAT = the offline
models, ours = ``heatmap.finetune=true``) side by side on one colour scale, so the panels compare by colour as in the
paper. An offline baseline's training morphologies (its model's ``morphologies``) are outlined in red. Also writes
``<out>.csv``: per panel the mean, min and max cell fitness, and the mean over the cells it was not trained on.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from codesign.experiments import common as C
from codesign.heatmap import draw, heatmap_matrix
from codesign.offline.policy import read_offline
from codesign.record import load_run
from parkour.runlog import write_csv


def _trained_cells(meta: dict) -> list[tuple[float, float]]:
    """The (front, hind) cells an offline model was trained on; none for the PPO policies."""
    try:
        ck = read_offline(meta["checkpoint"]) if meta.get("checkpoint") else None
    except ValueError:
        ck = None
    if not ck:
        return []
    return [(float(x[0]), float(x[2])) for x in ck.get("morphologies") or []]


def panel_stats(front, hind, m, marks) -> dict:
    finite = np.isfinite(m)
    trained = np.zeros_like(finite)
    for f, h in marks:
        trained |= np.isclose(front[None, :], f) & np.isclose(hind[:, None], h)
    unseen = m[finite & ~trained]
    return {"cells": int(finite.sum()), "mean": float(np.nanmean(m)) if finite.any() else float("nan"),
            "min": float(np.nanmin(m)) if finite.any() else float("nan"),
            "max": float(np.nanmax(m)) if finite.any() else float("nan"),
            "mean_untrained": float(unseen.mean()) if unseen.size else float("nan")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+", type=Path, help="heatmap out_dirs (each with trials.jsonl)")
    ap.add_argument("--labels", nargs="+", help="one per dir (default: the dirs' names)")
    ap.add_argument("--out", type=Path, default=Path("fig6.png"))
    ap.add_argument("--title", default=None)
    a = ap.parse_args(argv)
    labels = a.labels or [d.name for d in a.dirs]
    if len(labels) != len(a.dirs):
        print("fig6: error: give one --labels entry per heatmap dir", file=sys.stderr)
        return 2
    import matplotlib  # about 0.7 s to import: only the plots need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = []
    for d in a.dirs:
        if not (d / "trials.jsonl").is_file():
            print(f"fig6: error: {d} holds no heatmap record (trials.jsonl)", file=sys.stderr)
            return 2
        meta, events = load_run(d)
        panels.append((meta, *heatmap_matrix(meta, events)))
    finite = np.concatenate([p[3][np.isfinite(p[3])] for p in panels] or [np.zeros(0)])
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (None, None)
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 5.0), layout="constrained", squeeze=False)
    rows = []
    for ax, lab, (meta, front, hind, m) in zip(axes[0], labels, panels):
        marks = _trained_cells(meta)
        im = draw(ax, front, hind, m, f"{lab}  ({meta['task']})", vmin, vmax, marks)
        st = panel_stats(front, hind, m, marks)
        rows.append([lab, meta["task"], meta["method"], st["cells"], C.fmt(st["mean"], 3), C.fmt(st["min"], 3),
                     C.fmt(st["max"], 3), C.fmt(st["mean_untrained"], 3), len(marks)])
    fig.colorbar(im, ax=list(axes[0]), label="fitness (mean undiscounted return)", shrink=0.85)
    if a.title:
        fig.suptitle(a.title)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=120)
    plt.close(fig)
    csv_path = a.out.with_suffix(".csv")
    write_csv(csv_path, ["panel", "task", "method", "cells", "mean", "min", "max", "mean_untrained_cells",
                         "trained_cells"], rows)
    for r in rows:
        print(f"[fig6] {r[0]}: mean {r[4]} (min {r[5]}, max {r[6]}; untrained cells {r[7]})")
    print(f"[fig6] {a.out}\n[fig6] {csv_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
