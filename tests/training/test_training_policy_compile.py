"""A compiled policy acts as the eager one does (to float rounding), for any number of agents,
and falls back to eager with a warning when torch.compile cannot build its kernels."""

import numpy as np
import pytest
import torch

import mapf
import tokenizer
from training.policy import Policy


def observations(agents: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    grid = mapf.generate_map("random", seed=seed)
    starts, goals = mapf.sample_instance(grid, agents, seed=seed)
    history = np.random.default_rng(seed).integers(-1, 5, size=(agents, 5)).astype(np.int8)
    return tokenizer.Context(grid, goals).tokenize(starts, history)


@pytest.mark.heavy
def test_compiled_policy_equals_eager_for_any_agent_count():
    eager = Policy.load("pretrained")
    compiled = Policy.load("pretrained", compile=True)
    for agents, seed in ((8, 0), (24, 1), (5, 2), (40, 3)):  # new sizes after the first: dynamic shapes
        tokens, adjacency = observations(agents, seed)
        np.testing.assert_allclose(compiled.probabilities(tokens, adjacency),
                                   eager.probabilities(tokens, adjacency), atol=1e-5)
        np.testing.assert_allclose(compiled.probabilities(tokens, adjacency, rounds=1),
                                   eager.probabilities(tokens, adjacency, rounds=1), atol=1e-5)
    assert compiled.compiled


def test_a_failed_compile_plays_on_uncompiled(monkeypatch):
    import torch._inductor.config as inductor

    # No C++ compiler and no cached kernels: what inductor meets on a machine without a toolchain.
    monkeypatch.setattr(inductor.cpp, "cxx", ("/nonexistent/c++",))
    monkeypatch.setattr(inductor, "fx_graph_cache", False)
    monkeypatch.setattr(inductor, "autotune_local_cache", False)
    torch._dynamo.reset()
    tokens, adjacency = observations(6, 4)
    policy = Policy.load("pretrained", compile=True)
    with pytest.warns(UserWarning, match="torch.compile failed"):
        probabilities = policy.probabilities(tokens, adjacency)
    assert not policy.compiled
    np.testing.assert_allclose(probabilities, Policy.load("pretrained").probabilities(tokens, adjacency), atol=1e-6)
    torch._dynamo.reset()
