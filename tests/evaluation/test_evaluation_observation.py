"""What a policy observes in closed loop: the move history (`executed` moves, the paper's text,
or `intended` actions, the LC-MAPF authors' wrapper) and the tokenizer's neighbour rule, as
settings of `training evaluate`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from evaluation_helpers import ScriptedPolicy, evaluate_main, make_instance
from evaluation.episode import run_episode
from tokenizer.history import NOT_YET


@pytest.mark.parametrize("history, recorded", [("executed", [4, 0, 0]), ("intended", [4, 1, 2])])
def test_the_history_holds_the_moves_made_or_the_actions_chosen(history, recorded):
    # Step 0 on a free 2x3 grid: agents 0 and 1 both go for (0, 1), agent 1 waits instead;
    # agent 2 bumps into the border. Executed: both are waits; intended: up and down.
    instance = make_instance(np.zeros((2, 3), dtype=bool), [[0, 0], [1, 1], [1, 2]], [[0, 2], [0, 1], [1, 2]])
    policy = ScriptedPolicy([[4, 1, 2], [4, 1, 0]])
    episode = run_episode(policy, instance, seed=0, record=True, history=history)
    assert (policy.seen[0] == NOT_YET).all()
    assert policy.seen[1][:, -1].tolist() == recorded and (policy.seen[1][:, :-1] == NOT_YET).all()
    np.testing.assert_array_equal(episode.trajectory[1], [[0, 1], [1, 1], [1, 2]])  # the world is the same
    with pytest.raises(ValueError, match="history must be one of executed, intended, got 'chosen'"):
        run_episode(policy, instance, seed=0, history="chosen")


def _run(benchmark_dir: Path, out: Path, *flags: str) -> int:
    return evaluate_main(["--checkpoint", "pretrained", "--benchmark", str(benchmark_dir), "--suite", "puzzles",
                          "--max-instances", "1", "--agents", "2", "--reference", "none", "--no-plots",
                          "--out", str(out), *flags])


def test_evaluate_plays_with_the_settings_and_keeps_their_episodes_apart(benchmark_dir, tmp_path, capsys):
    out = tmp_path / "intended"
    assert _run(benchmark_dir, out, "--history", "intended", "--neighbours", "manhattan") == 0
    identity = json.loads((out / "run.json").read_text())["identity"]
    assert identity["observation"] == {"neighbours": "manhattan", "history": "intended"}
    # Episodes of other observation settings are not taken for this run's.
    with pytest.raises(SystemExit) as stop:
        _run(benchmark_dir, out)
    assert stop.value.code == 2
    assert "holds episodes of another evaluation (observation" in capsys.readouterr().err
    assert _run(benchmark_dir, tmp_path / "default") == 0
    assert json.loads((tmp_path / "default" / "run.json").read_text())["identity"]["observation"] == {
        "neighbours": "checkpoint", "history": "executed"}


@pytest.mark.parametrize("flags, message", [
    (["--history", "chosen"], "--history: unknown history 'chosen' (choose from executed, intended)"),
    (["--neighbours", "euclid"], "--neighbours: unknown neighbour rule 'euclid'"),
    (["--policy", "greedy", "--history", "intended"], "--history: applies to the model policy only"),
])
def test_bad_observation_settings_are_one_line(benchmark_dir, tmp_path, capsys, flags, message):
    with pytest.raises(SystemExit) as stop:
        evaluate_main(["--benchmark", str(benchmark_dir), "--suite", "puzzles", "--out", str(tmp_path / "out"),
                       *(["--checkpoint", "pretrained"] if "--policy" not in flags else []), *flags])
    err = capsys.readouterr().err.strip()
    assert stop.value.code == 2 and err.count("\n") == 0 and message in err, err
    assert not (tmp_path / "out").exists()
