"""Progress of a run: a tqdm bar on a terminal, one plain line per event otherwise.

Shown: shards done, samples (or instances) against the target, agent rows per second of this
run, ETA, failures. Rates and ETA count only the work of this run (not resumed shards).
"""

from __future__ import annotations

import os
import sys
import time
from typing import TextIO

from tqdm import tqdm

from storage.verification import plural


def _duration(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):  # NaN or inf: no estimate yet
        return "?"
    seconds = int(seconds)
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def _is_terminal(stream: TextIO) -> bool:
    """A terminal with room for a bar (a pseudo-terminal of width 0 would show tqdm as nothing)."""
    if not stream.isatty():
        return False
    try:
        return os.get_terminal_size(stream.fileno()).columns > 0
    except (OSError, ValueError):  # a terminal-like stream without a size
        return True


class Progress:
    def __init__(
        self, shards: int, target: int, unit: str, done_shards: int = 0, done: int = 0, stream: TextIO | None = None
    ) -> None:
        self.stream = stream or sys.stderr
        self.shards, self.target = shards, target
        self.noun = unit.removesuffix("s")  # the unit is "samples" or "instances"
        self.done_shards, self.done = done_shards, done
        self.run_done = self.rows = self.failures = 0
        self.started = time.monotonic()
        self.bar: tqdm | None = None
        if _is_terminal(self.stream):
            self.bar = tqdm(total=target, initial=done, unit=unit, file=self.stream, dynamic_ncols=True)
            self._refresh_bar()
        else:
            self.log(f"{done_shards}/{plural(shards, 'shard')}, {done:,}/{plural(target, self.noun)} already done")

    @property
    def rows_per_second(self) -> float:
        return self.rows / max(time.monotonic() - self.started, 1e-9)

    @property
    def eta_seconds(self) -> float:
        if self.run_done == 0:
            return float("nan")
        elapsed = time.monotonic() - self.started
        return elapsed * max(self.target - self.done, 0) / self.run_done

    def shard_done(self, name: str, amount: int, rows: int) -> None:
        self.done_shards += 1
        self.done += amount
        self.run_done += amount
        self.rows += rows
        if self.bar is not None:
            self.bar.update(amount)
            self._refresh_bar()
        else:
            self.log(
                f"[{self.done_shards}/{self.shards}] {name}: {plural(amount, self.noun)} | "
                f"{self.done:,}/{plural(self.target, self.noun)}, {self.rows_per_second:,.0f} agent rows/s, "
                f"ETA {_duration(self.eta_seconds)}, failures {self.failures}"
            )

    def shard_failed(self, message: str) -> None:
        self.failures += 1
        self.log(f"FAILED {message}")
        if self.bar is not None:
            self._refresh_bar()

    def log(self, message: str) -> None:
        if self.bar is not None:
            self.bar.write(message, file=self.stream)
        else:
            print(message, file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()

    def _refresh_bar(self) -> None:
        assert self.bar is not None
        self.bar.set_postfix_str(
            f"shards {self.done_shards}/{self.shards}, {self.rows_per_second:,.0f} rows/s, failures {self.failures}"
        )
