"""Fault injection for tests of the retry path: `LCMAPF_FAIL_SHARD=<shard>:<times>[:crash|enospc]`.

The named shard's task fails on its first `<times>` attempts: it raises an exception, or with
`crash` its worker process dies mid-shard (after the first instance is written), as in an
out-of-memory kill, or with `enospc` it raises "No space left on device" there, as on a full
disk. (Faults at named points of any command: `mapf.faults`.) Several shards: separate the entries with commas. Attempts are counted in
a file under the system temporary folder, keyed by the dataset folder, because a retried task
starts in a fresh process; the driver removes the counters when the run ends.
"""

from __future__ import annotations

import errno
import hashlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

ENV_VAR = "LCMAPF_FAIL_SHARD"
MODES = ("raise", "crash", "enospc")
CRASH_EXIT_CODE = 77


class InjectedFault(RuntimeError):
    """The failure a test asked for with LCMAPF_FAIL_SHARD."""


@dataclass(frozen=True)
class Fault:
    shard: str
    times: int
    mode: str
    counter: Path

    def strike(self) -> None:
        """Count this attempt and fail if it is one of the first `times`."""
        self.counter.parent.mkdir(parents=True, exist_ok=True)
        with open(self.counter, "a") as f:
            f.write("x")
        attempt = self.counter.stat().st_size
        if attempt > self.times:
            return
        if self.mode == "crash":
            os._exit(CRASH_EXIT_CODE)
        if self.mode == "enospc":
            raise OSError(errno.ENOSPC, f"{os.strerror(errno.ENOSPC)} (injected in shard {self.shard}, {ENV_VAR})")
        raise InjectedFault(f"injected failure {attempt} of {self.times} in shard {self.shard} ({ENV_VAR})")


def counter_folder(dataset_dir: str | Path) -> Path:
    key = hashlib.sha256(str(Path(dataset_dir).resolve()).encode()).hexdigest()[:16]
    return Path(tempfile.gettempdir()) / f"lcmapf-faults-{key}"


def parse_faults(spec: str | None, dataset_dir: str | Path) -> dict[str, Fault]:
    """Shard name -> Fault from the variable's value; ValueError naming the bad entry."""
    if not spec:
        return {}
    folder = counter_folder(dataset_dir)
    faults = {}
    for entry in spec.split(","):
        parts = entry.strip().split(":")
        if len(parts) not in (2, 3) or not parts[0] or not parts[1].isdigit() or (len(parts) == 3 and parts[2] not in MODES):
            raise ValueError(f"{ENV_VAR}: bad entry {entry!r}; expected <shard>:<times>[:crash|enospc], e.g. mazes-00001:1")
        shard, times, mode = parts[0], int(parts[1]), parts[2] if len(parts) == 3 else "raise"
        faults[shard] = Fault(shard, times, mode, folder / shard)
    return faults
