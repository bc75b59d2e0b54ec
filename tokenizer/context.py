"""Python face of the C++ tokenizer: input normalisation and clear errors around `_native`."""

from __future__ import annotations

from typing import Literal

import numpy as np

import mapf
from tokenizer import _native

GoalTables = Literal["auto", "dense", "compact"]
Neighbours = Literal["path", "manhattan"]  # vocab.NEIGHBOUR_RULES


def _obstacles(grid) -> np.ndarray:
    """A `mapf.Grid` (anything with `.obstacles`) or a bool array [H, W] -> bool [H, W]."""
    obstacles = getattr(grid, "obstacles", grid)
    if not isinstance(obstacles, np.ndarray) or obstacles.dtype != np.bool_ or obstacles.ndim != 2:
        kind = getattr(obstacles, "dtype", type(obstacles).__name__)
        shape = getattr(obstacles, "shape", "?")
        raise ValueError(f"grid must be a bool array [H, W] (True = obstacle), got {kind} {shape}")
    return np.ascontiguousarray(obstacles)


def _integers(values, name: str, shape: tuple[str, ...], dtype) -> np.ndarray:
    """An integer array with as many dimensions as `shape` names, as contiguous `dtype`."""
    array = np.asarray(values)
    if array.dtype.kind not in "iu" or array.ndim != len(shape):
        raise ValueError(
            f"{name} must be an integer array [{', '.join(shape)}], got {array.dtype} {array.shape}"
        )
    if array.dtype != dtype:
        info = np.iinfo(dtype)
        if array.size and (array.min() < info.min or array.max() > info.max):
            raise ValueError(f"{name} holds values outside {dtype.__name__}")
        array = array.astype(dtype)
    return np.ascontiguousarray(array)


class Context:
    """The tokenizer of one instance (a map and the goals of its N agents).

    Keeps the per-map and per-goal distance data between calls; call `tokenize` once per step,
    or `tokenize_trajectory` for a whole plan. `distances` may be the `mapf.DistanceTable` the
    expert used for the same grid and goals, so the goal distances are computed once.
    `goal_tables`: "dense" (int32 tables, fastest), "compact" (2 bits per cell and agent, for
    large maps with many agents) or "auto" (dense when that takes at most 64 MiB, or when
    `distances` is given). Both give identical tokens. `neighbours`: who fills the 13 slots
    (and the adjacency), "path" (nearest by shortest path, reachable agents only: MAPF-GPT's
    generator) or "manhattan" (nearest by |drow| + |dcol|, reachable or not: the LC-MAPF
    authors' generator). Not safe to share between threads.
    """

    def __init__(self, grid, goals, distances=None, *, goal_tables: GoalTables = "auto",
                 neighbours: Neighbours = "path"):
        if distances is not None and not isinstance(distances, mapf.DistanceTable):
            raise TypeError(f"distances must be a mapf.DistanceTable, got {type(distances).__name__}")
        self._native = _native.Context(
            _obstacles(grid), _integers(goals, "goals", ("N", "2"), np.int64), distances, goal_tables, neighbours
        )

    @property
    def num_agents(self) -> int:
        return self._native.num_agents

    @property
    def neighbours(self) -> str:
        """'path' or 'manhattan': the neighbour rule of the slots and the adjacency."""
        return self._native.neighbours

    @property
    def goal_tables(self) -> str:
        """'dense' or 'compact': how the goal distances are stored."""
        return self._native.goal_tables

    @property
    def goal_table_bytes(self) -> int:
        """Bytes held by the goal distance tables built so far."""
        return self._native.goal_table_bytes

    @property
    def window_distance_bytes(self) -> int:
        """Bytes held by the kept neighbour distances: for every cell an agent has stood on,
        exact distances to the 121 cells of its window (484 bytes a cell)."""
        return self._native.window_distance_bytes

    def tokenize(self, positions, history) -> tuple[np.ndarray, np.ndarray]:
        """Tokens uint8 [N, 256] and adjacency int16 [N, 13] of every agent at one step.

        `positions` int [N, 2] (row, col); `history` int [N, 5]: each agent's last five action
        ids, oldest first, -1 for "no move yet".
        """
        return self._native.tokenize(
            _integers(positions, "positions", ("N", "2"), np.int64),
            _integers(history, "history", ("N", "5"), np.int8),
        )

    def tokenize_trajectory(self, paths) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Tokens [T, N, 256], adjacency [T, N, 13] and actions uint8 [T, N] of a plan.

        `paths` int [T + 1, N, 2]: every agent's position at every step. The history at step t
        comes from the moves made up to t (-1 before the first move); the action at t is the
        move from step t to t + 1.
        """
        return self._native.tokenize_trajectory(
            _integers(paths, "paths", ("T + 1", "N", "2"), np.int64)
        )

    def tokenize_steps(self, paths, steps) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`tokenize_trajectory(paths)` at `steps` only (int [S], each 0 <= t < T, any order):
        tokens [S, N, 256], adjacency [S, N, 13], actions [S, N], identical to those rows of the
        whole trajectory's, without tokenizing the steps in between."""
        return self._native.tokenize_steps(
            _integers(paths, "paths", ("T + 1", "N", "2"), np.int64),
            _integers(steps, "steps", ("S",), np.int64),
        )


def tokenize(grid, positions, goals, history, *, neighbours: Neighbours = "path") -> tuple[np.ndarray, np.ndarray]:
    """Tokens uint8 [N, 256] and adjacency int16 [N, 13] of every agent at one step.

    A one-off call; use `Context` to keep the distance tables across steps.
    """
    return Context(grid, goals, neighbours=neighbours).tokenize(positions, history)


# The arrays of a schema v2 shard's plans (storage.schema.PLAN_ARRAYS) and their dtypes.
PLAN_ARRAY_DTYPES = {"map_shape": np.int16, "map_bits": np.uint8, "map_ptr": np.int64, "starts": np.int16,
                     "goals": np.int16, "agent_ptr": np.int64, "moves": np.uint8, "moves_ptr": np.int64}


def tokenize_samples(plans: dict[str, np.ndarray], sample_instance, sample_t, *,
                     neighbours: Neighbours = "path") -> tuple[np.ndarray, np.ndarray]:
    """Tokens uint8 [R, 256] and adjacency int16 [R, 13] of the samples (instance, step) of a
    schema v2 shard from its plan arrays (`plans`: the PLAN_ARRAY_DTYPES names), the samples'
    rows back to back in sample order: one native call for the shard, a fresh context per run
    of samples of one instance, the same tokens as `Context(map, goals, neighbours=...)
    .tokenize_steps` of each instance's replayed plan. ValueError names the instance of a
    damaged plan."""
    arrays = {name: np.ascontiguousarray(plans[name], dtype=dtype) for name, dtype in PLAN_ARRAY_DTYPES.items()}
    return _native.tokenize_samples(**arrays, sample_instance=_integers(sample_instance, "sample_instance", ("S",),
                                                                         np.int64),
                                    sample_t=_integers(sample_t, "sample_t", ("S",), np.int64),
                                    neighbours=neighbours)
