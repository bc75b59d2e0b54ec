"""Pure-Python reference tokenizer, written from docs/design.md 5 alone (slow, obviously right).

It shares no code or constants with the `tokenizer` package on purpose: the tests compare the
two token for token, so each must be derived from the contract independently.
"""

from __future__ import annotations

import numpy as np

# The vocabulary table of docs/design.md 5.
OBSTACLE = 41  # -80: obstacle, off-grid or unreachable
BELOW = 42  # -40: difference below -20
ABOVE = 43  # +40: difference above +20
HISTORY = {-1: 44, 0: 45, 1: 46, 2: 47, 3: 48, 4: 49}  # n, w, u, d, l, r
GREEDY_BASE = 50
PAD = 66

RADIUS = 5
SLOTS = 13
MOVES = {0: (0, 0), 1: (-1, 0), 2: (1, 0), 3: (0, -1), 4: (0, 1)}
GREEDY_BITS = ((8, -1, 0), (4, 1, 0), (2, 0, -1), (1, 0, 1))  # up, down, left, right


def clamp(value: int) -> int:
    """A relative coordinate's id: the integer id (value + 20) of the value clamped to [-20, 20]."""
    return max(-20, min(20, value)) + 20


def bfs(obstacles: np.ndarray, source: tuple[int, int]) -> np.ndarray:
    """Shortest-path length from `source` to every cell [H, W]; -1 where unreachable or blocked."""
    height, width = obstacles.shape
    free = (~obstacles).tolist()
    dist = [[-1] * width for _ in range(height)]
    dist[source[0]][source[1]] = 0
    queue = [source]
    for r, c in queue:  # the queue grows while it is read: breadth-first order
        for nr, nc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if 0 <= nr < height and 0 <= nc < width and free[nr][nc] and dist[nr][nc] < 0:
                dist[nr][nc] = dist[r][c] + 1
                queue.append((nr, nc))
    return np.array(dist)


class Distances:
    """BFS tables of one map, by source cell, kept across the states drawn on that map."""

    def __init__(self, obstacles: np.ndarray):
        self.obstacles = obstacles
        self.tables: dict[tuple[int, int], np.ndarray] = {}
        self.padded_tables: dict[tuple[int, int], np.ndarray] = {}

    def __call__(self, source) -> np.ndarray:
        key = (int(source[0]), int(source[1]))
        if key not in self.tables:
            self.tables[key] = bfs(self.obstacles, key)
        return self.tables[key]

    def padded(self, source) -> np.ndarray:
        """The table with a border of RADIUS unreachable (-1) cells: off-grid is blocked."""
        key = (int(source[0]), int(source[1]))
        if key not in self.padded_tables:
            self.padded_tables[key] = np.pad(self(key), RADIUS, constant_values=-1)
        return self.padded_tables[key]


def greedy_bits(obstacles, position, to_goal: np.ndarray) -> int:
    """Which of up/down/left/right lead to a free cell strictly closer to the goal."""
    height, width = obstacles.shape
    r, c = (int(x) for x in position)
    bits = 0
    for bit, dr, dc in GREEDY_BITS:
        nr, nc = r + dr, c + dc
        free = 0 <= nr < height and 0 <= nc < width and not obstacles[nr, nc]
        if free and 0 <= to_goal[nr, nc] < to_goal[r, c]:
            bits |= bit
    return bits


RULES = ("path", "manhattan")


def slot_agents(positions, u, rule: str, distances: Distances) -> list[int]:
    """The agents in u's 13 slots, by docs/design.md 5's rule of that name: every agent in u's
    11x11 window (u itself included), sorted by (distance, index), the first 13; "path": the
    shortest-path distance from u, agents u cannot reach left out; "manhattan": |drow| + |dcol|,
    reachable or not."""
    offsets = positions - positions[u]
    inside = (np.abs(offsets) <= RADIUS).all(axis=1)
    if rule == "path":
        distance = distances(positions[u])[positions[:, 0], positions[:, 1]]
        inside &= distance >= 0
    elif rule == "manhattan":
        distance = np.abs(offsets).sum(axis=1)
    else:
        raise ValueError(f"unknown neighbour rule {rule!r}")
    return sorted(np.nonzero(inside)[0].tolist(), key=lambda v: (distance[v], v))[:SLOTS]


def observe(positions, goals, own_tokens, u, distances: Distances, rule: str = "path"):
    """Agent u's 256 tokens and 13 slot agents (-1 padded); `own_tokens[v]`: v's history and
    greedy tokens, the part of a slot that does not depend on the observer."""
    ur, uc = (int(x) for x in positions[u])
    centre = distances(goals[u])[ur, uc]
    assert centre >= 0, "the goal must be reachable from the position"

    # The 11x11 window centred on u (cell (ur, uc) is at (ur + RADIUS, uc + RADIUS) when padded).
    around = distances.padded(goals[u])[ur : ur + 2 * RADIUS + 1, uc : uc + 2 * RADIUS + 1]
    diff = around - centre
    window = np.where(around < 0, OBSTACLE, np.where(diff > 20, ABOVE, np.where(diff < -20, BELOW, diff + 20)))

    neighbours = slot_agents(positions, u, rule, distances)

    slots = []
    for v in neighbours:
        vr, vc = (int(x) for x in positions[v])
        gr, gc = (int(x) for x in goals[v])
        slots += [clamp(vr - ur), clamp(vc - uc), clamp(gr - ur), clamp(gc - uc)] + own_tokens[v]
    tokens = window.reshape(-1).tolist() + slots
    tokens += [PAD] * (256 - len(tokens))
    return tokens, neighbours + [-1] * (SLOTS - len(neighbours))


def reference_tokenize(obstacles, positions, goals, history, distances: Distances | None = None,
                       rule: str = "path"):
    """Tokens [N, 256] and adjacency [N, 13] of every agent, as docs/design.md 5 states them,
    with the neighbour rule `rule` (RULES)."""
    distances = distances or Distances(obstacles)
    own_tokens = [
        [HISTORY[int(h)] for h in history[v]]
        + [GREEDY_BASE + greedy_bits(obstacles, positions[v], distances(goals[v]))]
        for v in range(len(positions))
    ]
    rows = [observe(positions, goals, own_tokens, u, distances, rule) for u in range(len(positions))]
    tokens = np.array([t for t, _ in rows], dtype=np.int64).reshape(len(rows), 256)
    adjacency = np.array([a for _, a in rows], dtype=np.int64).reshape(len(rows), SLOTS)
    return tokens, adjacency


def reference_history(paths: np.ndarray, t: int) -> np.ndarray:
    """Every agent's last five moves before step t, oldest first, -1 before the first move."""
    action_of = {move: action for action, move in MOVES.items()}
    history = []
    for agent in range(paths.shape[1]):
        moves = [
            action_of[tuple(int(x) for x in paths[s + 1, agent] - paths[s, agent])] for s in range(t)
        ]
        last = moves[-5:]
        history.append([-1] * (5 - len(last)) + last)
    return np.array(history, dtype=np.int8).reshape(paths.shape[1], 5)


def reference_actions(paths: np.ndarray) -> np.ndarray:
    """Action id of every agent's move from step t to t + 1, [T, N]."""
    action_of = {move: action for action, move in MOVES.items()}
    steps, agents = paths.shape[0] - 1, paths.shape[1]
    return np.array(
        [[action_of[tuple(int(x) for x in paths[t + 1, a] - paths[t, a])] for a in range(agents)]
         for t in range(steps)],
        dtype=np.int64,
    ).reshape(steps, agents)
