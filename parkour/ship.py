"""``python -m parkour.ship RUN_DIR --out checkpoints/generalist [--iteration N] [--device-name NAME] [--section F.md]``

Packs a training run for release in the repository: ``model.pt`` (actor and critic with their normalizers, without
the optimizer state, which is two thirds of the file and which fine-tuning never loads), the run's ``config.yaml`` and
``overrides.json``, its reward curve (``reward_curve.png``), every tensorboard scalar (``scalars.csv``) and
``MODEL_CARD.md``: config, iterations, training time, device, and the evaluation sections given with ``--section``
(markdown files, e.g. the jump ladder's ``ladder.md``), appended in order.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import torch
import yaml

from parkour import jobs


def strip_checkpoint(ckpt: dict, dst: Path, note: dict) -> None:
    """Write the checkpoint without its optimizer state to dst; infos['shipped'] records where it came from."""
    ckpt = {k: v for k, v in ckpt.items() if k != "optimizer_state_dict"}
    ckpt["infos"] = {**(ckpt.get("infos") or {}), "shipped": note}
    torch.save(ckpt, dst)


def summary(run_dir: Path, upto: int) -> dict:
    """Training seconds and the final reward of run_dir's progress.jsonl, up to iteration ``upto`` (the shipped one;
    a run may have logged a few more before it was stopped)."""
    from codesign.experiments.curves import read_progress

    def upto_it(metric):
        its, v = read_progress(run_dir, metric)
        return v[its <= upto]

    rew, ep_len = upto_it("mean_reward"), upto_it("mean_episode_length")
    last = slice(-min(50, len(rew)), None) if len(rew) else slice(0, 0)
    return {"training_s": float(upto_it("collect_s").sum() + upto_it("learn_s").sum()),
            "final_mean_reward": float(np.mean(rew[last])) if len(rew) else float("nan"),
            "final_mean_episode_length": float(np.mean(ep_len[last])) if len(ep_len) else float("nan")}


def card(cfg: dict, it: int, stats: dict, device_name: str, sections: list[str], src: Path) -> str:
    a, r, e = cfg["algo"], cfg["runner"], cfg["env"]
    rows = [("job", f"{cfg['job']} (task={cfg['task']['name']}, dr={cfg['dr']['mode']}, algo={a['name']})"),
            ("discounts", f"γ = {a['gamma']}, γ_reg = {a.get('gamma_reg', a['gamma'])}"),
            ("robots × steps", f"{e['num_envs']} × {r['num_steps_per_env']} per iteration"),
            ("networks", f"actor {a['actor']['hidden_dims']}, critic {a['critic']['hidden_dims']}"),
            ("ξ range", f"{cfg['morphology']['bounds']}"),
            ("iteration", f"{it} (of max_iterations {r['max_iterations']})"),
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


def ship(run_dir: Path, out: Path, iteration: int | None, device_name: str, sections: list[Path]) -> Path:
    run_dir = Path(run_dir)
    ckpts = jobs.list_checkpoints(run_dir)
    if not ckpts:
        raise jobs.JobError(f"no model_<it>.pt in {run_dir}")
    src = ckpts[-1] if iteration is None else run_dir / f"model_{iteration}.pt"
    missing = [p for p in [run_dir / "config.yaml", *sections] if not Path(p).is_file()]
    if missing:
        raise jobs.JobError(f"not found: {missing[0]}")
    texts = [Path(p).read_text() for p in sections]  # read everything before writing anything
    cfg = yaml.safe_load((run_dir / "config.yaml").read_text())
    ckpt = jobs.read_checkpoint(src)
    it = int(ckpt.get("iter", -1))
    stats = summary(run_dir, it)
    out.mkdir(parents=True, exist_ok=True)
    strip_checkpoint(ckpt, out / "model.pt", {"from": src.name, "device": device_name, **stats})
    for name in ("config.yaml", "overrides.json"):
        if (run_dir / name).is_file():
            shutil.copy2(run_dir / name, out / name)
    from codesign.experiments import curves

    if list(run_dir.glob("events.out.tfevents.*")):
        curves.export_scalars(run_dir, out / "scalars.csv")
    its, rew, _ = curves.read_curve(run_dir, "mean_reward", "Training/mean_reward")
    if len(its):
        curves.plot(["generalist"], [(its, rew, "progress.jsonl")], out / "reward_curve.png", smooth=10,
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
    a = ap.parse_args(argv)
    try:
        out = ship(a.run_dir, a.out, a.iteration, a.device_name, a.section)
    except jobs.JobError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps({"out": str(out), "files": sorted(p.name for p in out.iterdir())}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
