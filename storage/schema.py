"""Shard schemas v1 and v2: the arrays of a shard, the instance table, and their invariants.

One sample = one timestep of one instance with all its agents; an agent row is one agent of
one sample. A shard stores its agent rows back to back, sample after sample:

    obs             uint8 [A, 256]   tokens of every agent row
    action          uint8 [A]        expert action 0..4
    adj             int16 [A, 13]    neighbour rows LOCAL to the sample (0..n-1), -1 pad
    sample_ptr      int64 [S+1]      rows of sample s are sample_ptr[s]:sample_ptr[s+1]
    sample_instance int32 [S]        which row of the instance table
    sample_t        int16 [S]        which step of that instance

plus an instance table (one row per solved instance, see INSTANCE_FIELDS).

Schema v2 ("plans") stores what the tokens are made from instead of obs and adj, ~3 bytes
per agent row instead of ~76 (docs/storage.md); readers regenerate the tokens exactly with the
installed tokenizer, which must be the version in the shard's attributes (storage.plans). Besides v1's `action`
(the label, which may differ from the executed move in relabelled data) and sample arrays:

    map_shape       int16 [I, 2]     height, width of instance i's map
    map_bits        uint8 [sum_i ceil(H_i W_i / 8)]  np.packbits of the row-major obstacle mask
    map_ptr         int64 [I+1]      bytes of map i are map_bits[map_ptr[i]:map_ptr[i+1]]
    starts, goals   int16 [sum_i N_i, 2]  (row, col) of every agent
    agent_ptr       int64 [I+1]      agents of instance i are rows agent_ptr[i]:agent_ptr[i+1]
    moves           uint8 [sum_i T_i N_i] executed moves 0..4, t-major: [T_i, N_i] per instance
    moves_ptr       int64 [I+1]      moves of instance i are moves[moves_ptr[i]:moves_ptr[i+1]]

A sample (i, t) needs 0 <= t < T_i; its positions are starts + the moves before t, its
history the last five moves before t (-1 before the first). SCHEMA_VERSION is what writers
produce by default; changing any of this means a new version and new tests.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from mapf.grid import NUM_ACTIONS
from tokenizer import vocab

SCHEMA_VERSION = 1  # the writers' default
PLANS_VERSION = 2
KNOWN_SCHEMA_VERSIONS = (1, PLANS_VERSION)

FORMATS = ("zarr", "webdataset")  # the shard formats a dataset may hold
# The token format's sizes are the tokenizer's: tokens and adjacency slots (itself first) per
# agent row, and the bound of every token id; actions are mapf's (0 wait, 1 up, 2 down, 3 left,
# 4 right: NUM_ACTIONS of them).
NUM_TOKENS, NUM_SLOTS, TOKEN_LIMIT = vocab.NUM_TOKENS, vocab.NUM_SLOTS, vocab.VOCAB_SIZE
# The tokenizer's neighbour rule of a dataset or shard that records none (made before the option
# existed): tokenizer.DEFAULT_NEIGHBOURS, written here so v1 reads need no tokenizer (tested equal).
DEFAULT_NEIGHBOURS = "path"
NEIGHBOURS_KEY = "neighbours"  # where the rule is recorded: the generation config and the shard attrs


@dataclass(frozen=True)
class ArraySpec:
    dtype: np.dtype
    row_shape: tuple[int, ...]  # shape after the first (row or sample) axis


ROW_ARRAYS = {
    "obs": ArraySpec(np.dtype(np.uint8), (NUM_TOKENS,)),
    "action": ArraySpec(np.dtype(np.uint8), ()),
    "adj": ArraySpec(np.dtype(np.int16), (NUM_SLOTS,)),
}
SAMPLE_ARRAYS = {
    "sample_ptr": ArraySpec(np.dtype(np.int64), ()),  # S + 1 entries
    "sample_instance": ArraySpec(np.dtype(np.int32), ()),
    "sample_t": ArraySpec(np.dtype(np.int16), ()),
}
ARRAYS = {**ROW_ARRAYS, **SAMPLE_ARRAYS}
PLAN_ARRAYS = {
    "map_shape": ArraySpec(np.dtype(np.int16), (2,)),
    "map_bits": ArraySpec(np.dtype(np.uint8), ()),
    "map_ptr": ArraySpec(np.dtype(np.int64), ()),
    "starts": ArraySpec(np.dtype(np.int16), (2,)),
    "goals": ArraySpec(np.dtype(np.int16), (2,)),
    "agent_ptr": ArraySpec(np.dtype(np.int64), ()),
    "moves": ArraySpec(np.dtype(np.uint8), ()),
    "moves_ptr": ArraySpec(np.dtype(np.int64), ()),
}
# The arrays each schema version stores, and of those the ones with one entry per agent row.
STORED_ARRAYS = {1: ARRAYS, PLANS_VERSION: {"action": ROW_ARRAYS["action"], **SAMPLE_ARRAYS,
                                            **PLAN_ARRAYS}}
STORED_ROW_ARRAYS = {1: tuple(ROW_ARRAYS), PLANS_VERSION: ("action",)}
INSTANCES_KEY = "instances"  # the instance table's name in checksums and zarr attributes

# Instance table columns and the Python type each value is stored as.
INSTANCE_FIELDS: dict[str, type] = {
    "map_type": str,
    "map_hash": str,
    "seed": int,
    "agents": int,
    "cost": int,
    "lower_bound": int,
    "makespan": int,
    "solve_ms": float,
    "optimal": bool,
}


class StorageError(ValueError):
    """Bad shard, manifest or input data; the message names the file (and shard)."""


class SchemaVersionError(StorageError):
    """A shard or manifest written with a schema version this code does not know."""


def check_schema_version(version: Any, where: str) -> None:
    if version not in KNOWN_SCHEMA_VERSIONS:
        raise SchemaVersionError(
            f"{where}: schema version {version!r} is not known to this code "
            f"(it reads {', '.join(map(str, KNOWN_SCHEMA_VERSIONS))})")


def normalize_instance(instance: dict, where: str) -> dict:
    """The instance row with exactly INSTANCE_FIELDS, each converted to its stored type."""
    if not isinstance(instance, dict):
        raise StorageError(f"{where}: instance must be a dict, got {type(instance).__name__}")
    missing = sorted(set(INSTANCE_FIELDS) - set(instance))
    unknown = sorted(set(instance) - set(INSTANCE_FIELDS))
    if missing or unknown:
        raise StorageError(f"{where}: instance fields missing {missing}, unknown {unknown} "
                           f"(expected {list(INSTANCE_FIELDS)})")
    row = {}
    for name, kind in INSTANCE_FIELDS.items():
        value = instance[name]
        try:
            row[name] = value if kind is str and isinstance(value, str) else kind(value)
        except (TypeError, ValueError):
            raise StorageError(f"{where}: instance field {name}={value!r} is not {kind.__name__}")
        if kind is str and not isinstance(value, str):
            raise StorageError(f"{where}: instance field {name}={value!r} is not a string")
    if row["agents"] < 1:
        raise StorageError(f"{where}: instance has agents={row['agents']}, needs at least 1")
    return row


def instance_columns(rows: list[dict]) -> dict[str, list]:
    """The instance table stored column by column (compact JSON)."""
    return {name: [row[name] for row in rows] for name in INSTANCE_FIELDS}


def instance_rows(columns: dict[str, list], where: str) -> list[dict]:
    """Inverse of instance_columns, checking the table's shape and types."""
    if not isinstance(columns, dict) or set(columns) != set(INSTANCE_FIELDS):
        raise StorageError(f"{where}: instance table must have columns {list(INSTANCE_FIELDS)}")
    lengths = {len(column) for column in columns.values()}
    if len(lengths) != 1:
        raise StorageError(f"{where}: instance table columns have different lengths {lengths}")
    count = lengths.pop()
    return [normalize_instance({name: columns[name][i] for name in INSTANCE_FIELDS},
                               f"{where} instance {i}") for i in range(count)]


def canonical_json(value: Any) -> bytes:
    """The one byte string a JSON value hashes as (sorted keys, no spaces)."""
    return json.dumps(value, sort_keys=True, separators=(",", ":")).encode()


def instances_sha256(rows: list[dict]) -> str:
    return hashlib.sha256(canonical_json(instance_columns(rows))).hexdigest()


def array_sha256(array: np.ndarray) -> str:
    """SHA-256 of the array's C-order bytes (its dtype and shape are checked separately)."""
    return hashlib.sha256(np.ascontiguousarray(array).data).hexdigest()


def as_rows(name: str, values: Any, rows: int | None, where: str) -> np.ndarray:
    """`values` as array `name` of the schema, with `rows` rows if given; exact dtype needed
    for integers that would not fit, so a bad value is never silently wrapped."""
    spec = ARRAYS.get(name) or PLAN_ARRAYS[name]
    array = np.asarray(values)
    expected = (rows,) + spec.row_shape if rows is not None else None
    if array.ndim != 1 + len(spec.row_shape) or array.shape[1:] != spec.row_shape or (
            expected is not None and array.shape != expected):
        want = expected if expected is not None else ("n",) + spec.row_shape
        raise StorageError(f"{where}: {name} has shape {array.shape}, expected {want}")
    if array.dtype != spec.dtype:
        if array.dtype.kind not in "iub":
            raise StorageError(f"{where}: {name} has dtype {array.dtype}, expected {spec.dtype}")
        info = np.iinfo(spec.dtype)
        if array.size and (array.min() < info.min or array.max() > info.max):
            raise StorageError(f"{where}: {name} values outside {spec.dtype} range")
        array = array.astype(spec.dtype)
    return np.ascontiguousarray(array)


def check_actions(action: np.ndarray, what: str) -> list[str]:
    """Every action id (a label or a move) in 0..NUM_ACTIONS-1."""
    if len(action) and int(action.max()) >= NUM_ACTIONS:
        bad = int(np.flatnonzero(action >= NUM_ACTIONS)[0])
        return [f"{what} {bad}: action {int(action[bad])} not in 0..{NUM_ACTIONS - 1}"]
    return []


def check_pointer(ptr: np.ndarray, total: int, name: str, item: str, strict: bool) -> list[str]:
    """`ptr` runs from 0 to `total`, rising (strictly: every `item` non-empty)."""
    if len(ptr) < 1 or ptr[0] != 0 or ptr[-1] != total:
        return [f"{name} must run from 0 to {total}, "
                f"got {ptr[:1].tolist()}..{ptr[-1:].tolist()}"]
    counts = np.diff(ptr)
    falling = counts <= 0 if strict else counts < 0
    if falling.any():
        bad = int(np.flatnonzero(falling)[0])
        return [f"{item} {bad}: {name} not {'strictly ' if strict else ''}rising "
                f"({counts[bad]} entries)"]
    return []


def check_arrays(obs: np.ndarray, action: np.ndarray, adj: np.ndarray,
                 sample_ptr: np.ndarray) -> list[str]:
    """Every row-level invariant of schema v1, vectorised; returns a list of problems.

    tokens < TOKEN_LIMIT; actions 0..NUM_ACTIONS-1; sample_ptr starts at 0, rises strictly
    and ends at the row count; in each row adj[0] is the row itself (local index), every other
    entry is -1 or a row of the same sample, -1 only as a tail, no index twice.
    """
    problems = []
    rows = len(obs)
    if len(action) != rows or len(adj) != rows:
        return [f"row counts differ: obs {rows}, action {len(action)}, adj {len(adj)}"]
    if rows and int(obs.max()) >= TOKEN_LIMIT:
        bad = int(np.flatnonzero((obs >= TOKEN_LIMIT).any(axis=1))[0])
        problems.append(f"row {bad}: token id {int(obs[bad].max())} >= {TOKEN_LIMIT}")
    problems += check_actions(action, "row")
    problems += check_pointer(sample_ptr, rows, "sample_ptr", "sample", strict=True)
    if problems:
        return problems
    counts = np.diff(sample_ptr)
    sample_of_row = np.repeat(np.arange(len(counts)), counts)
    local = np.arange(rows) - sample_ptr[sample_of_row]
    size = counts[sample_of_row][:, None]
    adj = adj.astype(np.int64)

    def report(mask: np.ndarray, what: str) -> None:
        if mask.any():
            row = int(np.flatnonzero(mask)[0])
            problems.append(f"row {row} (sample {int(sample_of_row[row])}): {what}: "
                            f"adj {adj[row].tolist()}")

    report(adj[:, 0] != local, "first adjacency slot is not the row itself")
    report(((adj < -1) | (adj >= size)).any(axis=1), "neighbour outside its sample")
    report(((adj[:, :-1] == -1) & (adj[:, 1:] != -1)).any(axis=1), "-1 before a neighbour")
    ordered = np.sort(adj, axis=1)
    report(((ordered[:, 1:] == ordered[:, :-1]) & (ordered[:, 1:] >= 0)).any(axis=1),
           "neighbour listed twice")
    return problems
