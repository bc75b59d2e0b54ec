"""bench/held_out.py run alone: bad arguments end with a usage line and exit 2, before any episode."""

import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "bench" / "held_out.py"


@pytest.mark.parametrize("args, message", [
    (["--checkpoints", "missing.ckpt"], "checkpoints not found"),
    (["--checkpoints", "pretrained", "--agents", "24,x"], "comma list of integers"),
    (["--checkpoints", "pretrained", "--instances", "0"], "agent counts and instances must be positive"),
])
def test_bad_arguments_exit_2_with_a_message(args, message, tmp_path):
    done = subprocess.run([sys.executable, str(SCRIPT), *args], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2 and message in done.stderr
