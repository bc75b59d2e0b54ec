"""Real token rows for the storage benchmark, from random instances (no expert needed).

Maps come from mapf.generate_map in LC-MAPF's mix (mazes 0.6, random 0.2, house 0.2),
instances from mapf.sample_instance. Agents, in a random order each step, take a random
shortest-path step towards their goal when the cell is free (so plans have no vertex or
swap conflicts), wait 2% of the time, and step aside at random when blocked (so corridors
do not deadlock); the walk stops after 256 steps or once it stalls (more than half the
agents waiting for 8 steps in a row, which single-width maze corridors cause). tokenizer.Context tokenizes the paths
exactly as the pipeline does. Then, as LC-MAPF's data (and the pipeline's balancing) does,
the most wait-heavy timesteps are dropped until at most 20% of the actions are waits.
Each walk is given both ways: as token rows (schema v1) and as the plan they come from (v2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import mapf
import tokenizer

MAP_MIX = (("mazes", 0.6), ("random", 0.2), ("house", 0.2))
MOVES = np.array([[0, 0], [-1, 0], [1, 0], [0, -1], [0, 1]])
WAIT_PROBABILITY = 0.02
ASIDE_PROBABILITY = 0.3  # a blocked agent, or one on its goal next to a blocked one
MAX_STEPS = 256
STALL_STEPS, STALL_WAIT_SHARE = 8, 0.5
MAX_WAIT_SHARE = 0.2


def _walk_step(rng, free: np.ndarray, dist: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """One conflict-free step: agents in random order move into cells nobody holds."""
    height, width = free.shape
    held = {tuple(p) for p in positions.tolist()}
    after = positions.copy()
    for u in rng.permutation(len(positions)):
        r, c = positions[u]
        options = [(r + dr, c + dc) for dr, dc in MOVES[1:].tolist()
                   if 0 <= r + dr < height and 0 <= c + dc < width and free[r + dr, c + dc]]
        closer = [cell for cell in options if dist[u][cell] == dist[u][r, c] - 1]
        open_cells = [cell for cell in options if cell not in held]
        wanted = [cell for cell in closer if cell not in held]
        if rng.random() < WAIT_PROBABILITY:
            continue
        if wanted:
            target = wanted[rng.integers(len(wanted))]
        elif open_cells and (closer or dist[u][r, c] == 0) and rng.random() < ASIDE_PROBABILITY:
            target = open_cells[rng.integers(len(open_cells))]
        else:
            continue
        held.discard((r, c))
        held.add(target)
        after[u] = target
    return after


def _balanced_steps(action: np.ndarray) -> np.ndarray:
    """Timesteps kept when the most wait-heavy are dropped down to MAX_WAIT_SHARE waits."""
    waits = (action == 0).sum(axis=1)
    order = np.argsort(-waits, kind="stable")
    total_waits, total = int(waits.sum()), action.size
    dropped = 0
    while dropped < len(order) - 1 and total_waits > MAX_WAIT_SHARE * total:
        total_waits -= int(waits[order[dropped]])
        total -= action.shape[1]
        dropped += 1
    return np.sort(order[dropped:])


@dataclass(frozen=True)
class Walk:
    rows: tuple  # ShardWriter.add_trajectory's (obs [K,N,256], action [K,N], adj [K,N,13], instance)
    plan: tuple  # ShardWriter.add_plan's (obstacles, starts, goals, moves, action, keep, instance)


def trajectory(rng: np.random.Generator, agents: int) -> Walk:
    """One walk, wait-balanced (so its K kept steps need not be consecutive)."""
    map_type = rng.choice([name for name, _ in MAP_MIX], p=[p for _, p in MAP_MIX])
    seed = int(rng.integers(2**31))
    grid = mapf.generate_map(map_type, seed)
    starts, goals = mapf.sample_instance(grid, agents, seed)
    table = mapf.DistanceTable(grid.obstacles, goals)
    dist = np.stack([table.table(i) for i in range(agents)])
    paths, stalled = [starts], 0
    while not (paths[-1] == goals).all() and len(paths) <= MAX_STEPS and stalled < STALL_STEPS:
        paths.append(_walk_step(rng, ~grid.obstacles, dist, paths[-1]))
        waiting = (paths[-1] == paths[-2]).all(axis=1).mean()
        stalled = stalled + 1 if waiting > STALL_WAIT_SHARE else 0
    obs, adj, action = tokenizer.Context(grid, goals, distances=table).tokenize_trajectory(
        np.stack(paths))
    keep = _balanced_steps(action)
    lower_bound = int(dist[np.arange(agents), starts[:, 0], starts[:, 1]].sum())
    arrivals = (np.stack(paths) != goals).any(axis=2).sum(axis=0)  # steps off the goal
    instance = dict(map_type=str(map_type), map_hash=mapf.map_hash(grid), seed=seed,
                    agents=agents, cost=int(arrivals.sum()), lower_bound=lower_bound,
                    makespan=len(paths) - 1, solve_ms=0.0, optimal=False)
    return Walk((obs[keep], action[keep], adj[keep], instance),
                (grid.obstacles, starts, goals, action, action, keep, instance))
