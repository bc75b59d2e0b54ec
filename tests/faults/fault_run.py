"""Running a command line in a subprocess with one fault set (`LCMAPF_FAULT`)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from mapf.faults import ENV_VAR

REPO = Path(__file__).resolve().parents[2]


def run_with_fault(module: str, args: list[str], fault: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """`python -m MODULE ARGS` with `LCMAPF_FAULT=fault`; its output as text."""
    env = {**os.environ, ENV_VAR: fault, "PYTHONUNBUFFERED": "1"}
    return subprocess.run([sys.executable, "-m", module, *args], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=timeout)


def assert_killed(result: subprocess.CompletedProcess) -> None:
    """The process died of the injected SIGKILL (not of an error before the fault point)."""
    assert result.returncode == -signal.SIGKILL, result.stdout[-2000:] + result.stderr[-3000:]
