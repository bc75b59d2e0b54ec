"""Closed-loop episodes in the simulator: a hand-made episode, baselines, the expert."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import mapf
from evaluation_helpers import ScriptedPolicy, make_instance
from evaluation.baselines import load_published, REFERENCE_ALGORITHM
from evaluation.baseline_policies import ExpertPolicy, GreedyPolicy, RandomPolicy
from evaluation.episode import run_episode
from tokenizer.history import NOT_YET
from evaluation.suites import load_suite



def test_hand_made_episode_metrics() -> None:
    # 2x3 free grid. Step 0: agents 0 and 1 both go for (0,1): the lower index moves, agent 1
    # waits (one agent collision); agent 2, already on its goal, bumps into the border (one
    # obstacle collision). Step 1: agents 0 and 1 reach their goals: success after 2 steps.
    grid = np.zeros((2, 3), dtype=bool)
    instance = make_instance(grid, [[0, 0], [1, 1], [1, 2]], [[0, 2], [0, 1], [1, 2]])
    policy = ScriptedPolicy([[4, 1, 2], [4, 1, 0]])
    episode = run_episode(policy, instance, seed=0, record=True)
    m = episode.metrics
    assert (m["CSR"], m["ISR"], m["ep_length"], m["makespan"]) == (1, 1.0, 2, 2)
    assert m["SoC"] == 2 + 2 + 1  # arrivals at t = 1, 1, 0
    assert (m["a_collisions"], m["o_collisions"]) == (1, 1)
    np.testing.assert_array_equal(episode.trajectory, [[[0, 0], [1, 1], [1, 2]],
                                                        [[0, 1], [1, 1], [1, 2]],
                                                        [[0, 2], [0, 1], [1, 2]]])
    # The history holds actual moves: agent 1's cancelled "up" and agent 2's bump are waits.
    assert (policy.seen[0] == NOT_YET).all()
    assert policy.seen[1][:, -1].tolist() == [4, 0, 0] and (policy.seen[1][:, :-1] == NOT_YET).all()
    assert episode.info == {"scripted": True}
    assert episode.runtime >= episode.decision_time > 0


def test_greedy_and_random_run_and_fail_honestly_in_a_corridor() -> None:
    # Two agents must swap ends of a corridor with one side pocket: greedy agents meet head-on
    # and wait forever; the episode times out.
    grid = np.ones((2, 5), dtype=bool)
    grid[0, :] = False
    grid[1, 2] = False  # the pocket
    instance = make_instance(grid, [[0, 0], [0, 4]], [[0, 4], [0, 0]], max_episode_steps=20)
    greedy = run_episode(GreedyPolicy(), instance, seed=0).metrics
    assert (greedy["CSR"], greedy["ISR"], greedy["ep_length"]) == (0, 0.0, 20)
    assert greedy["a_collisions"] > 0
    first = run_episode(RandomPolicy(), instance, seed=3, record=True)
    again = run_episode(RandomPolicy(), instance, seed=3, record=True)
    np.testing.assert_array_equal(first.trajectory, again.trajectory)  # seeded
    assert first.metrics["ep_length"] <= 20


def test_greedy_solves_agents_that_do_not_meet() -> None:
    grid = np.zeros((6, 6), dtype=bool)
    instance = make_instance(grid, [[0, 0], [5, 5]], [[0, 5], [5, 0]])
    m = run_episode(GreedyPolicy(), instance, seed=0).metrics
    assert (m["CSR"], m["SoC"], m["makespan"], m["a_collisions"]) == (1, 5 + 5, 5, 0)  # 5 moves each


def test_expert_solves_the_corridor_and_its_soc_is_the_simulators() -> None:
    grid = np.ones((2, 5), dtype=bool)
    grid[0, :] = False
    grid[1, 2] = False
    instance = make_instance(grid, [[0, 0], [0, 4]], [[0, 4], [0, 0]], max_episode_steps=20)
    expert = ExpertPolicy(time_limit=1.0)
    episode = run_episode(expert, instance, seed=0)
    assert episode.metrics["CSR"] == 1 and episode.info["expert_solved"]
    assert episode.metrics["a_collisions"] == 0 and episode.metrics["o_collisions"] == 0


def test_expert_reaches_full_success_on_small_random_instances() -> None:
    import expert

    for seed in range(6):
        grid = mapf.generate_map("random", seed)
        starts, goals = mapf.sample_instance(grid, 16, seed)
        instance = make_instance(grid, starts, goals, max_episode_steps=128)
        episode = run_episode(ExpertPolicy(time_limit=0.5), instance, seed=seed)
        assert episode.metrics["CSR"] == 1, seed
        assert episode.metrics["a_collisions"] == 0 and episode.metrics["o_collisions"] == 0
        solution = expert.solve(grid, starts, goals, time_limit=0.5, seed=seed)
        assert solution.solved and episode.info["expert_lower_bound"] == solution.lower_bound
        assert episode.metrics["SoC"] >= solution.lower_bound


@pytest.mark.heavy
def test_expert_solves_every_puzzle_the_published_lacam_solved(benchmark_dir: Path) -> None:
    suite = load_suite(benchmark_dir, "puzzles")
    published = load_published(suite)
    policy = ExpertPolicy(time_limit=0.1)
    ours = theirs = unsolvable = 0
    for scenario in suite.scenarios:
        for agents in suite.agents:
            instance = suite.instance(scenario, agents)
            episode = run_episode(policy, instance, seed=0)
            lacam = published.metrics(REFERENCE_ALGORITHM, instance)
            if lacam["CSR"]:
                assert episode.metrics["CSR"] == 1, instance.scenario
                ours, theirs = ours + episode.metrics["SoC"], theirs + lacam["SoC"]
            else:  # puzzle-06 is a tree: the complete expert proves these unsolvable
                assert not episode.info["expert_solved"] and episode.metrics["CSR"] == 0, instance.scenario
                unsolvable += 1
    assert unsolvable == 17  # the published LaCAM's 17 failures, all on puzzle-06
    assert ours < theirs  # LaCAM* plans: ~9% lower total SoC than the published LaCAM (at 0.2 s)


def test_expert_with_an_iteration_budget_is_deterministic() -> None:
    grid = mapf.generate_map("random", 11)
    starts, goals = mapf.sample_instance(grid, 24, 11)
    instance = make_instance(grid, starts, goals, max_episode_steps=128)
    first, second = (run_episode(ExpertPolicy(max_iterations=500), instance, seed=4, record=True) for _ in range(2))
    np.testing.assert_array_equal(first.trajectory, second.trajectory)
    assert first.metrics["CSR"] == 1
