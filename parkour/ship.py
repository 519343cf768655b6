"""``python -m parkour.ship RUN_DIR --out checkpoints/generalist [--iteration N] [--device-name NAME] [--section F.md]``

Packs a training run for release in the repository: ``model.pt`` (actor and critic with their normalizers, without
the optimizer state, which is two thirds of the file and which fine-tuning never loads), the run's ``config.yaml`` and
``overrides.json``, its reward curve (``reward_curve.png``), every tensorboard scalar (``scalars.csv``) and
``MODEL_CARD.md``: config, iterations, training time, device, and the evaluation sections given with ``--section``
(markdown files, e.g. the jump ladder's ``ladder.md``), appended in order.

A run resumed from a shipped checkpoint (one stage of a long pre-training) only logged its own iterations:
``--earlier checkpoints/generalist`` puts the earlier stages' scalars (that dir's ``scalars.csv``, the rows before this
run's first iteration) in front of this run's, so the CSV, the reward curve and the card's training time cover the
whole run. ``--earlier`` may be the ``--out`` dir itself: it is read before anything is written.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shutil
import sys
from pathlib import Path

import numpy as np
import torch
import yaml

from envs.errors import UserError
from parkour.checkpoints import list_checkpoints, read_checkpoint
from parkour.runlog import export_scalars, plot, read_curve, read_progress, write_csv


def strip_checkpoint(ckpt: dict, dst: Path, note: dict) -> None:
    """Write the checkpoint without its optimizer state to dst; infos['shipped'] records where it came from."""
    ckpt = {k: v for k, v in ckpt.items() if k != "optimizer_state_dict"}
    ckpt["infos"] = {**(ckpt.get("infos") or {}), "shipped": note}
    torch.save(ckpt, dst)


def summary(run_dir: Path, upto: int) -> dict:
    """Training seconds and the final reward of run_dir's progress.jsonl, up to iteration ``upto`` (the shipped one;
    a run may have logged a few more before it was stopped)."""
    def upto_it(metric):
        its, v = read_progress(run_dir, metric)
        return v[its <= upto]

    rew, ep_len = upto_it("mean_reward"), upto_it("mean_episode_length")
    last = slice(-min(50, len(rew)), None) if len(rew) else slice(0, 0)
    return {"training_s": float(upto_it("collect_s").sum() + upto_it("learn_s").sum()),
            "final_mean_reward": float(np.mean(rew[last])) if len(rew) else float("nan"),
            "final_mean_episode_length": float(np.mean(ep_len[last])) if len(ep_len) else float("nan")}


def read_wide(path: Path) -> tuple[list[str], list[dict]]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return (list(rows[0].keys()) if rows else []), rows


def merge_earlier(earlier: tuple[tuple, tuple | None], out_csv: Path) -> float:
    """Put the earlier stages' rows (those before this stage's first step) in front of out_csv's, columns united; the
    ".time" CSV is concatenated (its seconds restart with every stage). Returns the earlier stages' training seconds."""
    (head_e, rows_e), time_e = earlier
    head, rows = read_wide(out_csv)
    first = min((int(r["step"]) for r in rows), default=math.inf)
    rows_e = [r for r in rows_e if int(r["step"]) < first]
    cols = head_e + [c for c in head if c not in head_e]
    write_csv(out_csv, cols, [[r.get(c, "") for c in cols] for r in rows_e + rows])
    t_csv = out_csv.with_suffix(".time.csv")
    if time_e is not None:
        t_head, t_rows = read_wide(t_csv) if t_csv.is_file() else ([], [])
        t_cols = time_e[0] + [c for c in t_head if c not in time_e[0]]
        write_csv(t_csv, t_cols, [[r.get(c, "") for c in t_cols] for r in time_e[1] + t_rows])

    def num(r, k):
        try:
            return float(r.get(k) or 0.0)
        except ValueError:
            return 0.0
    secs = sum(num(r, "Performance/collection_time") + num(r, "Performance/learning_time") for r in rows_e)
    return secs


def curve_from_csv(path: Path, tag: str) -> tuple[np.ndarray, np.ndarray]:
    _, rows = read_wide(path)
    pts = [(int(r["step"]), float(r[tag])) for r in rows if r.get(tag) not in (None, "")]
    return np.array([p[0] for p in pts], dtype=np.int64), np.array([p[1] for p in pts], dtype=np.float64)


def discounts(algo: dict) -> str:
    """The card's discount row: γ and γ_reg, and plainly whether that is the paper's discount regularization."""
    g, g_reg = algo["gamma"], algo.get("gamma_reg", algo["gamma"])
    what = "γ_reg < γ: discount regularization (D-Reg)" if g_reg < g else "γ_reg = γ: no discount regularization"
    return f"γ = {g}, γ_reg = {g_reg} ({what})"


def card(cfg: dict, it: int, stats: dict, device_name: str, sections: list[str], src: Path) -> str:
    a, r, e = cfg["algo"], cfg["runner"], cfg["env"]
    rows = [("job", f"{cfg['job']} (task={cfg['task']['name']}, dr={cfg['dr']['mode']}, algo={a['name']})"),
            ("discounts", discounts(a)),
            ("robots × steps", f"{e['num_envs']} × {r['num_steps_per_env']} per iteration"),
            ("networks", f"actor {a['actor']['hidden_dims']}, critic {a['critic']['hidden_dims']}"),
            ("ξ range", f"{cfg['morphology']['bounds']}"),
            ("iteration", f"{it} (iterations 0–{it} trained, of max_iterations {r['max_iterations']})"),
            ("training time", f"{stats['training_s']:.0f} s collection + learning on {device_name}"),
            ("final reward", f"{stats['final_mean_reward']:.3f} mean episode return (last 50 logged iterations), "
                             f"episode length {stats['final_mean_episode_length']:.0f} steps"),
            ("seed", f"{cfg['seed']}"), ("source", f"{src.name} of the run")]
    out = ["# Model card: parkour generalist", "", "| | |", "|---|---|"]
    out += [f"| {k} | {v} |" for k, v in rows]
    out += ["", "Use: `python -m parkour.finetune checkpoint=<this dir>/model.pt morphology.xi=[...]`, "
            "`python -m codesign.run checkpoint=<this dir>/model.pt`, `python -m parkour.evaluate "
            "checkpoint=<this dir>/model.pt morphology.xi=[...]`. The optimizer state is not included: "
            "to continue pre-training, copy it into a run dir as `model_<iteration>.pt`, with `overrides.json`, and run "
            "`python -m parkour.pretrain resume=true hydra.run.dir=<run dir>` (iteration count and curriculum go on, Adam "
            "starts fresh).", ""]
    return "\n".join(out + [s.strip() + "\n" for s in sections])


def ship(run_dir: Path, out: Path, iteration: int | None, device_name: str, sections: list[Path],
         earlier: Path | None = None) -> Path:
    run_dir = Path(run_dir)
    ckpts = list_checkpoints(run_dir)
    if not ckpts:
        raise UserError(f"no model_<it>.pt in {run_dir}")
    src = ckpts[-1] if iteration is None else run_dir / f"model_{iteration}.pt"
    need = [run_dir / "config.yaml", *sections] + ([Path(earlier) / "scalars.csv"] if earlier is not None else [])
    missing = [p for p in need if not Path(p).is_file()]
    if missing:
        raise UserError(f"not found: {missing[0]}")
    texts = [Path(p).read_text() for p in sections]  # read everything before writing anything
    has_events = bool(list(run_dir.glob("events.out.tfevents.*")))
    earlier_rows = None
    if earlier is not None:
        if not has_events:
            raise UserError(f"--earlier needs this run's tensorboard events, and {run_dir} has none")
        t_e = Path(earlier) / "scalars.time.csv"
        earlier_rows = (read_wide(Path(earlier) / "scalars.csv"), read_wide(t_e) if t_e.is_file() else None)
    cfg = yaml.safe_load((run_dir / "config.yaml").read_text())
    ckpt = read_checkpoint(src)
    it = int(ckpt.get("iter", -1))
    stats = summary(run_dir, it)
    out.mkdir(parents=True, exist_ok=True)
    strip_checkpoint(ckpt, out / "model.pt", {"from": src.name, "device": device_name, **stats})
    for name in ("config.yaml", "overrides.json"):
        if (run_dir / name).is_file():
            shutil.copy2(run_dir / name, out / name)
    if has_events:
        export_scalars(run_dir, out / "scalars.csv")
    if earlier_rows is not None:
        stats["training_s"] += merge_earlier(earlier_rows, out / "scalars.csv")
        its, rew = curve_from_csv(out / "scalars.csv", "Training/mean_reward")
    else:
        its, rew, _ = read_curve(run_dir, "mean_reward", "Training/mean_reward")
    if len(its):
        plot(["generalist"], [(its, rew, "progress.jsonl")], out / "reward_curve.png", smooth=10,
             ylabel="mean episode return", title=f"{cfg['job']}: {cfg['task']['name']}, "
                                                  f"{cfg['env']['num_envs']} robots, {device_name}")
    (out / "MODEL_CARD.md").write_text(card(cfg, it, stats, device_name, texts, src))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m parkour.ship", description=__doc__.split("\n\n")[1],
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--iteration", type=int, default=None, help="default: the run's last model_<it>.pt")
    ap.add_argument("--device-name", default="unknown device", help="the device it trained on, for the card")
    ap.add_argument("--section", type=Path, action="append", default=[], help="markdown appended to the card")
    ap.add_argument("--earlier", type=Path, default=None,
                    help="a shipped dir whose scalars.csv holds the earlier stages of this run (may be --out)")
    a = ap.parse_args(argv)
    try:
        out = ship(a.run_dir, a.out, a.iteration, a.device_name, a.section, a.earlier)
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps({"out": str(out), "files": sorted(p.name for p in out.iterdir())}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
