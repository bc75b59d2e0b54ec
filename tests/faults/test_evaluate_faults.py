"""`training evaluate` SIGKILLed mid-run: between two rows (the next episode in play) and in
the middle of a row's append. Running the same command again plays only what is missing and
ends with the undisturbed run's episodes.jsonl rows and summary, none duplicated."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fault_run import assert_killed, run_with_fault
from training.cli import main

EPISODES = 6  # greedy and the expert reference on 3 puzzles
TIMINGS = ("runtime", "decision_time", "expert_solve_ms")  # measured, so they differ between runs


def evaluate_args(benchmark_dir: Path, out: Path) -> list[str]:
    return ["evaluate", "--benchmark", str(benchmark_dir), "--out", str(out), "--suite", "puzzles", "--agents", "2",
            "--expert-iterations", "20", "--no-plots", "--policy", "greedy", "--max-instances", "3", "--workers", "1"]


def outcome(out: Path) -> tuple[list[dict], list[dict]]:
    """(episodes.jsonl rows, summary.json entries) without the measured timings."""
    rows = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    summary = json.loads((out / "summary.json").read_text())
    return [{k: v for k, v in r.items() if k not in TIMINGS} for r in rows], \
        [{k: v for k, v in s.items() if k not in TIMINGS} for s in summary]


@pytest.fixture(scope="module")
def undisturbed(tmp_path_factory, benchmark_dir) -> tuple[list[dict], list[dict], int]:
    """The undisturbed outcome, and the length of its first episodes.jsonl line."""
    out = tmp_path_factory.mktemp("undisturbed")
    assert main(evaluate_args(benchmark_dir, out)) == 0
    rows, summary = outcome(out)
    assert len(rows) == EPISODES
    return rows, summary, len((out / "episodes.jsonl").read_text().splitlines()[0])


@pytest.fixture(scope="session")
def benchmark_dir() -> Path:
    from evaluation.suites import default_benchmark_dir

    return default_benchmark_dir()


@pytest.mark.parametrize("where", ["between rows", "mid-row"])
def test_a_killed_evaluation_finishes_with_the_same_rows_and_summary(undisturbed, benchmark_dir, tmp_path, capsys,
                                                                     where):
    rows, summary, first_line = undisturbed
    out = tmp_path / "out"
    # Mid-row: 30 characters into the second row (rows are hundreds long; timings vary by a few).
    fault = "episode#3=kill" if where == "between rows" else f"episodes=kill@{first_line + 30}"
    assert_killed(run_with_fault("training.cli", evaluate_args(benchmark_dir, out), fault))
    logged = (out / "episodes.jsonl").read_text()
    if where == "between rows":
        assert logged.count("\n") == 3 and logged.endswith("}\n")
    else:
        assert logged.count("\n") == 1 and not logged.endswith("\n"), "the kill tore the second row"
    assert not (out / "summary.json").exists()
    whole = logged.count("\n")

    capsys.readouterr()
    assert main(evaluate_args(benchmark_dir, out)) == 0
    # Only what the kill interrupted is played again: the whole rows are kept, a torn one is not.
    assert f"{whole} of {EPISODES} episodes already played, {EPISODES - whole} to go" in capsys.readouterr().err
    assert outcome(out) == (rows, summary)
