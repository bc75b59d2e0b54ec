"""Schema v2 plans: maps packed to bits, moves replayed into positions and history, the plan
invariants, and the tokens regenerated from a plan exactly as the pipeline made them for v1.

The one module of storage that knows MAPF: it imports `mapf` (the action deltas) and the
`tokenizer`; the rest of storage imports it only when a v2 shard or add_plan needs it, so v1
alone needs neither.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import mapf
import tokenizer
from storage import schema
from storage.schema import StorageError

MAX_SIDE = int(np.iinfo(np.int16).max)


@dataclass(frozen=True)
class Plan:
    """One instance as schema v2 stores it: its map, its agents' starts and goals, and the
    moves they executed (moves[t, a]: agent a's action id from step t to t + 1)."""

    obstacles: np.ndarray  # bool [H, W]
    starts: np.ndarray  # int [N, 2]
    goals: np.ndarray  # int [N, 2]
    moves: np.ndarray  # uint8 [T, N]

    @property
    def steps(self) -> int:
        return self.moves.shape[0]

    def positions(self) -> np.ndarray:
        """int64 [T + 1, N, 2]: the start, then after every move (moves must be 0..4)."""
        deltas = mapf.ACTION_DELTAS[self.moves]
        paths = np.empty((self.steps + 1,) + self.starts.shape, dtype=np.int64)
        paths[0] = self.starts
        np.cumsum(deltas, axis=0, out=paths[1:])
        paths[1:] += self.starts
        return paths


def checked_plan(obstacles, starts, goals, moves, where: str) -> Plan:
    """A Plan from caller input: dtypes, shapes and every plan invariant, else StorageError."""
    obstacles = np.asarray(obstacles)
    if obstacles.dtype != np.bool_ or obstacles.ndim != 2 or not 0 < min(obstacles.shape) \
            or max(obstacles.shape) > MAX_SIDE:
        raise StorageError(f"{where}: grid must be a bool array [H, W] (True = obstacle) with "
                           f"sides 1..{MAX_SIDE}, got {obstacles.dtype} {obstacles.shape}")
    moves = np.asarray(moves)
    if moves.ndim != 2 or moves.dtype.kind not in "iub":
        raise StorageError(f"{where}: moves must be an integer array [T, N], got "
                           f"{moves.dtype} {moves.shape}")
    if moves.size and (moves.min() < 0 or moves.max() >= schema.NUM_ACTIONS):
        raise StorageError(f"{where}: moves must be action ids 0..{schema.NUM_ACTIONS - 1}, "
                           f"got {int(moves.min())}..{int(moves.max())}")
    points = {}
    for name, values in (("starts", starts), ("goals", goals)):
        array = np.asarray(values)
        if array.shape != (moves.shape[1], 2) or array.dtype.kind not in "iu":
            raise StorageError(f"{where}: {name} must be integers [{moves.shape[1]}, 2] (one "
                               f"per agent of moves [T, N]), got {array.dtype} {array.shape}")
        points[name] = array.astype(np.int64)
    plan = Plan(np.ascontiguousarray(obstacles), points["starts"], points["goals"],
                np.ascontiguousarray(moves, dtype=np.uint8))
    problems = plan_problems(plan)
    if problems:
        raise StorageError(f"{where}: {problems[0]}")
    return plan


def plan_problems(plan: Plan) -> list[str]:
    """Every position (each step, start and end included) and goal on a free cell of the
    map, each goal reachable from its start (the tokenizer needs it), and no two agents on
    one cell at one step; the moves are assumed 0..4."""
    if plan.steps < 1:
        return ["a plan needs at least one move per agent (T >= 1)"]
    height, width = plan.obstacles.shape
    positions = plan.positions()
    for name, points in (("positions", positions), ("goals", plan.goals[None])):
        inside = ((points >= 0) & (points < (height, width))).all(axis=-1)
        free = np.zeros(inside.shape, dtype=bool)
        free[inside] = ~plan.obstacles[points[inside][:, 0], points[inside][:, 1]]
        if not free.all():
            t, agent = np.argwhere(~free)[0].tolist()
            where = f"at step {t} stands" if name == "positions" else "has its goal"
            return [f"agent {agent} {where} on {tuple(points[t, agent].tolist())}, an obstacle "
                    f"or off the {height}x{width} map"]
    labels = mapf.Grid(plan.obstacles).components()
    apart = labels[tuple(plan.starts.T)] != labels[tuple(plan.goals.T)]
    if apart.any():
        return [f"agent {int(np.flatnonzero(apart)[0])} cannot reach its goal from its start"]
    ordered = np.sort(positions[..., 0] * width + positions[..., 1], axis=1)
    shared = (ordered[:, 1:] == ordered[:, :-1]).any(axis=1)
    if shared.any():
        return [f"two agents share a cell at step {int(np.flatnonzero(shared)[0])}"]
    return []


# -- the stored arrays -----------------------------------------------------------------------


def plan_arrays(plans: list[Plan]) -> dict[str, np.ndarray]:
    """The PLAN_ARRAYS of a shard holding `plans` (instance order)."""
    shapes = np.array([p.obstacles.shape for p in plans], dtype=np.int16).reshape(-1, 2)
    bits = [np.packbits(p.obstacles.reshape(-1)) for p in plans]

    def pointer(sizes: list[int]) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(sizes, dtype=np.int64)]).astype(np.int64)

    def joined(parts: list[np.ndarray], dtype, row_shape: tuple[int, ...]) -> np.ndarray:
        return (np.concatenate(parts).astype(dtype) if parts
                else np.zeros((0,) + row_shape, dtype=dtype))

    return {
        "map_shape": shapes, "map_bits": joined(bits, np.uint8, ()),
        "map_ptr": pointer([len(b) for b in bits]),
        "starts": joined([p.starts for p in plans], np.int16, (2,)),
        "goals": joined([p.goals for p in plans], np.int16, (2,)),
        "agent_ptr": pointer([len(p.starts) for p in plans]),
        "moves": joined([p.moves.reshape(-1) for p in plans], np.uint8, ()),
        "moves_ptr": pointer([p.moves.size for p in plans]),
    }


def pointer_problems(arrays: dict[str, np.ndarray], instances: list[dict]) -> list[str]:
    """The PLAN_ARRAYS agree with each other and with the instance table (cheap: no replay)."""
    count = len(instances)
    if len(arrays["map_shape"]) != count:
        return [f"map_shape has {len(arrays['map_shape'])} rows for {count} instances"]
    problems = []
    for name, data in (("map_ptr", "map_bits"), ("agent_ptr", "starts"), ("moves_ptr", "moves")):
        if len(arrays[name]) != count + 1:
            problems.append(f"{name} has {len(arrays[name])} entries for {count} instances")
        else:
            problems += schema.check_pointer(arrays[name], len(arrays[data]), name, "instance",
                                             strict=False)
    if problems:
        return problems
    if len(arrays["goals"]) != len(arrays["starts"]):
        return [f"goals has {len(arrays['goals'])} rows, starts {len(arrays['starts'])}"]
    sides = arrays["map_shape"].astype(np.int64)
    if (sides < 1).any():
        return [f"instance {int(np.flatnonzero((sides < 1).any(axis=1))[0])}: empty map"]
    packed = (sides[:, 0] * sides[:, 1] + 7) // 8
    agents = np.diff(arrays["agent_ptr"])
    sizes = np.diff(arrays["moves_ptr"])
    expected = np.array([row["agents"] for row in instances], dtype=np.int64)
    for bad, what in ((np.diff(arrays["map_ptr"]) != packed, "map_ptr disagrees with map_shape"),
                      (agents != expected, "agent_ptr disagrees with the instance's agents"),
                      ((sizes == 0) | (sizes % np.maximum(agents, 1) != 0),
                       "moves_ptr does not hold T >= 1 whole steps of N moves")):
        if bad.any():
            problems.append(f"instance {int(np.flatnonzero(bad)[0])}: {what}")
    return problems


class PlanTable:
    """The plans of one v2 shard, decoded from its PLAN_ARRAYS (held whole: ~1 byte per
    agent-step), and the tokens of any of its samples."""

    def __init__(self, arrays: dict[str, np.ndarray], instances: list[dict], where: str,
                 neighbours: str = schema.DEFAULT_NEIGHBOURS):
        problems = pointer_problems(arrays, instances)
        if problems:
            raise StorageError(f"{where}: {problems[0]}")
        self.arrays = arrays
        self.where = where
        self.neighbours = neighbours  # the tokenizer's neighbour rule the shard was written with
        self.steps = np.diff(arrays["moves_ptr"]) // np.diff(arrays["agent_ptr"])

    def __len__(self) -> int:
        return len(self.steps)

    def plan(self, i: int) -> Plan:
        a = self.arrays
        height, width = a["map_shape"][i].tolist()
        bits = a["map_bits"][a["map_ptr"][i]:a["map_ptr"][i + 1]]
        obstacles = np.unpackbits(bits, count=height * width).reshape(height, width).astype(bool)
        agents = slice(a["agent_ptr"][i], a["agent_ptr"][i + 1])
        moves = a["moves"][a["moves_ptr"][i]:a["moves_ptr"][i + 1]]
        return Plan(obstacles, a["starts"][agents].astype(np.int64),
                    a["goals"][agents].astype(np.int64),
                    moves.reshape(int(self.steps[i]), -1))

    def tokens(self, sample_instance: np.ndarray, sample_t: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """obs uint8 [R, 256] and adj int16 [R, 13] of these samples, rows back to back in
        sample order: one native call for them all (a tokenizer context per run of samples of
        one instance, as `tokenize` makes them)."""
        sample_instance = np.asarray(sample_instance, dtype=np.int64)
        sample_t = np.asarray(sample_t, dtype=np.int64)
        outside = (sample_instance < 0) | (sample_instance >= len(self))
        if not outside.any():
            outside = (sample_t < 0) | (sample_t >= self.steps[sample_instance])
        if outside.any():
            s = int(np.flatnonzero(outside)[0])
            raise StorageError(f"{self.where}: sample {s} asks for instance {int(sample_instance[s])}, step "
                               f"{int(sample_t[s])}; the shard has {len(self)} instances")
        try:
            return tokenizer.tokenize_samples(self.arrays, sample_instance, sample_t, neighbours=self.neighbours)
        except ValueError as error:  # a damaged plan: moves > 4, bad positions
            raise StorageError(f"{self.where}: {error}") from None


    def future_moves(self, sample_instance: np.ndarray, sample_t: np.ndarray, steps: int) -> np.ndarray:
        """int8 [R, steps]: every row's moves at t + 1, ..., t + steps (rows back to back in sample
        order, as `tokens`), -1 past the end of its instance's plan."""
        a = self.arrays
        instances = np.asarray(sample_instance, dtype=np.int64)
        agents = np.diff(a["agent_ptr"])[instances]
        row_instance = np.repeat(instances, agents)
        row_t = np.repeat(np.asarray(sample_t, dtype=np.int64), agents)
        row_agent = np.arange(int(agents.sum())) - np.repeat(np.cumsum(agents) - agents, agents)
        t = row_t[:, None] + np.arange(1, steps + 1)
        inside = t < self.steps[row_instance][:, None]
        index = a["moves_ptr"][row_instance][:, None] + t * np.diff(a["agent_ptr"])[row_instance][:, None] \
            + row_agent[:, None]
        return np.where(inside, a["moves"][np.where(inside, index, 0)], -1).astype(np.int8)


def tokenize(plan: Plan, steps: np.ndarray, neighbours: str = schema.DEFAULT_NEIGHBOURS
             ) -> tuple[np.ndarray, np.ndarray]:
    """Tokens [S, N, 256] and adjacency [S, N, 13] at `steps` (any order), byte for byte
    what tokenizer.Context.tokenize_trajectory gives for the plan's positions under the
    neighbour rule `neighbours` (one C++ call that tokenizes those steps alone)."""
    context = tokenizer.Context(plan.obstacles, plan.goals, neighbours=neighbours)
    obs, adj, _ = context.tokenize_steps(plan.positions(), steps)
    return obs, adj


def neighbour_rule(attrs: dict, where: str) -> str:
    """The neighbour rule a shard's attributes record (none: the default, what shards made
    before the option used), checked against the tokenizer's rules."""
    rule = attrs.get(schema.NEIGHBOURS_KEY, schema.DEFAULT_NEIGHBOURS)
    if rule not in tokenizer.NEIGHBOUR_RULES:
        raise StorageError(f"{where}: attrs[{schema.NEIGHBOURS_KEY!r}] is {rule!r}, not a neighbour rule of the "
                           f"installed tokenizer ({', '.join(tokenizer.NEIGHBOUR_RULES)})")
    return rule


def check_tokenizer_version(version: object, where: str) -> None:
    """A v2 shard's tokens are only the ones it was written with under the same tokenizer."""
    if version != tokenizer.TOKENIZER_VERSION:
        raise StorageError(f"{where}: schema v2 shard written with tokenizer version "
                           f"{version!r}, the installed tokenizer is version "
                           f"{tokenizer.TOKENIZER_VERSION}: its tokens cannot be regenerated "
                           "exactly (use the matching tokenizer, or regenerate the dataset)")
