"""Shared helpers of the training tests: tiny models and synthetic, schema-valid batches.

(A uniquely named module, not conftest.py, so test files can import it: `tests/training` is on
sys.path under pytest's default import mode.)
"""

from __future__ import annotations

import numpy as np
import torch

from tokenizer.vocab import NUM_SLOTS, NUM_TOKENS, PAD, SLOT_TOKENS, WINDOW_CELLS
from training.config import ModelConfig


def tiny_model_config(**changes) -> ModelConfig:
    """A network small enough for many CPU forwards per test, same architecture as the paper's."""
    values = dict(width=32, heads=2, head_dim=16, encoder_layers=1, latent_tokens=4, latent_width=16,
                  decoder_layers=1, rounds=3)
    values.update(changes)
    return ModelConfig(**values)


def tiny_model(seed: int = 0, **changes):
    """A tiny LCMAPF in eval mode, its weights drawn from `seed`."""
    from training.model import LCMAPF

    torch.manual_seed(seed)
    return LCMAPF(tiny_model_config(**changes)).eval()


def random_batch(seed: int, agents: list[int]) -> dict[str, torch.Tensor]:
    """A collated batch of random samples with these agent counts."""
    rng = np.random.default_rng(seed)
    return collate_samples([random_sample(rng, n) for n in agents])


def random_sample(rng: np.random.Generator, agents: int) -> tuple[np.ndarray, np.ndarray]:
    """One timestep of `agents` agents: tokens uint8 [n, 256] and LOCAL adjacency int16 [n, 13].

    Self first, then distinct other agents; a slot's 10 tokens are `!` exactly when it is empty,
    as the tokenizer writes them.
    """
    obs = np.full((agents, NUM_TOKENS), PAD, dtype=np.uint8)
    obs[:, :WINDOW_CELLS] = rng.integers(0, 44, size=(agents, WINDOW_CELLS))
    adj = np.full((agents, NUM_SLOTS), -1, dtype=np.int16)
    for u in range(agents):
        others = rng.permutation(np.delete(np.arange(agents), u))
        count = rng.integers(0, min(NUM_SLOTS - 1, agents - 1) + 1)
        adj[u, 0], adj[u, 1 : 1 + count] = u, others[:count]
        filled = 1 + count
        obs[u, WINDOW_CELLS : WINDOW_CELLS + SLOT_TOKENS * filled] = rng.integers(0, PAD, size=SLOT_TOKENS * filled)
    return obs, adj


def collate_samples(samples: list[tuple[np.ndarray, np.ndarray]]) -> dict[str, torch.Tensor]:
    """The storage collate contract: rows of all samples, adjacency moved to batch rows."""
    offsets = np.cumsum([0] + [len(obs) for obs, _ in samples])
    adj = np.concatenate([np.where(a >= 0, a.astype(np.int64) + start, -1) for (_, a), start in
                          zip(samples, offsets)])
    return {
        "obs": torch.from_numpy(np.concatenate([obs for obs, _ in samples])),
        "adj": torch.from_numpy(adj),
        "sample_ptr": torch.from_numpy(offsets.astype(np.int64)),
    }


GREEDY_TOKEN = 121 + 9  # slot 0 (the agent itself), 10th token: its greedy-direction bits
MOVES = np.array([[0, 0], [-1, 0], [1, 0], [0, -1], [0, 1]])  # wait, up, down, left, right
WINDOW_OFFSETS = np.stack(np.meshgrid(np.arange(-5, 6), np.arange(-5, 6), indexing="ij"), -1).reshape(121, 2)


def labelled_sample(rng: np.random.Generator, agents: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`random_sample` labelled the way an expert moves on an empty map: each agent's window
    holds `d(cell, goal) - d(agent, goal)` for a goal straight up/down/left/right (or the agent
    stands on its goal: wait), its greedy bits agree, and the action (uint8 [n]) is that move."""
    obs, adj = random_sample(rng, agents)
    actions = rng.integers(0, 5, size=agents)
    toward_goal = -(WINDOW_OFFSETS @ MOVES[actions].T).T  # one step closer per cell toward the goal
    at_goal = np.abs(WINDOW_OFFSETS).sum(axis=1)[None, :]
    obs[:, :121] = 20 + np.where(actions[:, None] == 0, at_goal, toward_goal)
    obs[:, GREEDY_TOKEN] = 50 + np.array([0, 8, 4, 2, 1])[actions]  # up = 8, down = 4, left = 2, right = 1
    return obs, adj, actions.astype(np.uint8)


def write_dataset(root, train_shards: int = 2, samples_per_shard: int = 24, seed: int = 0) -> dict:
    """A small schema-valid dataset folder (zarr) of labelled samples, with `train_shards`
    training shards and one validation shard; returns its manifest config."""
    from storage import Manifest, ShardWriter
    from storage.manifest import shard_split

    config = {"synthetic": "labelled", "seed": seed}
    manifest = Manifest.create(root, config, val_fraction=0.5)
    rng = np.random.default_rng(seed)
    names = [f"shard-{i:03d}" for i in range(64)]
    chosen = [n for n in names if shard_split(n, 0.5) == "train"][:train_shards]
    chosen += [n for n in names if shard_split(n, 0.5) == "val"][:1]
    for name in chosen:
        writer = ShardWriter(root, name, formats=("zarr",),
                             attrs={"tokenizer_version": 1, "config_hash": manifest.config_hash})
        written = 0
        while written < samples_per_shard:
            agents, steps = int(rng.integers(2, 7)), min(4, samples_per_shard - written)
            trajectory = [labelled_sample(rng, agents) for _ in range(steps)]
            obs, adj, action = (np.stack(parts) for parts in zip(*trajectory))
            writer.add_trajectory(obs, action, adj, {
                "map_type": "random", "map_hash": f"{name}-{written}", "seed": written, "agents": agents,
                "cost": steps * agents, "lower_bound": steps * agents, "makespan": steps, "solve_ms": 1.0,
                "optimal": True})
            written += steps
        manifest.add_shard(writer.close())
    return config
