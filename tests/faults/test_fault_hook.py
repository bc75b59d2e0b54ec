"""mapf.faults: the test-only hook every fault case goes through strikes exactly where asked
(the N-th hit of a point, after N bytes of a file) and nowhere else."""

from __future__ import annotations

import errno
import io
from collections import Counter

import pytest

from mapf import faults


@pytest.fixture
def fault(monkeypatch):
    """Set LCMAPF_FAULT for this process, with fresh hit counts."""
    monkeypatch.setattr(faults, "_hits", Counter())
    return lambda spec: monkeypatch.setenv(faults.ENV_VAR, spec)


def test_a_point_strikes_on_its_nth_hit_only(fault):
    fault("episode#3=enospc")
    faults.reached("episode")
    faults.reached("episode")
    faults.reached("checkpoint")  # another point: not counted
    with pytest.raises(OSError) as error:
        faults.reached("episode")
    assert error.value.errno == errno.ENOSPC and faults.ENV_VAR in str(error.value)
    faults.reached("episode")  # once


def test_a_written_file_fails_after_its_byte_count(fault):
    fault("checkpoint#2=enospc@5")
    untouched = io.BytesIO()
    assert faults.writer("checkpoint", untouched) is untouched  # the first hit: the file itself
    written = io.BytesIO()
    wrapped = faults.writer("checkpoint", written)
    wrapped.write(b"abc")
    with pytest.raises(OSError):
        wrapped.write(b"defgh")
    assert written.getvalue() == b"abcde"  # what a disk that filled up keeps


def test_without_the_variable_nothing_strikes(monkeypatch):
    monkeypatch.delenv(faults.ENV_VAR, raising=False)
    file = io.BytesIO()
    assert faults.writer("checkpoint", file) is file
    faults.reached("episode")


@pytest.mark.parametrize("spec", ["checkpoint=explode", "checkpoint#0=kill", "checkpoint", "=kill", "a#x=kill"])
def test_a_bad_entry_is_named(fault, spec):
    fault(spec)
    with pytest.raises(ValueError, match=f"{faults.ENV_VAR}: bad entry"):
        faults.reached("checkpoint")
