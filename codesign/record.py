"""``<run dir>/trials.jsonl``: the append-only record a co-design run is rebuilt from.

Line 1 is a ``meta`` record (task, bounds, method, ξ names) that pins the search space: a run dir can only be resumed
by a run asking the same question. Then, per trial, a ``pending`` line is written when the trial starts (its ξ is
fixed from then on) and a ``trial`` line when it finishes (status ``done`` or ``failed``). Every line is a single
``write`` on an O_APPEND descriptor followed by fsync, so a kill leaves at most one torn last line, which readers
ignore with a warning. A pending trial without a final line is what was in flight when the process died; resume runs
it again with the same ξ (a new attempt) and never repeats a finished one, except that a ``retry`` line (written by
a run with codesign.retry_failed=true / heatmap.retry_failed=true) reopens a failed trial: it is pending again, and
its next final line is the one that counts. A ``resume`` line marks where a resumed invocation starts.
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import json
import math
import os
import warnings
from pathlib import Path

from envs.errors import UserError


RECORD_NAME = "trials.jsonl"
FORMAT_VERSION = 1
# Fields that define the question a run answers; a record that differs in any of them belongs to another run.
IDENTITY_KEYS = ("task", "bounds", "method", "xi_names")


class TornRecordWarning(UserWarning):
    pass


def now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _clean(obj):
    """JSON has no NaN/inf; store them as null so every line stays valid JSON for other tools."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def read_record(path: Path) -> tuple[dict | None, list[dict], int]:
    """Parse a record file. Returns (meta, events, n_torn_bytes).

    A last line that is unterminated or not valid JSON is torn (the process died mid-write): it is skipped with a
    warning. A bad line anywhere else means the file was damaged some other way, and is an error.
    """
    data = Path(path).read_bytes()
    lines = data.split(b"\n")
    # split() leaves b"" after a final newline; anything else in the last slot is an unterminated (torn) line.
    tail = lines.pop()
    torn = len(tail)
    events: list[dict] = []
    for i, raw in enumerate(lines):
        if not raw.strip():
            continue
        try:
            events.append(json.loads(raw))
        except (json.JSONDecodeError, UnicodeDecodeError):
            if i == len(lines) - 1 and not tail:
                torn = len(raw) + 1
                break
            raise UserError(f"{path}: line {i + 1} is not valid JSON (record damaged; not a torn last line)") from None
    if torn:
        warnings.warn(f"{path}: ignoring a torn last line ({torn} bytes) left by an interrupted write", TornRecordWarning,
                      stacklevel=2)
    meta = None
    if events:
        if events[0].get("type") != "meta":
            raise UserError(f"{path}: first line is not a co-design meta record; not a co-design record")
        meta, events = events[0], events[1:]
        dim = len(meta.get("xi_names") or ()) or None
        for e in events:  # a ξ of another length would crash the GP and the report much later
            xi = e.get("xi")
            if dim is not None and xi is not None and (not isinstance(xi, list) or len(xi) != dim):
                raise UserError(f"{path}: the {e.get('type')} line of trial {e.get('trial')} has ξ={xi}, this "
                                f"record's morphologies have {dim} values (record damaged)")
    return meta, events, torn


def _same(a, b) -> bool:
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return abs(float(a) - float(b)) <= 1e-9
    return a == b


class TrialRecord:
    """Writer/reader of one run dir's record. Holds an exclusive lock so two processes never interleave trials."""

    def __init__(self, run_dir: Path, meta: dict, *, resume: bool = True, identity_keys=IDENTITY_KEYS):
        self.identity_keys = tuple(identity_keys)
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / RECORD_NAME
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._lock_fd = os.open(self.run_dir / ".codesign.lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self._lock_fd)
            raise UserError(f"another co-design process is using {self.run_dir}") from None
        try:
            self._open(meta, resume)
        except BaseException:
            self.close()
            raise

    def _open(self, meta: dict, resume: bool) -> None:
        self.events: list[dict] = []
        if self.path.exists() and self.path.stat().st_size > 0:
            old, events, torn = read_record(self.path)
            if old is None:
                raise UserError(f"{self.path} holds no meta record; refusing to append to it")
            for key in self.identity_keys:
                if not _same(old.get(key), meta.get(key)):
                    raise UserError(
                        f"{self.path} is a record for {key}={old.get(key)!r}, this run has {key}={meta.get(key)!r}; "
                        "choose another run_dir (nothing was changed)"
                    )
            if not resume:
                raise UserError(f"{self.path} already holds {len(events)} events; pass resume=true to continue "
                                "it or choose another run_dir (nothing was changed)")
            if torn:
                self._set_aside_torn_tail(torn)
            self.meta, self.events = old, events
        else:
            trials = self.run_dir / "trials"
            if trials.is_dir() and any(trials.iterdir()):  # a lost or emptied record: the trials would be redone
                raise UserError(f"{self.run_dir} holds trial directories ({trials}) but no record "
                                f"({RECORD_NAME} is missing or empty); move them away or choose another run_dir "
                                "(nothing was changed)")
            self.meta = {"type": "meta", "version": FORMAT_VERSION, "created": now_iso(), **meta}
            self._append_line(self.meta)
            dfd = os.open(self.run_dir, os.O_RDONLY)  # make the new file's directory entry durable too
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)

    def _set_aside_torn_tail(self, nbytes: int) -> None:
        """Keep the torn bytes in trials.jsonl.torn (evidence, never lost) and cut them off so the next append starts
        on a fresh line."""
        size = self.path.stat().st_size
        with open(self.path, "rb+") as f:
            f.seek(size - nbytes)
            tail = f.read()
            with open(self.path.with_suffix(".jsonl.torn"), "ab") as g:
                g.write(tail + b"\n")
                g.flush()
                os.fsync(g.fileno())
            f.truncate(size - nbytes)
            f.flush()
            os.fsync(f.fileno())

    def _append_line(self, obj: dict) -> None:
        line = (json.dumps(_clean(obj), sort_keys=True, ensure_ascii=False) + "\n").encode()
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            # One write() of the whole line: a kill cuts at most this line, never an earlier one.
            n = os.write(fd, line)
            if n != len(line):
                raise OSError(f"short write to {self.path} ({n}/{len(line)} bytes)")
            os.fsync(fd)
        finally:
            os.close(fd)

    def append(self, obj: dict) -> None:
        obj = {"time": now_iso(), **obj}
        self._append_line(obj)
        self.events.append(_clean(obj))

    def close(self) -> None:
        if getattr(self, "_lock_fd", None) is not None:
            fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            os.close(self._lock_fd)
            self._lock_fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ---- views of the record -------------------------------------------------------------------------------------
    def finished(self) -> list[dict]:
        return finished_trials(self.events)

    def pending(self) -> list[dict]:
        return pending_trials(self.events)

    def next_trial_id(self) -> int:
        ids = [e["trial"] for e in self.events if "trial" in e]
        return max(ids) + 1 if ids else 0


def finished_trials(events: list[dict]) -> list[dict]:
    """Final lines, one per trial id (the first one written wins: a trial is never finished twice), by id. A
    ``retry`` line (codesign.retry_failed) reopens a failed trial: its next final line is the one that counts."""
    out: dict[int, dict] = {}
    for e in events:
        if e.get("type") == "trial" and e["trial"] not in out:
            out[e["trial"]] = e
        elif e.get("type") == "retry":
            out.pop(e["trial"], None)
    return [out[k] for k in sorted(out)]


def pending_trials(events: list[dict]) -> list[dict]:
    """Latest pending (or retry) line of every trial that has no final line after it: those in flight when the
    process died, and the failed trials reopened by a retry line; as pending lines."""
    out: dict[int, dict] = {}
    done: set[int] = set()
    for e in events:
        kind = e.get("type")
        if kind == "trial":
            done.add(e["trial"])
        elif kind in ("pending", "retry") and (kind == "retry" or e["trial"] not in done):
            done.discard(e["trial"])
            out[e["trial"]] = {**e, "type": "pending"}
    return [out[k] for k in sorted(out) if k not in done]


def load_run(run_dir: Path) -> tuple[dict, list[dict]]:
    """Read-only view for reports: (meta, events)."""
    path = Path(run_dir) / RECORD_NAME
    if not path.exists():
        raise UserError(f"{path} does not exist; not a co-design run dir")
    meta, events, _ = read_record(path)
    if meta is None:
        raise UserError(f"{path} is empty")
    return meta, events
