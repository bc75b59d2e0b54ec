"""The baseline policies and the rollout's bookkeeping, without the simulator."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import mapf
from evaluation_helpers import make_instance
from evaluation.baseline_policies import ACTION_DELTAS, GreedyPolicy, RandomPolicy
from tokenizer.history import NOT_YET, empty_history, push_history


def test_moves_between_and_history() -> None:
    before = np.array([[2, 2], [2, 2], [2, 2], [2, 2], [2, 2]])
    after = before + ACTION_DELTAS
    assert mapf.moves_between(before, after).tolist() == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="not one move"):
        mapf.moves_between(np.array([[0, 0]]), np.array([[1, 1]]))
    history = empty_history(2)
    assert history.dtype == np.int8 and (history == NOT_YET).all()
    for move in (4, 1, 0, 2, 3, 1):
        history = push_history(history, np.array([move, 0], dtype=np.int8))
    assert history[0].tolist() == [1, 0, 2, 3, 1]  # the last five, oldest first
    assert history[1].tolist() == [0, 0, 0, 0, 0]


def test_actions_from_paths_replays_the_paths() -> None:
    paths = np.array([[[0, 0], [1, 1]], [[0, 1], [1, 1]], [[1, 1], [1, 0]], [[1, 1], [0, 0]]])
    actions = mapf.actions_from_paths(paths)
    assert actions.tolist() == [[4, 0], [2, 3], [0, 1]]
    replayed = paths[0] + np.cumsum(ACTION_DELTAS[actions], axis=0)
    np.testing.assert_array_equal(replayed, paths[1:])
    with pytest.raises(ValueError):
        mapf.actions_from_paths(np.array([[[0, 0]], [[2, 0]]]))


def test_random_policy_is_seeded() -> None:
    instance = make_instance(np.zeros((4, 4), bool), [[0, 0], [3, 3]], [[3, 3], [0, 0]])
    policy = RandomPolicy()
    runs = []
    for _ in range(2):
        policy.reset(instance, seed=7)
        runs.append([policy.act(instance.starts, empty_history(2)) for _ in range(20)])
    np.testing.assert_array_equal(runs[0], runs[1])
    assert set(np.concatenate(runs[0]).tolist()) == {0, 1, 2, 3, 4}


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(3, 12), st.integers(3, 12))
def test_greedy_steps_along_a_shortest_path(seed: int, height: int, width: int) -> None:
    rng = np.random.default_rng(seed)
    grid = rng.random((height, width)) < 0.3
    free = np.argwhere(~grid)
    if len(free) < 2:
        return
    agents = min(len(free) // 2, 6)
    picks = rng.permutation(len(free))
    starts, goals = free[picks[:agents]], free[picks[agents:2 * agents]]
    policy = GreedyPolicy()
    policy.reset(make_instance(grid, starts, goals), seed)
    actions = policy.act(starts, empty_history(agents))
    table = mapf.DistanceTable(grid, goals)
    for agent, (action, start) in enumerate(zip(actions, starts)):
        here = table.distance(agent, *start)
        row, col = start + ACTION_DELTAS[action]
        if here <= 0:  # on its goal, or the goal is in another component: it waits
            assert action == 0
        else:
            assert 0 <= row < height and 0 <= col < width and table.distance(agent, row, col) == here - 1


def test_the_shield_turns_greedy_into_pibt() -> None:
    """Two agents swapping ends of a row of an open map: plain greedy walks them into each
    other and they stay stuck (POGEMA cancels both moves); through CS-PIBT one steps aside."""
    from evaluation.episode import run_episode

    instance = make_instance(np.zeros((5, 7), bool), [[2, 0], [2, 6]], [[2, 6], [2, 0]], max_episode_steps=32)
    plain = run_episode(GreedyPolicy(), instance, seed=0).metrics
    assert plain["CSR"] == 0 and plain["a_collisions"] > 0
    for seed in range(5):
        shielded = run_episode(GreedyPolicy(shield="cs-pibt"), instance, seed=seed).metrics
        assert shielded["CSR"] == 1 and shielded["a_collisions"] == 0
        assert shielded["SoC"] <= 2 * 6 + 6  # 6 each on a free row; the side step costs a few more
    with pytest.raises(ValueError, match="unknown shield"):
        GreedyPolicy(shield="lacam")


def test_compile_auto_compiles_from_enough_episodes_per_worker() -> None:
    from evaluation.variants import COMPILE_FROM_EPISODES, compile_setting, should_compile

    assert compile_setting("AUTO") == "auto" and compile_setting("false") is False and compile_setting(True) is True
    assert should_compile("auto", COMPILE_FROM_EPISODES * 2, workers=2)
    assert not should_compile("auto", COMPILE_FROM_EPISODES * 2 - 1, workers=2)
    assert should_compile(True, 1, workers=8) and not should_compile(False, 10**6, workers=1)
