"""Where the candidates of a q-batch run: ``codesign.dispatch = local | submitit_local | gpus | slurm``.

``local``           today's path (codesign.fitness.ParkourFitness: in this process, or a child per candidate with
                    codesign.candidate_mode=subprocess); nothing here is used.
``submitit_local``  one submitit LocalExecutor job (a separate process) per candidate, CPU unless
                    ``dispatcher.gpus_per_job`` > 0.
``gpus``            one candidate per GPU of this node: a LocalExecutor job with CUDA_VISIBLE_DEVICES = one free GPU
                    of ``dispatcher.gpus`` (null: all that torch sees); the job's torch/Warp then see it as cuda:0.
                    More candidates than GPUs wait for a free one.
``slurm``           one SLURM job per candidate through submitit's SlurmExecutor (partition, time, gpus per job, ...
                    from ``dispatcher.slurm``); SLURM's GPU binding gives each job its own cuda:0.

The dispatcher is a fitness wrapper, so codesign.loop is unchanged: the loop writes the batch's ``pending`` lines,
then calls ``fitness(xi, trial_dir)`` for each candidate from ``q`` threads; each call submits one job and waits
for it.  The record semantics therefore hold as they are: a job whose fitness raises comes back as a structured
error (message + the timings it reached), a job that dies (segfault, OOM kill, time limit, scancel, node failure)
comes back as submitit's UncompletedJobError; both raise here, so the loop records a *failed* trial with its error
and goes on.  A kill of the co-design process itself leaves the pending lines, and resume re-runs exactly those ξ
(first stopping the jobs the killed process left running, cancel_stale_attempts).  A Ctrl-C cancels the in-flight
jobs (cancel_all, called by the loop) and leaves their trials pending rather than failed (DispatchCancelled).
Each trial dir gets ``submitit/`` (the job's pickles, stdout, stderr) and ``dispatch.json`` (job id, GPU).
"""

from __future__ import annotations

import json
import os
import queue
import signal
import socket
import subprocess
import threading
import time
import traceback
from pathlib import Path
from typing import Callable

import submitit
import torch
from omegaconf import OmegaConf
from submitit.core.utils import UncompletedJobError

from codesign.loop import _call_fitness
from envs.errors import TrialError, UserError

MODES = ("local", "submitit_local", "gpus", "slurm")
TIMING_KEYS = ("finetune_s", "evaluate_s", "iterations", "checkpoint")
# dispatcher.slurm keys -> submitit SlurmExecutor parameters (sbatch options); null values are left out.
SLURM_KEYS = {"partition": "partition", "time_min": "time", "gpus_per_job": "gpus_per_node",
              "cpus_per_task": "cpus_per_task", "account": "account", "qos": "qos", "constraint": "constraint",
              "job_name": "job_name", "setup": "setup", "signal_delay_s": "signal_delay_s",
              "exclude": "exclude"}


def run_job(fitness: Callable, xi, trial_dir: str) -> dict:
    """What a submitit job executes: the fitness on one ξ.  An exception is returned, not raised, so its message
    and timings survive the pickle (submitit would keep only the traceback text)."""
    info = {"dispatch_host": socket.gethostname(), "dispatch_pid": os.getpid(),
            "cuda_visible_devices": os.environ.get("CUDA_VISIBLE_DEVICES"),
            "slurm_job_id": os.environ.get("SLURM_JOB_ID"), "job_start": time.time()}
    try:
        out = dict(_call_fitness(fitness, xi, Path(trial_dir)))
    except Exception as e:  # noqa: BLE001 - a failed candidate is data for the record
        return {"__error__": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc()[-3000:],
                **{k: getattr(e, k) for k in TIMING_KEYS if hasattr(e, k)}, **info}
    out.update(info, job_end=time.time())
    return out


class DispatchCancelled(BaseException):
    """The co-design run is being interrupted: the candidate's job was cancelled.  A BaseException, so the loop does
    not record the trial as failed; it stays in flight (pending) and resume re-runs it."""


class GpuPool:
    """The free GPUs of a node; acquire() blocks until one is free (thread-safe)."""

    def __init__(self, gpus):
        self._free: queue.Queue[int] = queue.Queue()
        for g in gpus:
            self._free.put(int(g))
        self.size = len(list(gpus))

    def acquire(self) -> int:
        return self._free.get()

    def release(self, gpu: int) -> None:
        self._free.put(gpu)


def slurm_parameters(slurm_cfg: dict) -> dict:
    """dispatcher.slurm -> SlurmExecutor.update_parameters kwargs (sbatch options)."""
    out = {}
    for key, value in (slurm_cfg or {}).items():
        if key == "additional_parameters":
            if value:
                out["additional_parameters"] = dict(value)
            continue
        if key == "mem_gb":
            if value is not None:
                out["mem"] = f"{int(value)}GB"
            continue
        if key not in SLURM_KEYS:
            raise UserError(f"codesign.dispatcher.slurm.{key} is not a known setting ({sorted(SLURM_KEYS)}, "
                            "mem_gb, additional_parameters)")
        if value is not None and value != []:
            out[SLURM_KEYS[key]] = list(value) if key == "setup" else value
    return out


class SubmititDispatch:
    """fitness(xi, trial_dir) -> dict that runs ``inner(xi, trial_dir)`` as one submitit job and waits for it.
    The settings are codesign.dispatcher's (build_dispatch); ``gpus`` None: every GPU torch sees."""

    def __init__(self, inner: Callable, mode: str, *, timeout_min: float, gpus, gpus_per_job: int, slurm: dict,
                 results_timeout_s: float, poll_s: float):
        if mode not in MODES or mode == "local":
            raise UserError(f"SubmititDispatch mode must be one of {MODES[1:]}, got {mode!r}")
        self.inner, self.mode = inner, mode
        self.timeout_min = float(timeout_min)
        self.gpus_per_job = int(gpus_per_job)
        self.slurm = dict(slurm)
        self.results_timeout_s = float(results_timeout_s)  # wait for a result file after the job ended (slow NFS)
        self.poll_s = float(poll_s)
        self.pool = None
        if mode == "gpus":
            gpus = list(range(_cuda_count())) if gpus is None else [int(g) for g in gpus]
            if not gpus:
                raise UserError("codesign.dispatch=gpus but no GPU is visible (set codesign.dispatcher.gpus or "
                                "use dispatch=submitit_local)")
            self.pool = GpuPool(gpus)
        self._live: set = set()
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._cancelled: set[str] = set()

    def executor(self, folder: Path, gpu: int | None = None):
        if self.mode == "slurm":
            ex = submitit.SlurmExecutor(folder=str(folder))
            params = {"time": max(1, int(round(self.timeout_min))), **slurm_parameters(self.slurm)}
            ex.update_parameters(**params)
            return ex
        ex = submitit.LocalExecutor(folder=str(folder))
        if gpu is not None:
            ex.update_parameters(timeout_min=self.timeout_min, gpus_per_node=1, visible_gpus=[gpu])
        else:  # LocalExecutor sets CUDA_VISIBLE_DEVICES to the first gpus_per_node GPUs ("" for 0: CPU job)
            ex.update_parameters(timeout_min=self.timeout_min, gpus_per_node=self.gpus_per_job)
        return ex

    def __call__(self, xi, trial_dir) -> dict:
        trial_dir = Path(trial_dir)
        trial_dir.mkdir(parents=True, exist_ok=True)
        gpu = self.pool.acquire() if self.pool is not None else None
        try:
            return self._run(xi, trial_dir, gpu)
        finally:
            if gpu is not None:
                self.pool.release(gpu)

    def _run(self, xi, trial_dir: Path, gpu: int | None) -> dict:
        t0 = time.perf_counter()
        if self._stopping.is_set():  # interrupted while this candidate waited for a GPU: submit nothing
            raise DispatchCancelled("not submitted: the co-design run is stopping")
        cancel_stale_attempts(trial_dir)
        job = self.executor(trial_dir / "submitit", gpu).submit(run_job, self.inner, [float(v) for v in xi],
                                                                str(trial_dir))
        job._results_timeout_s = self.results_timeout_s
        (trial_dir / "dispatch.json").write_text(json.dumps({
            "mode": self.mode, "job_id": str(job.job_id), "gpu": gpu, "folder": str(trial_dir / "submitit"),
            "stdout": str(job.paths.stdout), "stderr": str(job.paths.stderr)}))
        with self._lock:
            self._live.add(job)
        try:
            while not job.done():
                if self._stopping.is_set():
                    raise DispatchCancelled(f"{self.mode} job {job.job_id} cancelled")
                time.sleep(self.poll_s)
            out = job.result()
        except UncompletedJobError as e:  # died without a result: killed, segfault, OOM, time limit, scancel
            if self._stopping.is_set():
                raise DispatchCancelled(f"{self.mode} job {job.job_id} cancelled") from None
            elapsed = time.perf_counter() - t0
            tail = " | ".join(str(e).strip().splitlines()[-6:])[-1500:]
            raise TrialError(f"{self.mode} job {job.job_id} died without a result after {elapsed:.0f} s "
                             f"(state {job.state}): {tail} (logs: {job.paths.stdout})",
                             finetune_s=elapsed) from None
        except BaseException:  # KeyboardInterrupt / SystemExit here: do not leave the job computing
            self._cancel(job)
            raise
        finally:
            with self._lock:
                self._live.discard(job)
        if "__error__" in out:
            timings = {k: out.get(k) for k in TIMING_KEYS if k in out}
            raise TrialError(f"{out['__error__']} ({self.mode} job {job.job_id}, logs: {job.paths.stdout})",
                             **timings)
        return out

    def cancel_all(self) -> None:
        """The co-design run is interrupted: cancel the jobs still running (scancel / SIGINT to the local job); their
        trials stay pending (DispatchCancelled), so resume re-runs them."""
        self._stopping.set()
        with self._lock:
            live = list(self._live)
        for job in live:
            self._cancel(job)

    def _cancel(self, job) -> None:
        """Cancel once: a second SIGINT would interrupt the local controller while it waits to SIGKILL its task."""
        with self._lock:
            if job.job_id in self._cancelled:
                return
            self._cancelled.add(job.job_id)
        try:
            job.cancel(check=False)
        except Exception:  # noqa: BLE001 - best effort at shutdown
            pass


def _local_job_alive(pid: int, folder: str) -> bool:
    """Whether pid is still the submitit local controller of this folder (not a recycled pid)."""
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return False
    return b"submitit.local._local" in cmd and folder.encode() in cmd


def cancel_stale_attempts(trial_dir: Path) -> list[str]:
    """Before attempt k of a trial runs, stop the jobs of its earlier attempts that outlived a killed co-design
    process (a local controller is not a child that dies with us; a SLURM job never is): they would hold the GPU the
    new attempt gets, and their result would never be recorded anyway.  Returns the job ids cancelled."""
    trial_dir = Path(trial_dir)
    base = trial_dir.name.split("-retry")[0]
    cancelled = []
    for other in sorted(trial_dir.parent.glob(f"{base}*")):
        if other == trial_dir or other.name.split("-retry")[0] != base or not (other / "dispatch.json").is_file():
            continue
        try:
            info = json.loads((other / "dispatch.json").read_text())
        except (OSError, json.JSONDecodeError):
            continue
        job_id = str(info.get("job_id"))
        if info.get("mode") == "slurm":
            try:
                subprocess.call(["scancel", job_id], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                cancelled.append(job_id)
            except OSError:  # no scancel here (resumed off the cluster): nothing to stop from this machine
                pass
        elif job_id.isdigit() and _local_job_alive(int(job_id), str(info.get("folder"))):
            os.kill(int(job_id), signal.SIGINT)  # as LocalJob.cancel: the controller stops its task (SIGINT, SIGKILL)
            cancelled.append(job_id)
    return cancelled


def _cuda_count() -> int:
    try:
        return torch.cuda.device_count() if torch.cuda.is_available() else 0
    except Exception:  # noqa: BLE001
        return 0


def check_device(cfg, mode: str, gpus_per_job: int) -> None:
    """A job that owns exactly one GPU sees it as cuda:0; any other cuda:k would point at nothing."""
    device = str(cfg.device)
    wants_gpu = mode == "gpus" or (mode in ("slurm", "submitit_local") and gpus_per_job >= 1)
    if wants_gpu and device not in ("cuda", "cuda:0"):
        raise UserError(f"codesign.dispatch={mode} gives each candidate job its own GPU, visible as cuda:0: "
                        f"pass device=cuda:0 (got device={device})")
    if not wants_gpu and device.startswith("cuda"):
        raise UserError(f"codesign.dispatch={mode} with no GPU per job (dispatcher.gpus_per_job="
                        f"{gpus_per_job}) hides every GPU from the job, but device={device}")


def build_dispatch(cfg, inner: Callable) -> SubmititDispatch | None:
    """The dispatcher of cfg.codesign (None for dispatch=local).  ``inner`` runs inside each job."""
    cd = cfg.codesign
    mode = str(cd.dispatch)
    if mode not in MODES:
        raise UserError(f"codesign.dispatch must be one of {list(MODES)}, got {mode!r}")
    if mode == "local":
        return None

    d = OmegaConf.to_container(cd.dispatcher, resolve=True)
    gpj = int(d["gpus_per_job"] if mode != "slurm" else d["slurm"]["gpus_per_job"])
    check_device(cfg, mode, gpj)
    timeout_min = d["timeout_min"]
    if cd.candidate_timeout_s:
        timeout_min = float(cd.candidate_timeout_s) / 60.0
    return SubmititDispatch(inner, mode, timeout_min=float(timeout_min), gpus=d["gpus"],
                            gpus_per_job=gpj, slurm=d["slurm"],
                            results_timeout_s=float(d["results_timeout_s"]),
                            poll_s=float(d["poll_s"]))
