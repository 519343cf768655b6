"""``python -m codesign.pipeline --out DIR [--pretrain "OVERRIDES"] [--codesign "OVERRIDES"]``

The whole method in one command: pre-train the generalist (``parkour.pretrain`` in DIR/pretrain), then co-design
from its last checkpoint (``codesign.run`` in DIR/codesign), each stage a subprocess with its own overrides. Both
stages' overrides are checked before either starts, so a bad co-design value does not surface after the pre-training.
DIR/pipeline.json holds each stage's commands, exit status and wall time per invocation, and the total: the
pipeline's time on one machine. Rerun the same command to resume: a pre-training that stopped continues from its
last checkpoint (``resume=true``, its optimizer restored), a finished one is not rerun, and the co-design continues
from its record.
"""

from __future__ import annotations

import argparse
import json
import shlex
import signal
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from codesign.run import prepare
from envs.config import compose, override_key
from envs.errors import UserError, one_line
from parkour.checkpoints import list_checkpoints
from parkour.fileio import atomic_write_json
from parkour.interrupts import sigterm_as_interrupt
from parkour.job_config import validate_job_config

STATE_NAME = "pipeline.json"


def check_stages(pretrain: list[str], codesign: list[str]) -> None:
    """Compose and validate both stages as their jobs would (UserError naming the stage and the key). The
    co-design is checked with its configured checkpoint standing in for the one the pre-training will write."""
    try:
        validate_job_config(compose("pretrain", pretrain))
    except UserError as e:
        raise UserError(f"--pretrain: {one_line(e)}") from None
    try:
        prepare(compose("codesign", codesign))
    except UserError as e:
        raise UserError(f"--codesign: {one_line(e)}") from None


def run_stage(name: str, cmd: list[str], state: dict, state_path: Path) -> int:
    """Run one stage to its end; its invocation (command, exit status, wall time) is added to the state file."""
    print(f"[pipeline] {name}: {shlex.join(cmd[1:])}", flush=True)
    started, t0 = datetime.now(timezone.utc).isoformat(timespec="seconds"), time.monotonic()
    # The stage runs in a session of its own, so that Ctrl-C and SIGTERM reach it once, from here, as SIGTERM:
    # it saves its last iteration (or leaves its trial pending) and exits, and its invocation is still recorded.
    proc = subprocess.Popen(cmd, start_new_session=True)
    try:
        with sigterm_as_interrupt():
            rc = proc.wait()
    except KeyboardInterrupt:
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait()
    stage = state["stages"].setdefault(name, {"invocations": []})
    stage["invocations"].append({"command": cmd[1:], "started": started, "rc": rc,
                                 "wall_s": round(time.monotonic() - t0, 1)})
    stage["wall_s"] = round(sum(i["wall_s"] for i in stage["invocations"]), 1)
    stage["done"] = rc == 0
    state["total_s"] = round(sum(s["wall_s"] for s in state["stages"].values()), 1)
    atomic_write_json(state_path, state, indent=1)
    print(f"[pipeline] {name}: exit {rc} after {stage['invocations'][-1]['wall_s']:.0f} s "
          f"(stage {stage['wall_s']:.0f} s, pipeline {state['total_s']:.0f} s)", flush=True)
    return rc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m codesign.pipeline", description=__doc__.split("\n\n")[1])
    ap.add_argument("--out", type=Path, required=True, help="DIR: DIR/pretrain, DIR/codesign, DIR/pipeline.json")
    ap.add_argument("--pretrain", default="", help="parkour.pretrain overrides, in one string")
    ap.add_argument("--codesign", default="", help="codesign.run overrides, in one string")
    a = ap.parse_args(argv)
    pre, cd = shlex.split(a.pretrain), shlex.split(a.codesign)
    located = [o for o in pre + cd if override_key(o) in ("hydra.run.dir", "run_dir", "checkpoint")]
    out = a.out.expanduser().resolve()
    state_path = out / STATE_NAME
    try:
        if located:
            raise UserError(f"{located[0]!r}: the pipeline places both stages under --out and hands the "
                            "pre-training's last checkpoint to the co-design")
        check_stages(pre, cd)
        state = json.loads(state_path.read_text()) if state_path.is_file() else {"stages": {}}
        if state.get("overrides", {"pretrain": pre, "codesign": cd}) != {"pretrain": pre, "codesign": cd}:
            raise UserError(f"{out} holds a pipeline run with other overrides ({state['overrides']}): rerun that "
                            "command to resume it, or choose another --out")
    except UserError as e:
        print(f"codesign.pipeline: error: {one_line(e)}", file=sys.stderr)
        return 2
    state["overrides"] = {"pretrain": pre, "codesign": cd}
    out.mkdir(parents=True, exist_ok=True)
    pre_dir = out / "pretrain"
    if not state["stages"].get("pretrain", {}).get("done"):
        resume = ["resume=true"] if list_checkpoints(pre_dir) else []
        cmd = [sys.executable, "-m", "parkour.pretrain", *pre, f"hydra.run.dir={pre_dir}", *resume]
        if rc := run_stage("pretrain", cmd, state, state_path):
            print(f"[pipeline] the pre-training stopped (exit {rc}): rerun the same command to resume it",
                  file=sys.stderr)
            return rc
    generalist = list_checkpoints(pre_dir)[-1]
    cmd = [sys.executable, "-m", "codesign.run", *cd, f"checkpoint={generalist}", f"run_dir={out / 'codesign'}"]
    if rc := run_stage("codesign", cmd, state, state_path):
        print(f"[pipeline] the co-design stopped (exit {rc}): rerun the same command to resume it", file=sys.stderr)
        return rc
    print(f"[pipeline] done in {state['total_s']:.0f} s: {out / 'codesign'} (report.md), {state_path}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
