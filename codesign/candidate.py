"""Child-process worker for one co-design candidate: ``python -m codesign.candidate TRIAL_DIR/candidate.yaml``.

Reads the job written by codesign.fitness.ParkourFitness, runs the same in-process fitness, and writes the result
JSON atomically (tmp + rename) so the parent never reads half a file. On failure it writes ``error.json`` next to it
(message and the timings reached) and exits 1.
"""

from __future__ import annotations

import sys
import traceback
from pathlib import Path

from omegaconf import OmegaConf

from codesign.fitness import load_target
from parkour.fileio import atomic_write_json


def _write_json(path: Path, obj: dict) -> None:
    atomic_write_json(path, obj, fsync=True)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m codesign.candidate TRIAL_DIR/candidate.yaml", file=sys.stderr)
        return 2
    job_path = Path(argv[0])
    job = OmegaConf.load(job_path)
    result = Path(job.result)
    try:
        target = load_target(str(job.get("target") or "codesign.fitness:evaluate_candidate"))
        out = target(job.cfg, list(job.xi), str(job.method), job.checkpoint, job_path.parent)
    except Exception as e:
        traceback.print_exc()
        timings = {k: getattr(e, k) for k in ("finetune_s", "evaluate_s", "iterations", "checkpoint") if hasattr(e, k)}
        _write_json(result.with_name("error.json"), {"error": f"{type(e).__name__}: {e}", **timings})
        return 1
    _write_json(result, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
