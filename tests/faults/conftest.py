"""Fixtures of the fault-injection suite: each case runs a command under `LCMAPF_FAULT`
(mapf.faults: a SIGKILL or a full disk at a named point), runs it again undisturbed, and
compares with one uninterrupted run."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(TESTS / "training"))  # training_synthetic, test_training_fit's helpers
sys.path.insert(0, str(TESTS / "pipeline"))  # pipeline_helpers


@pytest.fixture(autouse=True)
def no_fault_in_this_process(monkeypatch):
    """Faults are set only in the environment of the subprocess a case disturbs."""
    from mapf.faults import ENV_VAR

    monkeypatch.delenv(ENV_VAR, raising=False)
