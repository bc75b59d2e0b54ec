"""Bad input gives one clear ValueError (naming the array, agent or step), never a crash, and
leaves the context usable."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mapf
import tokenizer

GRID = np.zeros((5, 6), dtype=bool)
GRID[2, 1:5] = True  # a wall: (2, 1)..(2, 4) are obstacles
GOALS = np.array([[0, 0], [4, 5], [0, 5]])
POSITIONS = np.array([[1, 1], [3, 3], [0, 4]])
HISTORY = np.full((3, 5), -1, dtype=np.int8)


@pytest.fixture
def context():
    return tokenizer.Context(GRID, GOALS)


def with_row(array: np.ndarray, index: int, row) -> np.ndarray:
    changed = array.copy()
    changed[index] = row
    return changed


@pytest.mark.parametrize(
    "grid, message",
    [
        (GRID.astype(np.int64), "grid must be a bool array"),
        (GRID[0], "grid must be a bool array"),
        ([[False, True]], "grid must be a bool array"),
        (np.zeros((0, 4), dtype=bool), "non-empty"),
    ],
)
def test_bad_grid(grid, message):
    with pytest.raises(ValueError, match=message):
        tokenizer.Context(grid, np.zeros((0, 2), dtype=np.int64))


@pytest.mark.parametrize("neighbours", ["Manhattan", "", "euclid"])
def test_an_unknown_neighbour_rule(neighbours):
    with pytest.raises(ValueError, match=f"neighbours must be 'path' or 'manhattan', got '{neighbours}'"):
        tokenizer.Context(GRID, GOALS, neighbours=neighbours)
    with pytest.raises(ValueError, match="neighbours must be 'path' or 'manhattan'"):
        no_plans = {name: np.zeros((1,) if name.endswith("_ptr") else (0, 2) if name in ("map_shape", "starts",
                                                                                      "goals") else (0,), dtype)
                    for name, dtype in tokenizer.context.PLAN_ARRAY_DTYPES.items()}
        tokenizer.tokenize_samples(no_plans, np.zeros(0, int), np.zeros(0, int), neighbours=neighbours)


@pytest.mark.parametrize(
    "goals, message",
    [
        (GOALS[:, :1], r"goals must have shape \[N, 2\]"),
        (GOALS.astype(float), "goals must be an integer array"),
        (GOALS[0], "goals must be an integer array"),
        (with_row(GOALS, 1, (2, 2)), r"goals\[1\] = \(2, 2\) is an obstacle"),
        (with_row(GOALS, 2, (5, 0)), r"goals\[2\] = \(5, 0\) is an obstacle or off the grid"),
    ],
)
def test_bad_goals(goals, message):
    with pytest.raises(ValueError, match=message):
        tokenizer.Context(GRID, goals)


@pytest.mark.parametrize(
    "positions, message",
    [
        (POSITIONS[:2], r"positions has shape \[2, 2\], expected \[3, 2\]"),
        (POSITIONS.astype(np.float32), "positions must be an integer array"),
        (POSITIONS[:, :, None], "positions must be an integer array"),
        (with_row(POSITIONS, 1, (2, 3)), r"positions\[1\] = \(2, 3\) is an obstacle or off the grid"),
        (with_row(POSITIONS, 0, (-1, 0)), r"positions\[0\] = \(-1, 0\) is an obstacle or off the grid"),
        (with_row(POSITIONS, 2, (0, 6)), r"positions\[2\] = \(0, 6\) is an obstacle or off the grid"),
        (with_row(POSITIONS, 2, (2**40, 0)), r"positions\[2\] = \(1099511627776, 0\) is an obstacle"),
        (with_row(POSITIONS, 2, (1, 1)), r"positions\[2\] = \(1, 1\) is also positions\[0\]"),
    ],
)
def test_bad_positions(context, positions, message):
    with pytest.raises(ValueError, match=message):
        context.tokenize(positions, HISTORY)


def test_unreachable_goal():
    grid = GRID.copy()
    grid[2, :] = True  # the wall now cuts the map in two
    with pytest.raises(ValueError, match=r"positions\[1\] = \(3, 3\): agent 1 cannot reach its goal \(0, 5\)"):
        tokenizer.Context(grid, np.array([[0, 0], [0, 5]])).tokenize(np.array([[1, 1], [3, 3]]), HISTORY[:2])


@pytest.mark.parametrize(
    "history, message",
    [
        (HISTORY[:, :4], r"history has shape \[3, 4\], expected \[3, 5\]"),
        (HISTORY[:2], r"history has shape \[2, 5\], expected \[3, 5\]"),
        (HISTORY.astype(float), "history must be an integer array"),
        (with_row(HISTORY, 1, (0, 1, 2, 3, 5)), r"history\[1, 4\] = 5 is not an action id \(-1..4\)"),
        (with_row(HISTORY, 2, (-2, 1, 2, 3, 4)), r"history\[2, 0\] = -2 is not an action id"),
        (with_row(HISTORY.astype(np.int64), 0, (300, 0, 0, 0, 0)), "history holds values outside int8"),
    ],
)
def test_bad_history(context, history, message):
    with pytest.raises(ValueError, match=message):
        context.tokenize(POSITIONS, history)


def path_of(*steps) -> np.ndarray:
    return np.array(steps, dtype=np.int64)


@pytest.mark.parametrize(
    "paths, message",
    [
        (POSITIONS, "paths must be an integer array"),
        (np.zeros((0, 3, 2), dtype=np.int64), r"paths has shape \[0, 3, 2\]"),
        (path_of(POSITIONS[:2]), r"paths has shape \[1, 2, 2\], expected \[T \+ 1, 3, 2\]"),
        (
            path_of(POSITIONS, with_row(POSITIONS, 2, (0, 2))),
            r"agent 2 jumps from \(0, 4\) at step 0 to \(0, 2\) at step 1, not one move",
        ),
        (
            path_of(POSITIONS, with_row(POSITIONS, 1, (3, 4)), with_row(POSITIONS, 1, (2, 4))),
            r"paths\[2\]\[1\] = \(2, 4\) is an obstacle",
        ),
        (
            path_of(POSITIONS, [[0, 1], [3, 3], [0, 3]], [[0, 1], [3, 3], [0, 2]], [[0, 1], [3, 3], [0, 1]]),
            r"paths\[3\]\[2\] = \(0, 1\) is also paths\[3\]\[0\]",
        ),
    ],
)
def test_bad_paths(context, paths, message):
    with pytest.raises(ValueError, match=message):
        context.tokenize_trajectory(paths)


def test_bad_distances_and_goal_tables():
    with pytest.raises(TypeError, match="distances must be a mapf.DistanceTable"):
        tokenizer.Context(GRID, GOALS, distances=np.zeros((5, 6)))
    with pytest.raises(ValueError, match="another grid or goals"):
        tokenizer.Context(GRID, GOALS, distances=mapf.DistanceTable(GRID, GOALS[::-1].copy()))
    with pytest.raises(ValueError, match="another grid or goals"):
        tokenizer.Context(GRID, GOALS, distances=mapf.DistanceTable(~GRID | GRID, GOALS[:0].copy()))
    with pytest.raises(ValueError, match="needs goal_tables='dense'"):
        tokenizer.Context(GRID, GOALS, distances=mapf.DistanceTable(GRID, GOALS), goal_tables="compact")
    with pytest.raises(ValueError, match="goal_tables must be 'auto', 'dense' or 'compact'"):
        tokenizer.Context(GRID, GOALS, goal_tables="sparse")


@pytest.mark.parametrize("store", ["dense", "compact"])
@settings(max_examples=150, deadline=None)
@given(
    rows=st.lists(st.integers(-2, 6), min_size=3, max_size=3),
    cols=st.lists(st.integers(-2, 7), min_size=3, max_size=3),
    history=st.lists(st.integers(-3, 6), min_size=15, max_size=15),
)
def test_any_input_fails_cleanly_and_leaves_the_context_usable(store, rows, cols, history):
    context = tokenizer.Context(GRID, GOALS, goal_tables=store)
    expected = tokenizer.Context(GRID, GOALS, goal_tables=store).tokenize(POSITIONS, HISTORY)
    try:
        tokens, adjacency = context.tokenize(np.array([rows, cols]).T, np.array(history).reshape(3, 5))
        assert tokens.shape == (3, 256) and (tokens < 67).all()
    except ValueError:
        pass
    again = context.tokenize(POSITIONS, HISTORY)
    np.testing.assert_array_equal(again[0], expected[0])
    np.testing.assert_array_equal(again[1], expected[1])
