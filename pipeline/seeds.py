"""Seed derivation: (dataset seed, map type, shard id, attempt) -> one instance seed -> its parts.

Every random choice of a shard task comes from numpy `SeedSequence`s keyed by where it is in
the dataset, never from the order in which tasks run, so a shard is the same whichever worker
makes it, however often it is retried, and whether the run was interrupted. The map type enters
by a stable hash of its name (not its position in --maps), so adding a map type does not change
the shards of the others.

An instance is fully described by ONE 63-bit `instance seed` (stored in the instance table):
`InstanceSeeds.from_seed(seed)` gives back the map seed, the instance-sampling seed, the expert
seed and the agent-count draw, so any stored instance can be rebuilt from its row.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np


def map_type_key(map_type: str) -> int:
    """A stable 32-bit key of a map type's name."""
    return zlib.crc32(map_type.encode())


def instance_seed(dataset_seed: int, map_type: str, shard_id: int, attempt: int) -> int:
    """The 63-bit seed of the `attempt`-th instance a shard task tries."""
    sequence = np.random.SeedSequence(entropy=dataset_seed, spawn_key=(map_type_key(map_type), shard_id, attempt))
    return int(sequence.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


@dataclass(frozen=True)
class InstanceSeeds:
    seed: int  # the instance seed all others derive from
    map_seed: int
    sample_seed: int  # starts and goals
    expert_seed: int
    agents_draw: int  # index into the agent-count list = agents_draw % len(agents)
    truncate_seed: int  # which timesteps to keep when a shard's last instance overshoots its target

    @classmethod
    def from_seed(cls, seed: int) -> InstanceSeeds:
        words = np.random.SeedSequence(seed).generate_state(5, dtype=np.uint32)
        return cls(seed, *(int(w) for w in words))

    def agents(self, counts: tuple[int, ...]) -> int:
        return counts[self.agents_draw % len(counts)]
