"""Warp's process-wide settings for the simulator: where compiled kernels are cached, what Warp prints, and how long
this process spent compiling kernels.

Warp compiles each kernel module the first time a process uses it and keeps the binary in its kernel cache; a process
whose cache already holds the module (same code, same options) only loads it, in milliseconds. A cold cache costs
about a minute on a 2-core CPU and minutes on a GPU for the simulator's modules (MuJoCo-Warp's solver, collision,
Newton's glue, ours): separate processes (co-design candidates run as jobs, tests, benchmarks) therefore share one
cache directory, ``warp.cache_dir`` in conf/job_defaults.yaml.

Processes that start together on a cold cache (a batch of candidate jobs) would each compile the same modules:
``first_build_lock`` lets the first simulator build of each process take a lock file in the cache, so one compiles
and the others wait for it and then load (one line says so).

Warp reports every module load through its logger (``warp.set_logger``), with "(compiled)" or "(cached)" and the
time it took. The logger installed here sums those (``compile_stats``), prints one line once a process has compiled
for ``warp.compile_notice_s`` seconds (so a cold cache is not a silent minute), and passes Warp's info messages (its
banner, the module loads) to stdout only with ``verbose``. Warnings and errors always go through Warp's own logger.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import os
import re
import threading
from pathlib import Path

import warp as wp

from envs.config import CONF_DIR
from omegaconf import OmegaConf

REPO = Path(__file__).resolve().parents[1]
# "Module <name> <hash> load on device 'cpu' took 123.45 ms  (compiled)"
_LOAD = re.compile(r"^\s*Module (\S+).* load on device '([^']*)'.* took ([0-9.]+) ms\s+\((compiled|cached)\)")


@dataclasses.dataclass
class CompileStats:
    """Warp module loads of this process: ``compiled`` modules and the seconds they took, ``cached`` ones loaded."""

    compiled: int = 0
    compile_s: float = 0.0
    cached: int = 0
    load_s: float = 0.0

    def since(self, earlier: "CompileStats") -> "CompileStats":
        return CompileStats(*(a - b for a, b in zip(dataclasses.astuple(self), dataclasses.astuple(earlier))))


class _WarpLog:
    """A Warp logger (warp.Logger protocol): counts module loads, filters info output, delegates warnings."""

    def __init__(self, fallback):
        self.fallback = fallback  # Warp's default logger: warnings (through warnings.warn) and errors
        self.verbose = True
        self.notice_s: float | None = None
        self.noticed = False
        self.stats = CompileStats()
        self._lock = threading.Lock()

    def debug(self, message: str) -> None:
        if self.verbose:
            self.fallback.debug(message)

    def info(self, message: str) -> None:
        m = _LOAD.match(message)
        if m is not None:
            ms = float(m.group(3)) / 1e3
            with self._lock:
                if m.group(4) == "compiled":
                    self.stats.compiled += 1
                    self.stats.compile_s += ms
                else:
                    self.stats.cached += 1
                    self.stats.load_s += ms
                notice = (m.group(4) == "compiled" and not self.verbose and not self.noticed
                          and self.notice_s is not None and self.stats.compile_s >= self.notice_s)
                self.noticed = self.noticed or notice
            if notice:
                print(f"[warp] compiling simulator kernels into {wp.config.kernel_cache_dir}: a cold cache, about a "
                      "minute on a CPU and minutes on a GPU, once per cache and code version", flush=True)
        if self.verbose:
            self.fallback.info(message)

    def warning(self, message: str, category=None, stacklevel: int = 1) -> None:
        self.fallback.warning(message, category, stacklevel=stacklevel + 1)

    def error(self, message: str) -> None:
        self.fallback.error(message)


_log: _WarpLog | None = None


def _logger() -> _WarpLog:
    global _log
    if _log is None:
        _log = _WarpLog(wp.get_logger())
        wp.set_logger(_log)
    return _log


def resolve_cache_dir(cache_dir) -> Path | None:
    """``warp.cache_dir`` as an absolute path (a relative one is relative to the repository, so every process of a
    run, whatever its working directory, finds the same cache); None: Warp's own choice (WARP_CACHE_PATH, else the
    user cache directory)."""
    if cache_dir in (None, ""):
        return None
    p = Path(os.path.expanduser(str(cache_dir)))
    return p if p.is_absolute() else REPO / p


def initialized() -> bool:
    import warp._src.context as ctx  # Warp has no public "is initialized" query

    return ctx.runtime is not None


def configure(cache_dir, *, verbose: bool, compile_notice_s: float | None) -> None:
    """Set Warp's kernel cache (before Warp initializes; later calls leave the cache of the running process as it
    is), and install the logger that counts module loads and keeps Warp's info output to ``verbose``; the values
    of a job config's warp.cache_dir, verbose and warp.compile_notice_s (None: no compile notice)."""
    path = resolve_cache_dir(cache_dir)
    if path is not None and not initialized():
        wp.config.kernel_cache_dir = str(path)  # Warp appends its version: <path>/<warp version>
    log = _logger()
    log.verbose = bool(verbose)
    log.notice_s = None if compile_notice_s is None else float(compile_notice_s)


def configure_from(cfg) -> None:
    """configure() from a job config (conf/job_defaults.yaml's ``warp`` node and ``verbose``)."""
    configure(cfg.warp.cache_dir, verbose=bool(cfg.verbose), compile_notice_s=cfg.warp.compile_notice_s)


def ensure_configured() -> None:
    """configure() with conf/job_defaults.yaml's values, unless this process configured Warp already (a simulator
    built outside a job: tests, envs.stand)."""
    if _log is None:
        configure_from(OmegaConf.load(CONF_DIR / "job_defaults.yaml"))


_built = False


@contextlib.contextmanager
def first_build_lock(what: str = "simulator"):
    """Around the first simulator build of this process: an exclusive lock on ``<kernel cache>/build.lock``, so
    that of several processes building at once on a cold cache one compiles and the others, once it is done, load
    what it compiled. Later builds of the process (its modules are loaded) and filesystems without locks go
    through at once."""
    global _built
    if _built:
        yield
        return
    wp.init()  # the cache directory is settled from here on
    path = Path(str(wp.config.kernel_cache_dir)) / "build.lock"
    try:
        f = open(path, "a")
    except OSError:
        f = None
    try:
        if f is not None:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                print(f"[warp] another process is building a {what} with the kernel cache {path.parent}: waiting "
                      "for it, then loading what it compiled", flush=True)
                fcntl.flock(f, fcntl.LOCK_EX)
            except OSError:  # no locks on this filesystem
                pass
        yield
        _built = True
    finally:
        if f is not None:
            f.close()  # releases the lock


def compile_stats() -> CompileStats:
    """The module loads counted so far in this process (a copy); zero before configure()."""
    return dataclasses.replace(_log.stats) if _log is not None else CompileStats()


def cache_dir() -> str | None:
    """The kernel cache in use (after Warp initialized), or the one it will use."""
    return wp.config.kernel_cache_dir
