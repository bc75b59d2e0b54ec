"""The LC-MAPF network: size, masking, equivariance, and how messages carry information."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from training.config import ModelConfig
from training.model import LCMAPF
from training_synthetic import PAD, collate_samples, random_batch, random_sample, tiny_model


def test_paper_configuration_has_3_24_million_parameters():
    count = LCMAPF(ModelConfig()).num_parameters()
    assert abs(count - 3.24e6) <= 0.01 * 3.24e6, count


def test_logits_have_one_row_per_agent_and_one_set_per_round():
    model, batch = tiny_model(), random_batch(1, [3, 5])
    with torch.no_grad():
        per_round = model.round_logits(batch["obs"], batch["adj"], rounds=3)
        final = model(batch["obs"], batch["adj"], rounds=3)
    assert per_round.shape == (3, 8, 5) and final.shape == (8, 5)
    torch.testing.assert_close(per_round[-1], final)


def test_samples_in_one_batch_do_not_influence_each_other():
    """Agent rows of other samples (and the statistics of their norms) never leak in."""
    model = tiny_model()
    rng = np.random.default_rng(2)
    first, second = random_sample(rng, 6), random_sample(rng, 9)
    with torch.no_grad():
        alone = model(**{k: v for k, v in collate_samples([first]).items() if k != "sample_ptr"})
        together = collate_samples([first, second])
        both = model(together["obs"], together["adj"])
    torch.testing.assert_close(both[:6], alone, rtol=1e-5, atol=1e-6)


def test_padding_tokens_are_masked_out_of_the_encoder():
    """Whatever the embedding of a `!` token holds, the latents do not change."""
    model, batch = tiny_model(), random_batch(3, [7])
    obs = batch["obs"].long()

    def garbage_at_padding(_module, _inputs, output):
        return torch.where((obs == PAD)[..., None], torch.randn_like(output) * 100, output)

    with torch.no_grad():
        clean = model.encoder(obs)
        handle = model.encoder.token_embedding.register_forward_hook(garbage_at_padding)
        noisy = model.encoder(obs)
        handle.remove()
    torch.testing.assert_close(noisy, clean, rtol=1e-5, atol=1e-6)


def test_empty_adjacency_slots_are_masked_out_of_the_decoder():
    """-1 slots may carry garbage messages: no logit changes."""
    model, batch = tiny_model(), random_batch(4, [5, 8])
    assert (batch["adj"] < 0).any()

    def garbage_in_empty_slots(_module, args):
        latents, heard, heard_mask = args
        return latents, torch.where(heard_mask[..., None], heard, torch.randn_like(heard) * 100), heard_mask

    with torch.no_grad():
        clean = model.round_logits(batch["obs"], batch["adj"], rounds=2)
        handle = model.decoder.register_forward_pre_hook(garbage_in_empty_slots)
        noisy = model.round_logits(batch["obs"], batch["adj"], rounds=2)
        handle.remove()
    torch.testing.assert_close(noisy, clean, rtol=1e-5, atol=1e-6)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), agents=st.lists(st.integers(1, 9), min_size=1, max_size=3))
def test_permuting_agent_rows_permutes_the_logits(seed: int, agents: list[int]):
    model, batch = tiny_model(), random_batch(seed, agents)
    rows = batch["obs"].shape[0]
    order = torch.from_numpy(np.random.default_rng(seed).permutation(rows))  # new row i = old row order[i]
    new_index_of = torch.empty_like(order)
    new_index_of[order] = torch.arange(rows)
    old_adj = batch["adj"][order]
    new_adj = torch.where(old_adj >= 0, new_index_of[old_adj.clamp(min=0)], -1)
    with torch.no_grad():
        logits = model(batch["obs"], batch["adj"])
        permuted = model(batch["obs"][order], new_adj)
    torch.testing.assert_close(permuted, logits[order], rtol=1e-5, atol=1e-6)


def hops_from(adj: np.ndarray, source: int) -> np.ndarray:
    """Fewest adjacency steps from `source` to each row (u hears v when v is in adj[u])."""
    hops = np.full(len(adj), np.iinfo(np.int64).max)
    hops[source], frontier, distance = 0, [source], 0
    while frontier:
        distance += 1
        frontier = [v for u in frontier for v in adj[u] if v >= 0 and hops[v] > distance]
        for v in frontier:
            hops[v] = distance
    return hops


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), agents=st.integers(2, 9), rounds=st.integers(1, 4))
def test_information_travels_exactly_as_many_hops_as_rounds(seed: int, agents: int, rounds: int):
    """Changing agent v's observation changes agent u's logits iff u hears v within `rounds - 1`
    hops: R decoder passes, the first hearing only m^0."""
    model, batch = tiny_model(), random_batch(seed, [agents])
    changed = int(np.random.default_rng(seed).integers(agents))
    obs = batch["obs"].clone()
    obs[changed, :121] = torch.from_numpy(np.random.default_rng(seed + 1).integers(0, 44, 121))
    with torch.no_grad():
        before = model(batch["obs"], batch["adj"], rounds=rounds)
        after = model(obs, batch["adj"], rounds=rounds)
    moved = (after - before).abs().amax(dim=1) > 1e-5
    adj = batch["adj"].numpy()
    reaches = np.array([hops_from(adj, u)[changed] <= rounds - 1 for u in range(agents)])
    np.testing.assert_array_equal(moved.numpy(), reaches)


def test_messages_matter_only_with_rounds():
    """A neighbour's observation reaches an agent iff rounds >= 2 (the paper: R = 1 hears no
    computed message)."""
    model = tiny_model()
    rng = np.random.default_rng(5)
    obs, adj = random_sample(rng, 2)
    adj[0, :2], adj[1, :2] = [0, 1], [1, 0]
    batch = collate_samples([(obs, adj)])
    changed = batch["obs"].clone()
    changed[1, :121] = (changed[1, :121] + 7) % 44
    with torch.no_grad():
        for rounds, expect_change in ((1, False), (2, True), (5, True)):
            delta = model(changed, batch["adj"], rounds=rounds)[0] - model(batch["obs"], batch["adj"], rounds=rounds)[0]
            assert (delta.abs().max() > 1e-5) == expect_change, rounds


def test_message_failure_and_neighbor_limit():
    model, batch = tiny_model(), random_batch(6, [9])
    obs, adj = batch["obs"], batch["adj"]
    generator = torch.Generator().manual_seed(0)
    with torch.no_grad():
        clean = model(obs, adj)
        torch.testing.assert_close(model(obs, adj, message_failure=0.0, generator=generator), clean)
        failed = model(obs, adj, message_failure=1.0, generator=generator)
        alone = model(obs, adj, neighbor_limit=1)
        no_neighbours = model(obs, torch.where(torch.arange(13) == 0, adj, -1))
    has_neighbours = (adj[:, 1:] >= 0).any(dim=1)
    assert has_neighbours.any()
    assert ((failed - clean).abs().amax(dim=1)[has_neighbours] > 1e-5).all()
    torch.testing.assert_close(alone, no_neighbours)
    with pytest.raises(ValueError, match="neighbor_limit"):
        model(obs, adj, neighbor_limit=0)
    with pytest.raises(ValueError, match="message_failure"):
        model(obs, adj, message_failure=1.5)


def test_bf16_autocast_forward_and_backward_on_cpu():
    model, batch = tiny_model().train(), random_batch(7, [4, 6])
    with torch.autocast("cpu", dtype=torch.bfloat16):
        logits = model(batch["obs"], batch["adj"])
    assert logits.dtype == torch.bfloat16 and torch.isfinite(logits.float()).all()
    logits.float().logsumexp(dim=1).sum().backward()
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)
