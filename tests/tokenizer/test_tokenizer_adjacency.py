"""Adjacency invariants, and the dense and compact goal stores agreeing on maps too large for
the Python reference."""

from __future__ import annotations

import numpy as np
import pytest

import tokenizer
from tokenizer import _native
from tokenizer_reference import bfs
from tokenizer_states import components, random_map, random_state, random_walk


def check_invariants(obstacles, positions, goals, tokens, adjacency):
    n = len(positions)
    labels = components(obstacles)
    assert tokens.shape == (n, 256) and adjacency.shape == (n, 13)
    assert (tokens < 67).all() and (tokens[:, 251:] == 66).all()
    np.testing.assert_array_equal(adjacency[:, 0], np.arange(n))  # self first
    assert ((adjacency >= -1) & (adjacency < n)).all()
    for u in range(n):
        listed = adjacency[u][adjacency[u] >= 0]
        assert (adjacency[u, len(listed) :] == -1).all(), "-1 only pads the end"
        assert len(set(listed.tolist())) == len(listed)
        offsets = positions[listed] - positions[u]
        assert (np.abs(offsets) <= 5).all(), "neighbours are inside the window"
        assert (labels[tuple(positions[listed].T)] == labels[tuple(positions[u])]).all(), "reachable"
        # Slot j describes agent adjacency[u, j]: its offset and its goal's, clamped.
        slots = tokens[u, 121:251].reshape(13, 10).astype(int)
        np.testing.assert_array_equal(slots[: len(listed), :2] - 20, offsets)
        np.testing.assert_array_equal(slots[: len(listed), 2:4] - 20, np.clip(goals[listed] - positions[u], -20, 20))
        assert (slots[len(listed) :] == 66).all(), "empty slots are padding"
        # Every reachable agent in the window is listed unless the 13 slots are full.
        near = (np.abs(positions - positions[u]) <= 5).all(axis=1)
        reachable = near & (labels[tuple(positions.T)] == labels[tuple(positions[u])])
        assert len(listed) == min(13, int(reachable.sum()))


@pytest.mark.parametrize("seed", range(8))
def test_window_distances_are_exact_shortest_paths(seed):
    # The neighbour order's distances come from a search in a small patch when it can prove
    # them exact, from the whole map otherwise; walls with gaps make both happen.
    rng = np.random.default_rng(seed)
    size = int(rng.integers(12, 40))
    obstacles = random_map(rng, size, size, float(rng.uniform(0.0, 0.3)))
    sources = np.argwhere(~obstacles)[rng.permutation(int((~obstacles).sum()))[:60]]
    distances = _native._window_distances(obstacles, sources)
    for (r, c), window in zip(sources, distances):
        expected = np.pad(bfs(obstacles, (int(r), int(c))), 5, constant_values=-1)[r : r + 11, c : c + 11]
        np.testing.assert_array_equal(window, expected, err_msg=f"from {(int(r), int(c))}")


@pytest.mark.parametrize("seed", range(6))
def test_adjacency_invariants_on_random_walks(seed):
    rng = np.random.default_rng(seed)
    obstacles = random_map(rng, int(rng.integers(8, 40)), int(rng.integers(8, 40)), float(rng.uniform(0, 0.35)))
    starts, goals, _ = random_state(rng, obstacles, int(rng.integers(1, 120)))
    paths = random_walk(rng, obstacles, starts, steps=6)
    tokens, adjacency, _ = tokenizer.Context(obstacles, goals).tokenize_trajectory(paths)
    for t in range(len(paths) - 1):
        check_invariants(obstacles, paths[t], goals, tokens[t], adjacency[t])


@pytest.mark.parametrize("seed", range(6))
def test_steps_alone_match_the_whole_trajectory(seed):
    """tokenize_steps at any subset of steps (shuffled, repeated, the first and the last) on a
    fresh context gives the rows of the whole trajectory: histories from the moves before each
    step, window searches of the skipped steps not needed."""
    rng = np.random.default_rng(200 + seed)
    obstacles = random_map(rng, int(rng.integers(8, 40)), int(rng.integers(8, 40)), float(rng.uniform(0, 0.35)))
    starts, goals, _ = random_state(rng, obstacles, int(rng.integers(1, 80)))
    paths = random_walk(rng, obstacles, starts, steps=int(rng.integers(1, 12)))
    steps = len(paths) - 1
    whole = tokenizer.Context(obstacles, goals).tokenize_trajectory(paths)
    asked = np.concatenate([rng.choice(steps, size=int(rng.integers(1, steps + 1))), [0, steps - 1, 0]])
    for expected, got in zip(whole, tokenizer.Context(obstacles, goals).tokenize_steps(paths, asked)):
        np.testing.assert_array_equal(got, expected[asked])


def test_steps_outside_the_plan_are_refused():
    obstacles = np.zeros((4, 4), dtype=bool)
    paths = np.array([[[0, 0]], [[0, 1]]])
    context = tokenizer.Context(obstacles, np.array([[3, 3]]))
    with pytest.raises(ValueError, match=r"steps\[1\] = 1 is not a step of the plan \(0..0\)"):
        context.tokenize_steps(paths, [0, 1])
    with pytest.raises(ValueError, match="steps must be an integer array"):
        context.tokenize_steps(paths, [[0]])


@pytest.mark.parametrize("seed", range(4))
def test_dense_and_compact_stores_agree_on_larger_maps(seed):
    rng = np.random.default_rng(100 + seed)
    size = int(rng.integers(48, 97))
    obstacles = random_map(rng, size, size, float(rng.uniform(0.05, 0.35)))
    starts, goals, _ = random_state(rng, obstacles, int(rng.integers(50, 400)))
    paths = random_walk(rng, obstacles, starts, steps=4)
    dense = tokenizer.Context(obstacles, goals, goal_tables="dense")
    compact = tokenizer.Context(obstacles, goals, goal_tables="compact")
    for expected, got in zip(dense.tokenize_trajectory(paths), compact.tokenize_trajectory(paths)):
        np.testing.assert_array_equal(got, expected)
    check_invariants(obstacles, paths[0], goals, *dense.tokenize(paths[0], np.full((len(goals), 5), -1)))


def test_goal_table_memory():
    obstacles = np.zeros((64, 64), dtype=bool)
    goals = np.argwhere(~obstacles)[:100]
    compact = tokenizer.Context(obstacles, goals, goal_tables="compact")
    dense = tokenizer.Context(obstacles, goals, goal_tables="dense")
    assert compact.goal_table_bytes == dense.goal_table_bytes == 0  # built on first use
    for context in (compact, dense):
        context.tokenize(goals, np.full((100, 5), -1))
    assert compact.goal_table_bytes == 100 * 64 * 64 // 2  # four bits per cell and agent
    assert dense.goal_table_bytes == 100 * 64 * 64 * 4
    # "auto" keeps dense tables while they take at most 64 MiB.
    assert tokenizer.Context(obstacles, goals).goal_tables == "dense"
    big = np.zeros((256, 256), dtype=bool)
    assert tokenizer.Context(big, np.argwhere(~big)[:1000]).goal_tables == "compact"
