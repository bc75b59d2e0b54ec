"""Which timesteps of expert trajectories become samples.

Balancing (LC-MAPF): expert plans end with most agents waiting on their goals, so waits can
dominate the labels. With a cap `f` on the share of wait actions, the timesteps with the most
waits are dropped (later ones first among equals) until at most `f` of the remaining actions
are waits. Dropping the most wait-heavy steps first removes the fewest steps for the cap. The
cap applies to one instance's steps, or to a pool of several instances' steps at once (the
authors' code balances a buffer of >= 2,000 timesteps across instances: `pooled_timesteps`).
"""

from __future__ import annotations

import hashlib

import numpy as np

WAIT = 0


def capped_steps(waits: np.ndarray, rows: np.ndarray, max_wait_fraction: float) -> np.ndarray:
    """Sorted indices of the steps to keep, from each step's wait count and agent rows."""
    steps = len(waits)
    # Most waits first; among equal counts the later step first (goal-waiting tails).
    drop_order = np.lexsort((-np.arange(steps), -waits))
    waits_left = waits.sum() - np.concatenate(([0], np.cumsum(waits[drop_order])))
    rows_left = rows.sum() - np.concatenate(([0], np.cumsum(rows[drop_order])))
    within_cap = waits_left <= max_wait_fraction * rows_left
    dropped = int(np.argmax(within_cap))  # the first count of dropped steps that meets the cap
    if not within_cap[dropped] or dropped == steps:
        return np.arange(0)
    return np.sort(drop_order[dropped:])


def balanced_timesteps(actions: np.ndarray, max_wait_fraction: float | None) -> np.ndarray:
    """Sorted indices of the timesteps to keep, from actions uint8 [T, N]."""
    steps, agents = actions.shape
    if max_wait_fraction is None or steps == 0:
        return np.arange(steps)
    return capped_steps((actions == WAIT).sum(axis=1), np.full(steps, agents), max_wait_fraction)


def pooled_timesteps(labels: list[np.ndarray], max_wait_fraction: float | None) -> list[np.ndarray]:
    """The cap over several instances' labels [T_i, N_i] at once: for each instance, the sorted
    indices (into its own rows) of the timesteps to keep."""
    if max_wait_fraction is None:
        return [np.arange(len(x)) for x in labels]
    waits = np.concatenate([(x == WAIT).sum(axis=1) for x in labels] + [np.zeros(0, np.int64)])
    rows = np.concatenate([np.full(len(x), x.shape[1]) for x in labels] + [np.zeros(0, np.int64)])
    if len(waits) == 0:
        return [np.arange(0) for _ in labels]
    keep = capped_steps(waits, rows, max_wait_fraction)
    bounds = np.cumsum([0] + [len(x) for x in labels])
    return [keep[(keep >= lo) & (keep < hi)] - lo for lo, hi in zip(bounds[:-1], bounds[1:])]


def subsample_timesteps(keep: np.ndarray, count: int, seed: int) -> np.ndarray:
    """`count` of the kept timesteps, drawn uniformly (so a shard ends exactly on its target)."""
    if count >= len(keep):
        return keep
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(keep, size=count, replace=False))


def distinct_samples(obs: np.ndarray, adj: np.ndarray) -> np.ndarray:
    """Sorted indices of the first occurrence of each distinct sample (its tokens [S, N, 256]
    and adjacency [S, N, K], hashed): DDG's de-duplication by observation hash."""
    seen: set[bytes] = set()
    first = []
    for i in range(len(obs)):
        digest = hashlib.blake2b(np.ascontiguousarray(obs[i]).tobytes(), digest_size=16)
        digest.update(np.ascontiguousarray(adj[i]).tobytes())
        key = digest.digest()
        if key not in seen:
            seen.add(key)
            first.append(i)
    return np.asarray(first, dtype=np.int64)
