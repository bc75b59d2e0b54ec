"""expert.solve: valid plans, costs, optimality, completeness, determinism, budgets."""

from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np
import pytest
from expert_testlib import corridor, optimal_sum_of_loss, small_instances
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import expert
import mapf
from expert import _native

FAST = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def check_solution(grid, starts, goals, sol: expert.Solution) -> None:
    """Every claim a Solution makes about its plan holds."""
    assert sol.lower_bound == int(mapf.start_distances(grid, starts, goals).sum())
    if not sol.solved:
        assert sol.paths is None and sol.sum_of_loss is None and not sol.optimal
        return
    mapf.validate_plan(grid, starts, goals, sol.paths)
    assert sol.sum_of_loss == mapf.sum_of_loss(sol.paths, goals)
    assert sol.soc == mapf.soc(sol.paths, goals)
    assert sol.makespan == mapf.makespan(sol.paths, goals)
    assert sol.lower_bound <= sol.sum_of_loss <= sol.soc
    assert sol.makespan >= sol.makespan_lower_bound
    if sol.optimal:
        assert sol.sum_of_loss <= sol.initial_sum_of_loss
    assert 0 <= sol.first_solution_ms <= sol.total_ms


@FAST
@given(small_instances(), st.integers(0, 3))
def test_lacam_star_plans_are_valid_and_never_worse_than_lacam(instance, seed):
    grid, starts, goals = instance
    first = expert.solve(grid, starts, goals, mode="lacam", seed=seed, max_iterations=400)
    anytime = expert.solve(grid, starts, goals, mode="lacam*", seed=seed, max_iterations=400)
    check_solution(grid, starts, goals, first)
    check_solution(grid, starts, goals, anytime)
    if first.solved:  # the same search up to the first solution, then only improvements
        assert anytime.solved and anytime.initial_sum_of_loss == first.sum_of_loss
        if anytime.optimal:  # proven optimal for the search's objective, sum of loss
            assert anytime.sum_of_loss <= first.sum_of_loss
        else:  # never ranked worse by the refiner's order, sum of loss first by default
            assert (anytime.sum_of_loss, anytime.soc) <= (first.sum_of_loss, first.soc)
        by_soc = expert.solve(grid, starts, goals, mode="lacam*", seed=seed, max_iterations=400,
                              options=expert.SolverOptions(soc_first=True))
        check_solution(grid, starts, goals, by_soc)
        assert by_soc.optimal or (by_soc.soc, by_soc.sum_of_loss) <= (first.soc, first.sum_of_loss)
    assert not (first.unsolvable and anytime.solved)


@FAST
@given(small_instances(), st.booleans())
def test_pibt_mode_plans_are_valid(instance, swap):
    grid, starts, goals = instance
    sol = expert.solve(grid, starts, goals, mode="pibt", max_iterations=300,
                       options=expert.SolverOptions(swap=swap))
    check_solution(grid, starts, goals, sol)
    assert not sol.optimal and not sol.unsolvable


@pytest.mark.heavy
@settings(max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_instances(), st.integers(0, 3), st.sampled_from(expert.MODES))
def test_many_random_instances_give_valid_plans(instance, seed, mode):
    grid, starts, goals = instance
    check_solution(grid, starts, goals, expert.solve(grid, starts, goals, mode=mode, seed=seed, max_iterations=600))


@st.composite
def tiny_instances(draw):
    """2-3 agents on maps of at most 5 x 5 with some obstacles."""
    h, w = draw(st.integers(2, 5)), draw(st.integers(3, 5))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    obstacles = rng.random((h, w)) < draw(st.sampled_from([0.0, 0.15, 0.3]))
    grid = mapf.Grid(obstacles)
    n = draw(st.integers(2, 3))
    if grid.num_free < n + 1:
        obstacles[:] = False
        grid = mapf.Grid(obstacles)
    try:
        starts, goals = mapf.sample_instance(grid, n, draw(st.integers(0, 1000)))
    except ValueError:
        starts, goals = mapf.sample_instance(mapf.Grid(np.zeros((h, w), dtype=bool)), n, 0)
        grid = mapf.Grid(np.zeros((h, w), dtype=bool))
    return grid, starts, goals


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tiny_instances())
def test_lacam_star_proves_the_optimum_of_brute_force(instance):
    grid, starts, goals = instance
    best = optimal_sum_of_loss(grid, starts, goals)
    sol = expert.solve(grid, starts, goals, max_iterations=200_000)
    check_solution(grid, starts, goals, sol)
    if best is None:
        assert sol.unsolvable and not sol.solved
    else:
        assert sol.optimal, "the budget is ample: the search space must be exhausted"
        assert sol.sum_of_loss == best


def test_swapping_in_a_dead_end_corridor_is_reported_unsolvable_quickly():
    grid = corridor(6)
    starts, goals = np.array([[0, 1], [0, 4]]), np.array([[0, 4], [0, 1]])
    begin = time.thread_time()  # this thread's CPU time: what a loaded machine does not inflate
    sol = expert.solve(grid, starts, goals, time_limit=10.0)
    assert time.thread_time() - begin < 1.0  # proven, not waited out
    assert sol.unsolvable and not sol.solved and sol.paths is None


def test_three_agents_in_a_corridor_that_must_reorder_are_unsolvable():
    grid = corridor(5)
    starts, goals = np.array([[0, 0], [0, 2], [0, 4]]), np.array([[0, 4], [0, 2], [0, 0]])
    begin = time.thread_time()
    sol = expert.solve(grid, starts, goals, time_limit=10.0)
    assert sol.unsolvable and time.thread_time() - begin < 1.0


def test_an_unsolvable_pocket_makes_a_large_instance_unsolvable_at_once():
    # A 1x3 pocket (row 0, columns 0-2, walled off) where two agents must swap, beside an open
    # 20 x 20 area with 60 agents: the components are solved apart, the pocket proven unsolvable.
    obstacles = np.zeros((22, 20), dtype=bool)
    obstacles[1, :] = True
    obstacles[0, 3:] = True
    open_area = mapf.Grid(obstacles[2:])
    starts, goals = mapf.sample_instance(open_area, 60, 0)
    starts = np.vstack([[[0, 0], [0, 2]], starts + [2, 0]])
    goals = np.vstack([[[0, 2], [0, 0]], goals + [2, 0]])
    sol = expert.solve(obstacles, starts, goals, time_limit=10.0)
    assert sol.unsolvable and sol.total_ms < 100


def test_components_are_solved_apart_and_their_plans_merged():
    obstacles = np.zeros((9, 9), dtype=bool)
    obstacles[4, :] = True  # two rooms
    grid = mapf.Grid(obstacles)
    starts, goals = mapf.sample_instance(grid, 12, 1)
    sol = expert.solve(grid, starts, goals, max_iterations=20_000)
    check_solution(grid, starts, goals, sol)
    again = expert.solve(grid, starts, goals, max_iterations=20_000)
    np.testing.assert_array_equal(sol.paths, again.paths)


def test_a_goal_in_another_component_is_unsolvable_at_once():
    obstacles = np.zeros((3, 5), dtype=bool)
    obstacles[:, 2] = True
    sol = expert.solve(obstacles, np.array([[0, 0]]), np.array([[0, 4]]), time_limit=5.0)
    assert sol.unsolvable and sol.total_ms < 100


def test_a_side_pocket_lets_two_agents_swap():
    obstacles = np.ones((2, 5), dtype=bool)
    obstacles[0, :] = False
    obstacles[1, 2] = False  # a pocket below the middle of the corridor
    starts, goals = np.array([[0, 0], [0, 4]]), np.array([[0, 4], [0, 0]])
    for mode in expert.MODES:
        sol = expert.solve(obstacles, starts, goals, mode=mode, time_limit=1.0)
        assert sol.solved, mode
        check_solution(mapf.Grid(obstacles), starts, goals, sol)


def test_agents_already_on_their_goals_give_a_one_step_plan():
    grid = np.zeros((3, 3), dtype=bool)
    points = np.array([[0, 0], [2, 2]])
    sol = expert.solve(grid, points, points, time_limit=0.1)
    assert sol.solved and sol.optimal and sol.sum_of_loss == 0
    assert sol.paths.shape == (1, 2, 2)
    assert sol.soc == 2 and sol.makespan == 1  # POGEMA counts one step of waiting


def instance_64_agents(seed: int):
    grid = mapf.generate_map("random", seed, height=20, width=20, density=0.2)
    starts, goals = mapf.sample_instance(grid, 64, seed)
    return grid, starts, goals


@pytest.mark.parametrize("mode", expert.MODES)
def test_same_seed_and_iteration_budget_give_the_same_plan(mode):
    grid, starts, goals = instance_64_agents(1)
    runs = [expert.solve(grid, starts, goals, mode=mode, seed=7, max_iterations=1500) for _ in range(2)]
    assert runs[0].solved
    np.testing.assert_array_equal(runs[0].paths, runs[1].paths)
    assert runs[0].iterations == runs[1].iterations
    other = expert.solve(grid, starts, goals, mode=mode, seed=8, max_iterations=1500)
    assert other.solved  # another seed is another search (plans usually differ; not asserted)


def test_the_time_limit_is_respected():
    grid = mapf.generate_map("random", 3, height=48, width=48, density=0.2)
    starts, goals = mapf.sample_instance(grid, 300, 3)
    # The solver's thread's CPU time (the solve runs in the calling thread): a loaded machine
    # stretches wall time, not this, so the assertion holds on a busy 2-core CI as well.
    begin = time.thread_time()
    sol = expert.solve(grid, starts, goals, time_limit=0.3)
    spent = time.thread_time() - begin
    assert spent < 0.3 + 0.05, f"took {spent:.3f} CPU-s"
    check_solution(grid, starts, goals, sol)


def test_refinement_improves_on_the_first_solution():
    grid, starts, goals = instance_64_agents(0)
    sol = expert.solve(grid, starts, goals, max_iterations=3000)
    assert sol.refine_groups > 0 and sol.refine_improvements > 0
    assert sol.sum_of_loss < sol.initial_sum_of_loss


def test_the_time_limit_holds_while_distance_tables_are_still_being_filled():
    grid = mapf.generate_map("random", 4, height=256, width=256, density=0.1)
    starts, goals = mapf.sample_instance(grid, 3000, 4)
    begin = time.thread_time()
    sol = expert.solve(grid, starts, goals, time_limit=0.05, mode="lacam")
    assert time.thread_time() - begin < 0.05 + 0.05
    assert not sol.solved and not sol.unsolvable and sol.lower_bound == -1


def test_the_gil_is_released_while_solving():
    grid, starts, goals = instance_64_agents(3)
    done = threading.Event()
    count = [0]

    def count_while_solving():
        while not done.is_set():
            count[0] += 1

    counter = threading.Thread(target=count_while_solving)
    counter.start()
    time.sleep(0.01)
    before = count[0]
    time.sleep(0.5)  # the control: the counter alone, under whatever load the machine has
    alone = count[0] - before
    before = count[0]
    expert.solve(grid, starts, goals, time_limit=0.5)
    during = count[0] - before
    done.set()
    counter.join()
    # With the GIL held the counter stops at the call (a few percent of the control).
    assert during > 0.25 * alone, (during, alone)


def test_soc_first_trades_sum_of_loss_for_soc():
    grid, starts, goals = instance_64_agents(2)
    by_loss = expert.solve(grid, starts, goals, max_iterations=3000)
    by_soc = expert.solve(grid, starts, goals, max_iterations=3000, options=expert.SolverOptions(soc_first=True))
    check_solution(grid, starts, goals, by_soc)
    # Measured on this instance: (984, 1052) against (993, 998) as (sum of loss, SoC).
    assert by_soc.soc < by_loss.soc and by_loss.sum_of_loss < by_soc.sum_of_loss


def test_a_shared_distance_table_is_used_and_filled():
    grid, starts, goals = instance_64_agents(2)
    table = mapf.DistanceTable(grid.obstacles, goals)
    shared = expert.solve(grid, starts, goals, max_iterations=500, distances=table)
    own = expert.solve(grid, starts, goals, max_iterations=500)
    np.testing.assert_array_equal(shared.paths, own.paths)
    assert table.tables_allocated == 64 and shared.distance_tables == 64


def test_a_distance_table_for_other_goals_is_refused():
    grid, starts, goals = instance_64_agents(2)
    with pytest.raises(ValueError, match="another goal of agent 0"):
        expert.solve(grid, starts, goals, distances=mapf.DistanceTable(grid.obstacles, goals[::-1].copy()))
    with pytest.raises(ValueError, match="63 agents, not 64"):
        expert.solve(grid, starts, goals, distances=mapf.DistanceTable(grid.obstacles, goals[:63].copy()))


@pytest.mark.parametrize("starts, goals, message", [
    ([[0, 0], [1, 1]], [[2, 2], [1, 1]], r"starts\[1\] = \(1, 1\) is an obstacle"),
    ([[0, 0], [0, 0]], [[2, 2], [2, 0]], r"starts\[1\] and starts\[0\] are both \(0, 0\)"),
    ([[0, 0], [0, 2]], [[2, 2], [2, 2]], r"goals\[1\] and goals\[0\] are both \(2, 2\)"),
    ([[0, 0]], [[2, 2], [2, 0]], "starts has 1 agents but goals has 2"),
    ([[0, 5]], [[2, 2]], r"starts\[0\] = \(0, 5\) is an obstacle or off the grid"),
    ([0, 0], [2, 2], r"starts must have shape \[N, 2\]"),
    (np.zeros((0, 2), dtype=int), np.zeros((0, 2), dtype=int), "the instance has no agents"),
])
def test_bad_instances_are_refused_naming_the_agent(starts, goals, message):
    grid = np.zeros((3, 3), dtype=bool)
    grid[1, 1] = True
    with pytest.raises(ValueError, match=message):
        expert.solve(grid, np.array(starts), np.array(goals))


@pytest.mark.parametrize("kwargs, message", [
    ({"mode": "cbs"}, "mode must be one of"),
    ({"time_limit": 0}, "time_limit must be a positive"),
    ({"max_iterations": -1}, "max_iterations must be >= 0"),
    ({"seed": -3}, "seed must be >= 0"),
])
def test_bad_settings_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        expert.solve(np.zeros((2, 2), dtype=bool), np.array([[0, 0]]), np.array([[1, 1]]), **kwargs)


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="pibt_runs must be at least 1"):
        expert.SolverOptions(pibt_runs=0)
    with pytest.raises(ValueError, match=r"refine_share must be in \[0, 1\]"):
        expert.SolverOptions(refine_share=1.5)


def test_python_option_defaults_are_the_native_defaults():
    native = _native.Options()
    for field in dataclasses.fields(expert.SolverOptions):
        assert getattr(native, field.name) == pytest.approx(field.default), field.name
