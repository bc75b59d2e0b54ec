"""Hand-made states with every expected token written out (docs/design.md 5)."""

from __future__ import annotations

import numpy as np
import pytest

import tokenizer

X = -80  # obstacle, off-grid or unreachable
LO, HI = -40, 40  # differences below -20 / above +20
N_, W_, U_, D_, L_, R_ = "nwudlr"  # history letters
STORES = ("dense", "compact")


def value_ids(values) -> list[int]:
    """Window / coordinate values -> token ids, per the table of docs/design.md 5."""
    special = {-80: 41, -40: 42, 40: 43}
    return [special[v] if v in special else v + 20 for v in values]


def slot_ids(drow, dcol, goal_drow, goal_dcol, history: str, greedy: str) -> list[int]:
    return value_ids([drow, dcol, goal_drow, goal_dcol]) + [44 + "nwudlr".index(h) for h in history] + [
        50 + int(greedy, 2)
    ]


def expected_row(window: list[list[int]], slots: list[list[int]]) -> np.ndarray:
    assert len(window) == 11 and all(len(r) == 11 for r in window)
    row = value_ids([v for r in window for v in r]) + [t for s in slots for t in s]
    return np.array(row + [66] * (256 - len(row)))


def history_ids(text: str) -> list[int]:
    return [-1 if h == "n" else "wudlr".index(h) for h in text]


def run(grid, positions, goals, histories: list[str], store: str, neighbours: str = "path"):
    context = tokenizer.Context(np.array(grid, dtype=bool), np.array(goals), goal_tables=store, neighbours=neighbours)
    return context.tokenize(np.array(positions), np.array([history_ids(h) for h in histories]))


def blank_row() -> list[int]:
    return [X] * 11


@pytest.mark.parametrize("store", STORES)
def test_one_agent_on_an_empty_map(store):
    # 11x11 open map, agent at the centre (5, 5), goal (5, 8): d = |r - 5| + |c - 8| - 3.
    tokens, adjacency = run(np.zeros((11, 11)), [[5, 5]], [[5, 8]], ["nnwru"], store)
    window = [
        [10, 9, 8, 7, 6, 5, 4, 3, 2, 3, 4],
        [9, 8, 7, 6, 5, 4, 3, 2, 1, 2, 3],
        [8, 7, 6, 5, 4, 3, 2, 1, 0, 1, 2],
        [7, 6, 5, 4, 3, 2, 1, 0, -1, 0, 1],
        [6, 5, 4, 3, 2, 1, 0, -1, -2, -1, 0],
        [5, 4, 3, 2, 1, 0, -1, -2, -3, -2, -1],
        [6, 5, 4, 3, 2, 1, 0, -1, -2, -1, 0],
        [7, 6, 5, 4, 3, 2, 1, 0, -1, 0, 1],
        [8, 7, 6, 5, 4, 3, 2, 1, 0, 1, 2],
        [9, 8, 7, 6, 5, 4, 3, 2, 1, 2, 3],
        [10, 9, 8, 7, 6, 5, 4, 3, 2, 3, 4],
    ]
    np.testing.assert_array_equal(
        tokens[0], expected_row(window, [slot_ids(0, 0, 0, 3, "nnwru", "0001")])
    )
    np.testing.assert_array_equal(adjacency[0], [0] + [-1] * 12)
    assert tokens.dtype == np.uint8 and adjacency.dtype == np.int16


@pytest.mark.parametrize("store", STORES)
def test_agent_in_a_corner_sees_off_grid_cells_as_blocked(store):
    # 4x4 open map, agent at (0, 0), goal (3, 3): d(cell) - d(pos) = -(r + c).
    tokens, adjacency = run(np.zeros((4, 4)), [[0, 0]], [[3, 3]], ["nnnnn"], store)
    window = [blank_row() for _ in range(5)] + [
        [X, X, X, X, X, 0, -1, -2, -3, X, X],
        [X, X, X, X, X, -1, -2, -3, -4, X, X],
        [X, X, X, X, X, -2, -3, -4, -5, X, X],
        [X, X, X, X, X, -3, -4, -5, -6, X, X],
        blank_row(),
        blank_row(),
    ]
    np.testing.assert_array_equal(
        tokens[0], expected_row(window, [slot_ids(0, 0, 3, 3, "nnnnn", "0101")])
    )
    np.testing.assert_array_equal(adjacency[0], [0] + [-1] * 12)


@pytest.mark.parametrize("store", STORES)
def test_corridors_behind_a_wall_give_plus_and_minus_40(store):
    # Two corridors (rows 0 and 2) joined only at column 24: what is across the wall is ~50
    # steps away. Agent 0 at (0, 2) with goal (0, 0); agent 1 at (2, 2) with goal (0, 1).
    grid = np.zeros((3, 25))
    grid[1, :24] = 1
    tokens, adjacency = run(grid, [[0, 2], [2, 2]], [[0, 0], [0, 1]], ["nnnnn", "rrrll"], store)
    # Agent 0: d(cell, (0,0)) is c on row 0 and 50 - c on row 2; d(pos) = 2.
    window0 = [blank_row() for _ in range(5)] + [
        [X, X, X, -2, -1, 0, 1, 2, 3, 4, 5],
        blank_row(),
        [X, X, X, HI, HI, HI, HI, HI, HI, HI, HI],
        blank_row(),
        blank_row(),
        blank_row(),
    ]
    # Agent 1: d(cell, (0,1)) is |c - 1| on row 0 and 49 - c on row 2; d(pos) = 47.
    window1 = [blank_row() for _ in range(3)] + [
        [X, X, X, LO, LO, LO, LO, LO, LO, LO, LO],
        blank_row(),
        [X, X, X, 2, 1, 0, -1, -2, -3, -4, -5],
    ] + [blank_row() for _ in range(5)]
    # Each sees the other across the wall (46 steps away, but inside the window).
    np.testing.assert_array_equal(
        tokens[0],
        expected_row(
            window0,
            [slot_ids(0, 0, 0, -2, "nnnnn", "0010"), slot_ids(2, 0, 0, -1, "rrrll", "0001")],
        ),
    )
    np.testing.assert_array_equal(
        tokens[1],
        expected_row(
            window1,
            [slot_ids(0, 0, -2, -1, "rrrll", "0001"), slot_ids(-2, 0, -2, -2, "nnnnn", "0010")],
        ),
    )
    np.testing.assert_array_equal(adjacency, [[0, 1] + [-1] * 11, [1, 0] + [-1] * 11])


@pytest.mark.parametrize("store", STORES)
def test_two_adjacent_agents_see_each_other_with_signed_offsets(store):
    # 7x7 open map. Agent 0 at (3, 3) -> goal (0, 6); agent 1 right of it at (3, 4) -> (6, 0).
    tokens, adjacency = run(np.zeros((7, 7)), [[3, 3], [3, 4]], [[0, 6], [6, 0]], ["wwwww", "nnnul"], store)
    slots = tokens[:, 121:141]
    # Greedy bits ignore agents: agent 1 stands right of agent 0, yet "right" counts as closer.
    np.testing.assert_array_equal(
        slots[0], slot_ids(0, 0, -3, 3, "wwwww", "1001") + slot_ids(0, 1, 3, -3, "nnnul", "0110")
    )
    np.testing.assert_array_equal(
        slots[1], slot_ids(0, 0, 3, -4, "nnnul", "0110") + slot_ids(0, -1, -3, 2, "wwwww", "1001")
    )
    np.testing.assert_array_equal(adjacency[:, :3], [[0, 1, -1], [1, 0, -1]])
    assert (tokens[:, 141:] == 66).all()


@pytest.mark.parametrize("store", STORES)
def test_neighbours_follow_shortest_paths_not_manhattan_distance(store):
    # Wall on column 2 (rows 0..5), open at (6, 2). From agent 0 at (3, 1): agent 1 at (3, 3)
    # is 2 away by Manhattan but 8 by path; agents 3 and 4 tie at 2 (index decides); agent 2
    # is 3 away.
    grid = np.zeros((7, 7))
    grid[0:6, 2] = 1
    positions = [[3, 1], [3, 3], [0, 1], [4, 0], [2, 0]]
    tokens, adjacency = run(grid, positions, positions, ["nnnnn"] * 5, store)
    np.testing.assert_array_equal(adjacency[0], [0, 3, 4, 2, 1] + [-1] * 8)
    offsets = tokens[0, 121:171].reshape(5, 10)[:, :2].astype(int) - 20
    np.testing.assert_array_equal(offsets, [[0, 0], [1, -1], [-1, -1], [-3, 0], [0, 2]])
    # Agent 1 alone behind the wall: the others are 8 or more steps away, in window order.
    np.testing.assert_array_equal(adjacency[1], [1, 0, 3, 4, 2] + [-1] * 8)


@pytest.mark.parametrize("store", STORES)
def test_the_manhattan_rule_orders_by_manhattan_distance_across_the_wall(store):
    # The state above under neighbours="manhattan": from agent 0 at (3, 1), agents 1, 3 and 4
    # are all 2 away (index decides), agent 2 is 3 away; agent 1 (3, 3) has 0 at 2, 3 and 4 at
    # 4, 2 at 5. The slots hold the same offsets, in the new order.
    grid = np.zeros((7, 7))
    grid[0:6, 2] = 1
    positions = [[3, 1], [3, 3], [0, 1], [4, 0], [2, 0]]
    tokens, adjacency = run(grid, positions, positions, ["nnnnn"] * 5, store, "manhattan")
    np.testing.assert_array_equal(adjacency[0], [0, 1, 3, 4, 2] + [-1] * 8)
    offsets = tokens[0, 121:171].reshape(5, 10)[:, :2].astype(int) - 20
    np.testing.assert_array_equal(offsets, [[0, 0], [0, 2], [1, -1], [-1, -1], [-3, 0]])
    np.testing.assert_array_equal(adjacency[1], [1, 0, 3, 4, 2] + [-1] * 8)
    # The window tokens do not depend on the rule.
    path_tokens, _ = run(grid, positions, positions, ["nnnnn"] * 5, store)
    np.testing.assert_array_equal(tokens[:, :121], path_tokens[:, :121])


@pytest.mark.parametrize("store", STORES)
def test_the_manhattan_rule_hears_an_unreachable_agent(store):
    # The pocket state below under neighbours="manhattan": agent 1 walled into (0, 4) is 4 away
    # from agent 0 at (2, 2) and fills its second slot; agent 0 fills agent 1's.
    grid = np.zeros((5, 5))
    grid[0, 3] = grid[1, 4] = 1
    tokens, adjacency = run(grid, [[2, 2], [0, 4]], [[4, 4], [0, 4]], ["nnnnn", "nnnwu"], store, "manhattan")
    np.testing.assert_array_equal(tokens[0, 121:141], slot_ids(0, 0, 2, 2, "nnnnn", "0101")
                                  + slot_ids(-2, 2, -2, 2, "nnnwu", "0000"))
    np.testing.assert_array_equal(tokens[1, 121:141], slot_ids(0, 0, 0, 0, "nnnwu", "0000")
                                  + slot_ids(2, -2, 4, 0, "nnnnn", "0101"))
    assert (tokens[:, 141:] == 66).all()
    np.testing.assert_array_equal(adjacency, [[0, 1] + [-1] * 11, [1, 0] + [-1] * 11])


@pytest.mark.parametrize("store", STORES)
def test_an_unreachable_agent_is_dropped(store):
    # Agent 1 is walled into the corner pocket (0, 4); agent 0 at (2, 2) with goal (4, 4).
    grid = np.zeros((5, 5))
    grid[0, 3] = grid[1, 4] = 1
    tokens, adjacency = run(grid, [[2, 2], [0, 4]], [[4, 4], [0, 4]], ["nnnnn", "nnnnn"], store)
    window0 = [blank_row() for _ in range(3)] + [
        [X, X, X, 4, 3, 2, X, X, X, X, X],
        [X, X, X, 3, 2, 1, 0, X, X, X, X],
        [X, X, X, 2, 1, 0, -1, -2, X, X, X],
        [X, X, X, 1, 0, -1, -2, -3, X, X, X],
        [X, X, X, 0, -1, -2, -3, -4, X, X, X],
    ] + [blank_row() for _ in range(3)]
    window1 = [blank_row() for _ in range(5)] + [[X] * 5 + [0] + [X] * 5] + [
        blank_row() for _ in range(5)
    ]
    np.testing.assert_array_equal(
        tokens[0], expected_row(window0, [slot_ids(0, 0, 2, 2, "nnnnn", "0101")])
    )
    np.testing.assert_array_equal(
        tokens[1], expected_row(window1, [slot_ids(0, 0, 0, 0, "nnnnn", "0000")])
    )
    np.testing.assert_array_equal(adjacency, [[0] + [-1] * 12, [1] + [-1] * 12])


@pytest.mark.parametrize("store", STORES)
def test_more_than_13_agents_keep_the_nearest_by_distance_then_index(store):
    # 5x5 map full of agents, agent k at cell 24 - k (row-major), each on its goal. The
    # observer, agent 18 at (1, 1), has 4 agents at distance 1, 6 at 2 and 6 at 3: the last
    # two slots go to the lowest indices at distance 3 (agents 3 and 7).
    cells = [24 - k for k in range(25)]
    positions = [[c // 5, c % 5] for c in cells]
    tokens, adjacency = run(np.zeros((5, 5)), positions, positions, ["nnnnn"] * 25, store)
    np.testing.assert_array_equal(adjacency[18], [18, 13, 17, 19, 23, 8, 12, 14, 16, 22, 24, 3, 7])
    offsets = [
        (0, 0), (1, 0), (0, 1), (0, -1), (-1, 0), (2, 0), (1, 1), (1, -1), (0, 2), (-1, 1),
        (-1, -1), (3, 0), (2, 1),
    ]
    expected = [slot_ids(dr, dc, dr, dc, "nnnnn", "0000") for dr, dc in offsets]
    np.testing.assert_array_equal(tokens[18, 121:251], np.concatenate(expected))
    assert (adjacency >= 0).all()  # every agent has 13 in reach


@pytest.mark.parametrize("store", STORES)
def test_trajectory_history_and_actions_come_from_the_moves(store):
    # One agent: right, right, down, wait, left, up, then wait at (1, 2).
    path = [[0, 0], [0, 1], [0, 2], [1, 2], [1, 2], [1, 1], [0, 1], [0, 1]]
    context = tokenizer.Context(np.zeros((3, 4), dtype=bool), np.array([[0, 1]]), goal_tables=store)
    tokens, adjacency, actions = context.tokenize_trajectory(np.array(path)[:, None, :])
    histories = ["nnnnn", "nnnnr", "nnnrr", "nnrrd", "nrrdw", "rrdwl", "rdwlu"]
    np.testing.assert_array_equal(actions[:, 0], [4, 4, 2, 0, 3, 1, 0])
    assert actions.dtype == np.uint8 and tokens.shape == (7, 1, 256) and adjacency.shape == (7, 1, 13)
    for t, history in enumerate(histories):
        np.testing.assert_array_equal(tokens[t, 0, 125:130], [44 + "nwudlr".index(h) for h in history])
        step_tokens, _ = context.tokenize(np.array(path[t : t + 1]), np.array([history_ids(history)]))
        np.testing.assert_array_equal(tokens[t], step_tokens)
