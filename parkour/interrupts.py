"""SIGTERM as Ctrl-C: a scheduler's kill stops a job the way an interrupt does.

A dependency-free leaf: parkour's command lines and the codesign side import it without pulling in torch or rsl-rl.
"""

from __future__ import annotations

import contextlib
import signal
import threading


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
