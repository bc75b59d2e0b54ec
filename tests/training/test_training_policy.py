"""The policy API on real instances: tokenizer context + network, argmax and sampling."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import mapf
import training.policy
from training import Policy
from training.model import LCMAPF
from training.policy import ModelPolicy, choose_actions, tempered
from training_synthetic import tiny_model_config

MOVE_ACTION = {(0, 0): 0, (-1, 0): 1, (1, 0): 2, (0, -1): 3, (0, 1): 4}


def tiny_policy() -> Policy:
    torch.manual_seed(0)
    return Policy(LCMAPF(tiny_model_config()))


def instance(agents: int = 12, seed: int = 3):
    grid = mapf.generate_map("random", seed)
    starts, goals = mapf.sample_instance(grid, agents, seed)
    return grid, starts, goals


def with_move(history: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """History after one step: drop the oldest entry, append each agent's actual move."""
    moves = np.array([MOVE_ACTION[tuple(d)] for d in (after - before).tolist()], dtype=np.int8)
    return np.concatenate([history[:, 1:], moves[:, None]], axis=1)


def test_an_episode_of_policy_steps_in_the_simulator():
    grid, starts, goals = instance()
    policy = tiny_policy()
    episode = policy.episode(grid, goals)
    simulator = mapf.Simulator(grid, starts, goals, max_episode_steps=6)
    history = np.full((len(starts), 5), -1, dtype=np.int8)
    while not simulator.done:
        positions = simulator.positions.copy()
        actions = episode.act(positions, history)
        assert actions.dtype == np.int64 and actions.shape == (len(starts),)
        assert ((0 <= actions) & (actions < 5)).all()
        np.testing.assert_array_equal(policy.act(grid, positions, goals, history), actions)  # one-shot form
        history = with_move(history, positions, simulator.step(actions))
    assert simulator.t == 6


def test_probabilities_are_those_of_the_network_on_the_tokenizer_output(monkeypatch):
    import tokenizer

    grid, starts, goals = instance()
    policy = tiny_policy()
    history = np.full((len(starts), 5), -1, dtype=np.int8)
    tokens, adjacency = tokenizer.tokenize(grid, starts, goals, history)
    with torch.no_grad():
        logits = policy.model(torch.from_numpy(tokens), torch.from_numpy(adjacency), rounds=1)
    expected = torch.softmax(logits.double(), dim=1).numpy()
    probabilities = policy.episode(grid, goals).probabilities(starts, history, rounds=1)
    np.testing.assert_allclose(probabilities, expected, rtol=1e-5, atol=1e-7)
    monkeypatch.setattr(training.policy, "ENCODER_CHUNK_ROWS", 5)  # big instances are encoded in chunks
    monkeypatch.setattr(training.policy, "CPU_ENCODER_CHUNK_ROWS", 5)  # smaller ones on CPU
    np.testing.assert_allclose(policy.probabilities(tokens, adjacency, rounds=1), expected, rtol=1e-5, atol=1e-7)


def test_message_failure_draws_come_from_the_given_rng():
    grid, starts, goals = instance()
    episode = tiny_policy().episode(grid, goals)
    history = np.full((len(starts), 5), -1, dtype=np.int8)

    def failed(seed: int) -> np.ndarray:
        return episode.probabilities(starts, history, message_failure=0.5, rng=np.random.default_rng(seed))

    np.testing.assert_array_equal(failed(1), failed(1))
    assert not np.array_equal(failed(1), failed(2))


def test_choose_actions_argmax_and_sampling_frequencies():
    probabilities = np.array([[0.1, 0.2, 0.3, 0.4, 0.0], [0.0, 0.0, 0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(choose_actions(probabilities, None, argmax=True), [3, 4])
    draws = np.stack([choose_actions(probabilities, np.random.default_rng(seed), argmax=False)
                      for seed in range(4000)])
    frequencies = np.bincount(draws[:, 0], minlength=5) / len(draws)
    np.testing.assert_allclose(frequencies, probabilities[0], atol=0.03)
    assert (draws[:, 1] == 4).all()
    first = choose_actions(probabilities, np.random.default_rng(7), argmax=False)
    np.testing.assert_array_equal(choose_actions(probabilities, np.random.default_rng(7), argmax=False), first)


def test_a_temperature_reweights_the_probabilities_and_one_leaves_them():
    probabilities = np.array([[0.1, 0.2, 0.3, 0.4, 0.0], [0.0, 0.0, 0.0, 0.0, 1.0]])
    assert tempered(probabilities, 1.0) is probabilities
    squared = probabilities ** 2 / (probabilities ** 2).sum(axis=1, keepdims=True)
    np.testing.assert_allclose(tempered(probabilities, 0.5), squared, atol=1e-12)
    np.testing.assert_allclose(tempered(probabilities, 0.01)[0], [0, 0, 0, 1, 0], atol=1e-9)  # -> argmax
    flatter = tempered(probabilities, 4.0)[0]
    assert flatter[0] > probabilities[0, 0] and flatter[3] < probabilities[0, 3] and flatter[4] < 1e-12
    with pytest.raises(ValueError, match="temperature must be positive"):
        ModelPolicy(None, sample=True, temperature=0.0)


def test_loading_a_missing_or_foreign_file_is_a_clear_error(tmp_path):
    from training.versions import IncompatibleCheckpoint

    with pytest.raises(FileNotFoundError, match="does not exist"):
        Policy.load(tmp_path / "none.ckpt")
    junk = tmp_path / "junk.ckpt"
    junk.write_text("not a checkpoint")
    with pytest.raises(IncompatibleCheckpoint, match="not a usable training checkpoint"):
        Policy.load(junk)
    torch.save({"state_dict": {}}, tmp_path / "bare.ckpt")
    with pytest.raises(IncompatibleCheckpoint, match="no 'lcmapf' metadata"):
        Policy.load(tmp_path / "bare.ckpt")


def test_a_checkpoint_rewritten_at_the_same_path_loads_anew(tmp_path):
    """load_checkpoint shares one Policy per file content: the same bytes give the same object,
    new bytes under the old name (same size) the new network."""
    path = tmp_path / "policy.ckpt"
    tiny_policy().save(path)
    first = training.policy.load_checkpoint(path)
    assert training.policy.load_checkpoint(str(path)) is first
    torch.manual_seed(1)
    Policy(LCMAPF(tiny_model_config())).save(path)
    second = training.policy.load_checkpoint(path)
    saved = Policy.load(path).model.state_dict()
    assert all(torch.equal(saved[k], v) for k, v in second.model.state_dict().items())
    assert not all(torch.equal(saved[k], v) for k, v in first.model.state_dict().items())
