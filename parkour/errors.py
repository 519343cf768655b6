"""The error of bad input to a job, the one-line form every user-facing message takes, and SIGTERM as Ctrl-C.

A dependency-free leaf: parkour.distributed and the codesign side import it without pulling in torch or rsl-rl.
"""

from __future__ import annotations

import contextlib
import signal
import threading


class JobError(Exception):
    """Bad input to a job (config, checkpoint, ξ, run dir); the message is a single line."""


def one_line(msg) -> str:
    return " ".join(str(msg).split())


def _raise_interrupt(signum, frame):
    # The first SIGTERM stops the job; repeats (`timeout` and a pkill both signalling, a scheduler's retries) are
    # ignored from here on, or they would cut the save of the last iteration short.
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise KeyboardInterrupt


@contextlib.contextmanager
def sigterm_as_interrupt():
    """Within the block (on the main thread), SIGTERM (a scheduler's kill, `timeout`) stops the job as Ctrl-C does:
    a KeyboardInterrupt, which training turns into a saved last iteration and co-design into a pending trial."""
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
