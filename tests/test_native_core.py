"""The shared native core: exact lazy distance tables, one move order and one cost rule for every module."""

import numpy as np
import pytest

import mapf


def test_distance_table_matches_bfs_around_a_wall():
    grid = np.zeros((3, 4), dtype=bool)
    grid[0:2, 1] = True  # a wall forcing a detour
    table = mapf.DistanceTable(grid, np.array([[0, 0]]))
    assert table.distance(0, 0, 0) == 0
    assert table.distance(0, 0, 2) == 6  # down, down, right, right, up, up
    assert table.distance(0, 0, 1) == -1  # obstacle
    expected = np.array([[0, -1, 6, 7], [1, -1, 5, 6], [2, 3, 4, 5]])
    np.testing.assert_array_equal(table.table(0), expected)


def breadth_first_distances(free: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    distance = np.full(free.shape, -1)
    distance[goal] = 0
    frontier = [goal]
    while frontier:
        following = []
        for r, c in frontier:
            for nr, nc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
                if 0 <= nr < free.shape[0] and 0 <= nc < free.shape[1] and free[nr, nc] and distance[nr, nc] < 0:
                    distance[nr, nc] = distance[r, c] + 1
                    following.append((nr, nc))
        frontier = following
    return distance


@pytest.mark.parametrize("width", [1, 17, 63, 64, 65, 130])
def test_whole_tables_match_a_python_search_either_side_of_64_columns(width):
    # Whole tables of maps up to 64 columns come from the bit-parallel search, wider ones and
    # lazily started ones from the queue: both must be the exact distances.
    rng = np.random.default_rng(width)
    obstacles = rng.random((9, width)) < 0.3
    goals = np.argwhere(~obstacles)[rng.choice(int((~obstacles).sum()), size=3, replace=False)]
    table = mapf.DistanceTable(obstacles, goals)
    lazily = mapf.DistanceTable(obstacles, goals)
    for i, goal in enumerate(map(tuple, goals.tolist())):
        expected = breadth_first_distances(~obstacles, goal)
        far = np.unravel_index(int(np.argmax(expected)), expected.shape)
        lazily.distance(i, *far)  # starts the queue search before the whole table is asked for
        np.testing.assert_array_equal(table.table(i), expected)
        np.testing.assert_array_equal(lazily.table(i), expected)


def test_distance_table_is_lazy_and_reports_unreachable():
    grid = np.zeros((3, 3), dtype=bool)
    grid[:, 1] = True  # two separate components
    table = mapf.DistanceTable(grid, np.array([[0, 0], [0, 2]]))
    assert table.tables_allocated == 0
    assert table.distance(0, 0, 2) == -1
    assert table.tables_allocated == 1


def test_one_move_order_and_one_cost_rule_across_the_native_modules():
    import expert
    import tokenizer

    grid = mapf.generate_map("mazes", 3)
    starts, goals = mapf.sample_instance(grid, 12, 0)
    solution = expert.solve(grid, starts, goals, max_iterations=200, seed=0)
    assert solution.solved
    paths = solution.paths
    actions = mapf.actions_from_paths(paths)
    _, _, tokenized = tokenizer.Context(grid, goals).tokenize_trajectory(paths)
    np.testing.assert_array_equal(tokenized, actions)
    simulator = mapf.Simulator(grid, starts, goals, max_episode_steps=len(paths) - 1)
    for t, step in enumerate(actions):
        np.testing.assert_array_equal(simulator.step(step), paths[t + 1])  # a valid plan has no collisions
    np.testing.assert_array_equal(simulator.arrivals, mapf.arrival_times(paths, goals))
    assert (solution.soc, solution.makespan, solution.sum_of_loss) == (
        mapf.soc(paths, goals), mapf.makespan(paths, goals), mapf.sum_of_loss(paths, goals))
