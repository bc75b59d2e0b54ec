"""Helpers of the pipeline tests: CLI runs in and out of process, killing a run, shard contents."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import storage

REPO = Path(__file__).resolve().parents[2]

# Small, deterministic instances (a fixed expert budget) on 2 workers.
COMMON = ["--agents", "4,8", "--max-iterations", "300", "--seed", "3", "--workers", "2"]
# A small dataset: three map types, 10 instances (mix 6/2/2), 2 per shard: 5 shards.
SMALL = ["--maps", "mazes,random,house", "--instances", "10", "--shard-instances", "2", *COMMON]


def run_main(args: list[str]) -> int:
    """`pipeline <args>` in this process; the exit code (SystemExit included)."""
    from pipeline.cli import main

    try:
        return main(args)
    except SystemExit as e:
        return int(e.code or 0)


def cli_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "pipeline.cli", *args]


def start_cli(args: list[str], log: Path, env: dict[str, str] | None = None) -> subprocess.Popen:
    """`pipeline <args>` in a subprocess of its own session (so it and its Ray can be killed
    together), with SIGINT's default action whatever the suite's: a suite started in the
    background by a script (`pytest &`) ignores SIGINT, a child inherits that, and Python then
    never raises KeyboardInterrupt, so a Ctrl-C test would see the run finish instead."""
    return subprocess.Popen(
        cli_command(*args), cwd=REPO, stdout=log.open("w"), stderr=subprocess.STDOUT,
        env={**os.environ, **(env or {})}, start_new_session=True, preexec_fn=_default_sigint,
    )  # fmt: skip


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def kill_session(session_id: int, sig: int = signal.SIGKILL) -> None:
    """Send `sig` to every process of one session (a test's CLI run and the Ray it started), by pid."""
    for _ in range(50):
        pids = [p for p in _session_members(session_id) if p != os.getpid()]
        if not pids:
            return
        for pid in pids:
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        time.sleep(0.1)


def _session_members(session_id: int) -> list[int]:
    members = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        state, session = fields[0], int(fields[3])
        if session == session_id and state != "Z":
            members.append(int(entry.name))
    return members


def shard_contents(dataset: Path) -> dict[str, dict]:
    """Per shard, what must be identical across runs: array checksums and the instance table
    without the measured solve time."""
    opened = storage.open_dataset(dataset)
    out = {}
    for entry in opened.shards:
        sha = {k: v for k, v in entry["sha256"].items() if k != "instances"}
        rows = [{k: v for k, v in row.items() if k != "solve_ms"} for row in opened.shard(entry["name"]).instances]
        out[entry["name"]] = {"sha256": sha, "instances": rows}
    return out
