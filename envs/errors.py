"""The project's two error types and the one-line form of their messages.

``UserError``: what a user has to fix before a job can run: bad input (a config value, an override, ξ, a checkpoint,
a run dir) or something missing on the machine (a CUDA device, an offscreen renderer, viser). Raised before any work
is done; every command line prints its message as one line and exits with status 2.

``TrialError``: a co-design candidate (its fine-tune and evaluation, in this process, a child process or a submitit
job) that failed. It carries the timings the candidate reached, which the trial record keeps; the loop records the
trial as failed and goes on.

A leaf of the import graph: every layer (envs < parkour < codesign) imports it.
"""

from __future__ import annotations


class UserError(ValueError):
    """Bad input, or something missing on the machine; the message says what, in one line."""


class TrialError(RuntimeError):
    """A co-design candidate that failed; ``timings`` (finetune_s, evaluate_s, iterations, checkpoint: what it got
    to) become attributes, which the trial record keeps."""

    def __init__(self, msg: str, **timings):
        super().__init__(msg)
        for k, v in timings.items():
            setattr(self, k, v)


def one_line(msg) -> str:
    return " ".join(str(msg).split())
