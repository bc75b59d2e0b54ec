"""A trained tiny LC-MAPF in closed loop: decentralisation and the ablation knobs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import mapf
from evaluation_helpers import expert_samples, make_instance, train_tiny_model, write_checkpoint
from evaluation.held_out import held_out_instances, success_rate
from training.policy import ModelPolicy
from evaluation.baseline_policies import GreedyPolicy
from evaluation.episode import run_episode
from tokenizer.history import empty_history

# Heavy: the module trains its tiny model (about 15 s on 2 loaded cores) and plays ~40 episodes.
pytestmark = pytest.mark.heavy


@pytest.fixture(scope="module")
def trained():
    import torch

    from training.policy import Policy

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small batches: a second thread on a loaded machine only costs
    try:
        model, losses = train_tiny_model(expert_samples(instances=6, agents=8, seed=100), steps=20, seed=0)
        assert losses[-1] < losses[0] - 0.1  # it did learn from the expert's actions
        yield Policy(model)
    finally:
        torch.set_num_threads(threads)


def _probabilities(policy, instance, positions, **options) -> np.ndarray:
    player = ModelPolicy(policy, **options)
    player.reset(instance, seed=0)
    return player.probabilities(np.asarray(positions), empty_history(len(positions)))


def test_an_agent_does_not_hear_agents_outside_every_chain(trained) -> None:
    # Group A on the left, group B on the right of a 12x40 open map: no agent of B is within
    # any A agent's 11x11 window, so no chain of neighbours links them.
    grid = np.zeros((12, 40), dtype=bool)
    group_a = [[2, 2], [3, 4], [5, 3], [4, 6]]
    group_b = [[3, 30], [6, 33], [8, 36]]
    goals = [[10, 8], [1, 9], [9, 1], [0, 0], [11, 39], [0, 38], [5, 25]]
    instance = make_instance(grid, group_a + group_b, goals)
    before = _probabilities(trained, instance, group_a + group_b)
    moved_far = _probabilities(trained, instance, group_a + [[3, 31], [7, 33], [10, 37]])
    np.testing.assert_allclose(before[:4], moved_far[:4], rtol=0, atol=1e-6)
    assert np.array_equal(before[:4].argmax(1), moved_far[:4].argmax(1))
    # ... while moving a member of group A changes what its neighbours decide.
    moved_near = _probabilities(trained, instance, [[2, 2], [3, 4], [5, 3], [3, 7]] + group_b)
    assert np.abs(before[:3] - moved_near[:3]).max() > 1e-4


def _trajectories(policy, instances, **options) -> list[np.ndarray]:
    player = ModelPolicy(policy, **options)
    return [run_episode(player, instance, seed=i, record=True).trajectory for i, instance in enumerate(instances)]


@pytest.fixture(scope="module")
def crowded():
    return held_out_instances("random", count=2, agents=24, seed=1, max_episode_steps=16)


@pytest.fixture(scope="module")
def undisturbed(trained, crowded):
    return _trajectories(trained, crowded)


@pytest.mark.parametrize("options", [{"message_failure": 1.0}, {"neighbor_limit": 1}, {"comm_rounds": 1}])
def test_disturbing_communication_changes_the_results(trained, crowded, undisturbed, options) -> None:
    step0 = [_probabilities(trained, x, x.starts) for x in crowded]
    disturbed0 = [_probabilities(trained, x, x.starts, **options) for x in crowded]
    assert max(np.abs(a - b).max() for a, b in zip(step0, disturbed0)) > 1e-3
    disturbed = _trajectories(trained, crowded, **options)
    assert any(a.shape != b.shape or not np.array_equal(a, b) for a, b in zip(undisturbed, disturbed))


def test_episodes_are_deterministic(trained, crowded, undisturbed) -> None:
    again = _trajectories(trained, crowded[:1])
    np.testing.assert_array_equal(again[0], undisturbed[0])


class GreedyOracle:
    """A stand-in for `training.Policy` whose probabilities put all mass on the greedy move."""

    def episode(self, grid, goals, distances=None, neighbours=None):
        oracle = GreedyPolicy()
        oracle.reset(make_instance(grid, goals, goals), seed=0)

        class Episode:
            def probabilities(self, positions, history, rounds=None, message_failure=0.0,
                              neighbor_limit=None, rng=None):
                return np.eye(5)[oracle.act(positions, history)]

        return Episode()


def test_success_rate_is_the_share_of_solved_episodes() -> None:
    open_map = make_instance(np.zeros((6, 6), dtype=bool), [[0, 0], [5, 5]], [[0, 5], [5, 0]])
    corridor = np.ones((2, 5), dtype=bool)
    corridor[0, :] = corridor[1, 2] = False
    swap = make_instance(corridor, [[0, 0], [0, 4]], [[0, 4], [0, 0]], max_episode_steps=20)
    assert [run_episode(GreedyPolicy(), x, seed=0).metrics["CSR"] for x in (open_map, swap)] == [1, 0]
    assert success_rate(ModelPolicy(GreedyOracle()), [open_map, swap, open_map]) == pytest.approx(2 / 3)
    assert success_rate(ModelPolicy(GreedyOracle()), [mapf.Instance(swap.grid, swap.starts, swap.goals)]) == 0.0
    with pytest.raises(ValueError):
        success_rate(ModelPolicy(GreedyOracle()), [])


def test_success_rate_through_the_shield() -> None:
    row_swap = make_instance(np.zeros((5, 7), bool), [[2, 0], [2, 6]], [[2, 6], [2, 0]], max_episode_steps=32)
    assert success_rate(ModelPolicy(GreedyOracle()), [row_swap]) == 0.0  # head-on, both moves cancelled forever
    assert success_rate(ModelPolicy(GreedyOracle(), shield="cs-pibt"), [row_swap]) == 1.0  # PIBT sends one aside


def test_success_rate_of_the_trained_model(trained) -> None:
    instances = held_out_instances("random", count=2, agents=6, seed=2, max_episode_steps=24)
    player = ModelPolicy(trained)
    rate = success_rate(player, instances)
    assert rate == np.mean([run_episode(player, x, seed=i).metrics["CSR"] for i, x in enumerate(instances)])


def test_sampling_and_the_shield_run(trained) -> None:
    instance = held_out_instances("random", count=1, agents=16, seed=3, max_episode_steps=24)[0]
    sampled, again = (_trajectories(trained, [instance], sample=True)[0] for _ in range(2))
    np.testing.assert_array_equal(sampled, again)  # sampling is seeded by the episode
    shielded = run_episode(ModelPolicy(trained, shield="cs-pibt"), instance, seed=0).metrics
    assert shielded["a_collisions"] == 0  # CS-PIBT resolves every conflict before the simulator
    both = run_episode(ModelPolicy(trained, shield="cs-pibt", sample=True), instance, seed=0).metrics
    assert both["a_collisions"] == 0


def test_evaluate_a_checkpoint_with_a_sweep(trained, benchmark_dir: Path, tmp_path: Path) -> None:
    from evaluation_helpers import evaluate_main as main

    ckpt = tmp_path / "tiny.ckpt"
    write_checkpoint(trained.model, ckpt)
    out = tmp_path / "eval"
    assert main(["--checkpoint", str(ckpt), "--benchmark", str(benchmark_dir), "--suite", "puzzles",
                 "--agents", "2", "--max-instances", "1", "--message-failure", "0,1", "--neighbor-limit", "1,13",
                 "--expert-time-limit", "0.2", "--no-plots", "--out", str(out)]) == 0
    rows = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    variants = {(r["policy"], r.get("message_failure"), r.get("neighbor_limit")) for r in rows}
    assert variants == {("model", 0.0, 1), ("model", 0.0, 13), ("model", 1.0, 1), ("model", 1.0, 13),
                        ("expert", None, None)}
    assert len(rows) == 5
    summary = json.loads((out / "summary.json").read_text())
    assert [e["variant"] for e in summary][:2] == ["model p=0.0 k=1 argmax", "model p=0.0 k=13 argmax"]
