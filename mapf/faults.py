"""Test-only fault injection at named points: `LCMAPF_FAULT=POINT[#HIT]=ACTION[@BYTES],...`.

The code calls `reached(POINT)` at a moment worth interrupting, and wraps a file it writes in
`writer(POINT, file)`. The fault strikes on the HIT-th time (default 1) this process reaches
POINT: with `@BYTES` once BYTES bytes of that file are written (the first BYTES go to the
file, as a disk that filled up or a process killed mid-write leaves them), else at once.
ACTION: `kill` (SIGKILL this process: no handler, no cleanup, as an out-of-memory kill or a
preempted machine), `enospc` (raise OSError ENOSPC, as a full disk) or `interrupt` (raise
KeyboardInterrupt, as Ctrl-C at that moment).

Points: `checkpoint` (every training checkpoint file), `replace:NAME` (every atomic write of a
file called NAME, after its content is on disk and before the rename: `replace:manifest.json`),
`episodes` (evaluation's episodes.jsonl, one wrapped file per run), `episode` (after each
evaluation row is logged), `dagger:STAGE` (a DAgger stage finished but not yet recorded),
`generate:summary` (every shard made and checked, the summary not yet printed).
Hits are counted per process; with the variable unset every call is a dictionary lookup.
"""

from __future__ import annotations

import errno
import os
import re
import signal
from collections import Counter
from dataclasses import dataclass
from typing import IO, Any, NoReturn

ENV_VAR = "LCMAPF_FAULT"
ACTIONS = ("kill", "enospc", "interrupt")
_ENTRY = re.compile(r"(?P<point>[^#=,]+)(?:#(?P<hit>\d+))?=(?P<action>[a-z]+)(?:@(?P<bytes>\d+))?")


@dataclass(frozen=True)
class Fault:
    point: str
    hit: int
    action: str
    after_bytes: int | None

    def strike(self, filename: str | None = None) -> NoReturn:
        if self.action == "kill":
            os.kill(os.getpid(), signal.SIGKILL)  # delivered at once: the raise below never runs
        if self.action == "interrupt":
            raise KeyboardInterrupt  # what Ctrl-C raises in the main thread
        raise OSError(errno.ENOSPC, f"{os.strerror(errno.ENOSPC)} (injected by {ENV_VAR})", filename)


def parse(spec: str) -> dict[str, Fault]:
    """Point -> Fault from the variable's value; ValueError naming a bad entry."""
    faults = {}
    for entry in filter(None, (part.strip() for part in spec.split(","))):
        match = _ENTRY.fullmatch(entry)
        if match is None or match["action"] not in ACTIONS or match["hit"] == "0":
            raise ValueError(f"{ENV_VAR}: bad entry {entry!r}; expected POINT[#HIT]=kill|enospc|interrupt[@BYTES], "
                             "e.g. checkpoint#3=kill@4096")
        faults[match["point"]] = Fault(match["point"], int(match["hit"] or 1), match["action"],
                                       None if match["bytes"] is None else int(match["bytes"]))
    return faults


_hits: Counter[str] = Counter()
_parsed: tuple[str, dict[str, Fault]] = ("", {})


def _due(point: str) -> Fault | None:
    """The fault of `point` if this call is its HIT-th (counts the call)."""
    global _parsed
    spec = os.environ.get(ENV_VAR, "")
    if not spec:
        return None
    if spec != _parsed[0]:
        _parsed = (spec, parse(spec))
    fault = _parsed[1].get(point)
    if fault is None:
        return None
    _hits[point] += 1
    return fault if _hits[point] == fault.hit else None


def reached(point: str) -> None:
    """Strike here if a fault is due at `point`."""
    fault = _due(point)
    if fault is not None:
        fault.strike()


def writer(point: str, file: IO[Any]) -> IO[Any]:
    """`file` itself, or, when a fault is due at `point`, a stand-in that strikes after the
    fault's byte count (at once without one)."""
    fault = _due(point)
    if fault is None:
        return file
    if fault.after_bytes is None:
        fault.strike(getattr(file, "name", None))
    return _FailingFile(file, fault)


class _FailingFile:
    """Passes writes through to `file` until `fault.after_bytes` are written, then strikes."""

    def __init__(self, file: IO[Any], fault: Fault) -> None:
        self._file, self._fault, self._left = file, fault, fault.after_bytes or 0

    def write(self, data: Any) -> int:
        if len(data) <= self._left:
            self._left -= len(data)
            return self._file.write(data)
        self._file.write(data[:self._left])
        self._file.flush()
        self._left = 0
        self._fault.strike(getattr(self._file, "name", None))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._file, name)
