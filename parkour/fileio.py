"""Atomic file writes: a temporary file next to the target (``<name>.tmp``), then a rename over it (os.replace).

A reader (the co-design loop, a resumed run) never sees half a file: a write killed midway leaves the target as it
was (and the ``.tmp`` behind). The directory must exist; callers make it where they need to. envs/ may not import
parkour, so its own copy of the pattern stays there (envs/morphology.py).
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

import torch


def _tmp_path(path) -> Path:
    p = Path(path)
    return p.with_name(p.name + ".tmp")


@contextlib.contextmanager
def atomic_open(path, mode: str = "w", *, newline: str | None = None, fsync: bool = False):
    """``open(<path>.tmp, mode)`` for the body of the with block; on leaving it without an exception the file is
    closed (after flush + os.fsync if ``fsync``) and renamed to ``path``. ``newline`` as for open() (``""`` for the
    csv module)."""
    tmp = _tmp_path(path)
    with open(tmp, mode, newline=newline) as f:
        yield f
        if fsync:
            f.flush()
            os.fsync(f.fileno())
    os.replace(tmp, path)


def atomic_write_text(path, text: str, *, fsync: bool = False) -> None:
    """``Path(path).write_text(text)``, atomically."""
    with atomic_open(path, fsync=fsync) as f:
        f.write(text)


def atomic_write_json(path, obj, *, fsync: bool = False, **json_kwargs) -> None:
    """``json.dumps(obj, **json_kwargs)`` (indent, allow_nan, ...) written atomically."""
    atomic_write_text(path, json.dumps(obj, **json_kwargs), fsync=fsync)


def atomic_torch_save(obj, path) -> None:
    """``torch.save(obj, path)``, atomically (a kill mid-save leaves no truncated checkpoint)."""
    tmp = _tmp_path(path)
    torch.save(obj, tmp)
    os.replace(tmp, path)
