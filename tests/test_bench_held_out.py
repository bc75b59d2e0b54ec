"""bench/held_out.py: every policy plays the same episodes, whose outcomes line up for the paired
comparison; run alone, bad arguments end with a usage line and exit 2, before any episode."""

import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "bench" / "held_out.py"
sys.path.insert(0, str(SCRIPT.parent))
import held_out  # noqa: E402


@pytest.mark.parametrize("args, message", [
    (["--checkpoints", "missing.ckpt"], "checkpoints not found"),
    (["--checkpoints", "pretrained", "--agents", "24,x"], "comma list of integers"),
    (["--checkpoints", "pretrained", "--instances", "0"], "agent counts and instances must be positive"),
])
def test_bad_arguments_exit_2_with_a_message(args, message, tmp_path):
    done = subprocess.run([sys.executable, str(SCRIPT), *args], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2 and message in done.stderr


def test_the_same_policy_twice_solves_the_same_episodes_and_the_pairing_sees_no_difference():
    """Two workers finish episodes in any order; each variant's outcomes are listed by episode."""
    spec = {"checkpoint": "pretrained", "sample": True}
    rows, _ = held_out.score({"a": spec, "b": spec, "c": {**spec, "sample": False}}, [8], 3, 101, 2)
    a, b = (next(r for r in rows if r["variant"] == v) for v in "ab")
    assert a["solved"] == b["solved"] and len(a["solved"]["random"]) == len(a["solved"]["mazes"]) == 3
    assert a["mean"]["success"] == sum(a["solved"]["random"] + a["solved"]["mazes"]) / 6
    same, other = held_out.paired(rows, "a")
    assert (same["variant"], same["wins"], same["losses"], same["p"]) == ("b", 0, 0, 1.0)
    assert other["variant"] == "c" and other["wins"] + other["losses"] <= 6


def test_paired_counts_the_episodes_only_one_policy_solved():
    def row(variant, random, mazes):
        return {"variant": variant, "agents": 8, "solved": {"random": random, "mazes": mazes}}

    rows = [row("base", [1, 0, 0, 1], [0, 0]), row("new", [1, 1, 1, 0], [1, 0])]
    (compared,) = held_out.paired(rows, "base")
    assert (compared["wins"], compared["losses"], compared["solved"], compared["baseline_solved"]) == (3, 1, 4, 2)
    assert compared["p"] == 0.625  # 2 x P(X <= 1), X ~ Binomial(4, 1/2)
