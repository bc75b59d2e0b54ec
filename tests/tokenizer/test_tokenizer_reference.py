"""The C++ tokenizer against the pure-Python reference on random states and walks, under both
neighbour rules (docs/design.md 5: "path" and "manhattan")."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mapf
import tokenizer
from tokenizer_reference import RULES, Distances, reference_actions, reference_history, reference_tokenize
from tokenizer_states import components, random_map, random_state, random_walk

STORES = ("dense", "compact")


def draw_map(rng: np.random.Generator) -> np.ndarray:
    """A 5x5..30x30 map with 0-35% obstacles and at least one free cell."""
    while True:
        height, width = (int(x) for x in rng.integers(5, 31, size=2))
        obstacles = random_map(rng, height, width, float(rng.uniform(0.0, 0.35)))
        if not obstacles.all():
            return obstacles


def assert_matches_reference(obstacles, positions, goals, history, distances=None, rule="path"):
    expected_tokens, expected_adjacency = reference_tokenize(obstacles, positions, goals, history, distances, rule)
    for store in STORES:
        context = tokenizer.Context(obstacles, goals, goal_tables=store, neighbours=rule)
        tokens, adjacency = context.tokenize(positions, history)
        np.testing.assert_array_equal(tokens, expected_tokens, err_msg=f"tokens, {store} store, {rule} rule")
        np.testing.assert_array_equal(adjacency, expected_adjacency, err_msg=f"adjacency, {store} store, {rule} rule")
    return expected_tokens, expected_adjacency


@pytest.mark.heavy  # ~25 s of CPU per rule, nearly all in the Python reference
@pytest.mark.parametrize("rule", RULES)
def test_2000_random_states_match_the_reference(rule):
    rng = np.random.default_rng(20240604)
    seen = {"blocked": 0, "far_below": 0, "far_above": 0, "full": 0, "alone": 0, "at_goal": 0, "walled_off": 0}
    for _ in range(200):
        obstacles = draw_map(rng)
        distances, labels = Distances(obstacles), components(obstacles)
        for _ in range(10):
            positions, goals, history = random_state(rng, obstacles, int(rng.integers(1, 81)), labels)
            tokens, adjacency = assert_matches_reference(obstacles, positions, goals, history, distances, rule)
            window = tokens[:, :121]
            seen["blocked"] += int((window == 41).sum())
            seen["far_below"] += int((window == 42).sum())
            seen["far_above"] += int((window == 43).sum())
            seen["full"] += int((adjacency[:, -1] >= 0).sum())
            seen["alone"] += int((adjacency[:, 1] < 0).sum())
            seen["at_goal"] += int((positions == goals).all(axis=1).sum())
            seen["walled_off"] += dropped_agents(labels, positions)  # left out by "path", heard by "manhattan"
    # The states exercised every case the contract distinguishes.
    assert all(count > 0 for count in seen.values()), seen


def dropped_agents(labels: np.ndarray, positions: np.ndarray) -> int:
    """(observer, agent) pairs inside a window in different components (the agent cannot be reached)."""
    label = labels[positions[:, 0], positions[:, 1]]
    near = (np.abs(positions[:, None, :] - positions[None, :, :]) <= 5).all(axis=2)
    return int((near & (label[:, None] != label[None, :])).sum())


def several_components(rng: np.random.Generator) -> np.ndarray:
    """A 8..21-cell map at 0-30 % obstacles cut by one to three whole walls (no gap): two or
    more components, many agents within a window of agents walled off from them."""
    while True:
        height, width = (int(x) for x in rng.integers(8, 22, size=2))
        obstacles = rng.random((height, width)) < rng.uniform(0.0, 0.3)
        for _ in range(int(rng.integers(1, 4))):
            if rng.random() < 0.5:
                obstacles[int(rng.integers(1, height - 1)), :] = True
            else:
                obstacles[:, int(rng.integers(1, width - 1))] = True
        labels = components(obstacles)
        if len(np.unique(labels[labels >= 0])) >= 2:
            return obstacles


@pytest.mark.parametrize("rule", RULES)
def test_both_rules_match_the_reference_on_maps_of_several_components(rule):
    rng = np.random.default_rng(26)
    walled_off_heard = rows_that_differ = 0
    for _ in range(40):
        obstacles = several_components(rng)
        distances, labels = Distances(obstacles), components(obstacles)
        positions, goals, history = random_state(rng, obstacles, int(rng.integers(1, 61)), labels)
        _, adjacency = assert_matches_reference(obstacles, positions, goals, history, distances, rule)
        label = labels[positions[:, 0], positions[:, 1]]
        walled_off_heard += sum(int((label[row[row >= 0]] != label[u]).sum()) for u, row in enumerate(adjacency))
        other = "manhattan" if rule == "path" else "path"
        rows_that_differ += int((adjacency != reference_tokenize(obstacles, positions, goals, history, distances,
                                                                  other)[1]).any(axis=1).sum())
    # The rules disagree on these states, and only the Manhattan rule hears across a wall.
    assert rows_that_differ > 0
    assert (walled_off_heard > 0) == (rule == "manhattan"), walled_off_heard


@pytest.mark.parametrize("store", STORES)
@pytest.mark.parametrize("rule", RULES)
def test_random_walks_match_the_reference_step_by_step(store, rule):
    rng = np.random.default_rng(7)
    for _ in range(12):
        obstacles = draw_map(rng)
        distances = Distances(obstacles)
        starts, goals, _ = random_state(rng, obstacles, int(rng.integers(1, 40)))
        paths = random_walk(rng, obstacles, starts, steps=int(rng.integers(0, 9)))
        context = tokenizer.Context(obstacles, goals, goal_tables=store, neighbours=rule)
        tokens, adjacency, actions = context.tokenize_trajectory(paths)
        np.testing.assert_array_equal(actions, reference_actions(paths))
        for t in range(len(paths) - 1):
            expected = reference_tokenize(obstacles, paths[t], goals, reference_history(paths, t), distances, rule)
            np.testing.assert_array_equal(tokens[t], expected[0], err_msg=f"step {t}")
            np.testing.assert_array_equal(adjacency[t], expected[1], err_msg=f"step {t}")


@settings(max_examples=60, deadline=None)
@given(
    height=st.integers(1, 16),
    width=st.integers(1, 16),
    density=st.floats(0.0, 0.5),
    agents=st.integers(0, 40),
    seed=st.integers(0, 2**32 - 1),
    rule=st.sampled_from(RULES),
)
def test_any_small_state_matches_the_reference(height, width, density, agents, seed, rule):
    rng = np.random.default_rng(seed)
    obstacles = random_map(rng, height, width, density)
    if obstacles.all():
        agents = 0
    positions, goals, history = random_state(rng, obstacles, agents) if agents else (
        np.zeros((0, 2), np.int64), np.zeros((0, 2), np.int64), np.zeros((0, 5), np.int8)
    )
    assert_matches_reference(obstacles, positions, goals, history, rule=rule)


@pytest.mark.parametrize("rule", RULES)
def test_a_larger_map_matches_the_reference(rule):
    rng = np.random.default_rng(11)
    obstacles = random_map(rng, 70, 70, 0.25)
    positions, goals, history = random_state(rng, obstacles, 150)
    assert_matches_reference(obstacles, positions, goals, history, rule=rule)


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("width", [33, 63, 64, 65])
def test_maps_either_side_of_the_bit_parallel_search_width_match_the_reference(width, rule):
    # Up to 64 columns the window distances come from mapf::BitGrid, above from the patch and
    # queue searches; walls make windows that need the whole map, pockets other components.
    rng = np.random.default_rng(width)
    obstacles = random_map(rng, 12, width, 0.3)
    obstacles[2:10, width // 2] = True
    positions, goals, history = random_state(rng, obstacles, 40)
    assert_matches_reference(obstacles, positions, goals, history, rule=rule)


def test_a_mapf_grid_is_accepted_like_its_obstacle_array():
    rng = np.random.default_rng(5)
    obstacles = draw_map(rng)
    positions, goals, history = random_state(rng, obstacles, 20)
    from_grid = tokenizer.Context(mapf.Grid(obstacles), goals).tokenize(positions, history)
    from_array = tokenizer.tokenize(obstacles, positions, goals, history)
    for a, b in zip(from_grid, from_array):
        np.testing.assert_array_equal(a, b)


def test_a_shared_distance_table_gives_the_same_tokens():
    rng = np.random.default_rng(3)
    obstacles = draw_map(rng)
    positions, goals, history = random_state(rng, obstacles, 30)
    table = mapf.DistanceTable(obstacles, goals)
    context = tokenizer.Context(obstacles, goals, distances=table)
    del table  # the context keeps it alive
    assert context.goal_tables == "dense"
    np.testing.assert_array_equal(
        context.tokenize(positions, history)[0], reference_tokenize(obstacles, positions, goals, history)[0]
    )


def test_the_rule_is_the_contexts_and_path_by_default():
    rng = np.random.default_rng(9)
    obstacles = several_components(rng)
    positions, goals, history = random_state(rng, obstacles, 40)
    assert tokenizer.Context(obstacles, goals).neighbours == tokenizer.DEFAULT_NEIGHBOURS == "path"
    assert tokenizer.Context(obstacles, goals, neighbours="manhattan").neighbours == "manhattan"
    for rule in RULES:  # the one-off call and a shared table follow the rule too
        expected = reference_tokenize(obstacles, positions, goals, history, rule=rule)
        table = mapf.DistanceTable(obstacles, goals)
        for tokens, adjacency in (tokenizer.tokenize(obstacles, positions, goals, history, neighbours=rule),
                                  tokenizer.Context(obstacles, goals, table, neighbours=rule).tokenize(positions,
                                                                                                     history)):
            np.testing.assert_array_equal(tokens, expected[0])
            np.testing.assert_array_equal(adjacency, expected[1])
