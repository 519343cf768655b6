"""The error of bad input to a job, and the one-line form every user-facing message takes.

A dependency-free leaf: parkour.distributed and the codesign side import it without pulling in torch or rsl-rl.
"""

from __future__ import annotations


class JobError(Exception):
    """Bad input to a job (config, checkpoint, ξ, run dir); the message is a single line."""


def one_line(msg) -> str:
    return " ".join(str(msg).split())
