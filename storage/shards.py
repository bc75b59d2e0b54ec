"""Reading one finished shard, in either format, as blocks of whole samples.

Opening a shard checks what is cheap to check (it exists, its size is the manifest's, its
schema version is known, its counts are the manifest's); decoding errors surface when a
block is read. Every error is a ShardError naming the shard and its file. A schema v2 zarr
shard regenerates its tokens on read (storage.plans) and is refused when the installed
tokenizer is not the version it was written with.
"""

from __future__ import annotations

import asyncio
import io
import json
import tarfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Awaitable, Iterable

import numpy as np
import zarr
from zarr.core.sync import sync as zarr_sync  # runs a coroutine on zarr's own event loop
from zarr.storage import LocalStore

from storage import schema
from storage.schema import StorageError
from storage.writer import path_bytes

if TYPE_CHECKING:
    from storage.plans import PlanTable

RECORD_MEMBERS = ("obs.npy", "action.npy", "adj.npy", "meta.json")


class ShardError(StorageError):
    """A shard that is missing, truncated, corrupt, or disagrees with the manifest."""


@dataclass
class Block:
    """Samples s0..s1 of a shard: their rows back to back and local sample pointers."""
    obs: np.ndarray  # uint8 [R, 256]
    action: np.ndarray  # uint8 [R]
    adj: np.ndarray  # int16 [R, 13]
    sample_ptr: np.ndarray  # int64 [S+1], from 0
    future: np.ndarray | None = None  # int8 [R, K]: a_{t+1..t+K} (-1 unknown), when asked for

    @property
    def num_samples(self) -> int:
        return len(self.sample_ptr) - 1


def present_file(dataset_dir: Path, entry: dict, fmt: str) -> Path:
    """The file (or zarr folder) of a shard in `fmt`, after the cheap checks: the shard was
    written in that format, and its file is there with the size the manifest records."""
    if fmt not in entry.get("formats", ()):
        raise ShardError(f"shard {entry.get('name')!r}: not written in format {fmt!r} (has {entry.get('formats')})")
    info = entry["files"][fmt]
    path = Path(dataset_dir) / info["path"]
    if not path.exists():
        raise ShardError(f"shard {entry['name']!r} ({path}): missing")
    size = path_bytes(path)
    if size != info["bytes"]:
        raise ShardError(f"shard {entry['name']!r} ({path}): {size} bytes, the manifest says {info['bytes']} "
                         "(truncated or replaced)")
    return path


def check_readable(dataset_dir: Path, entry: dict, fmt: str) -> None:
    """What can be known of a shard without opening it: `present_file`, and for v2 the
    tokenizer version its manifest entry records (tokens are rebuilt on read: another
    version's cannot be)."""
    path = present_file(dataset_dir, entry, fmt)
    if entry.get("schema_version") == schema.PLANS_VERSION:
        from storage import plans  # imports the tokenizer: only for v2 shards

        try:
            plans.check_tokenizer_version(entry.get("attrs", {}).get("tokenizer_version"),
                                          f"shard {entry['name']!r} ({path})")
        except StorageError as error:
            raise ShardError(str(error)) from None


def check_present(manifests: list, fmt: str) -> None:
    """`present_file` for every shard of these datasets (`storage.Manifest`s): a long read, such
    as a training run, fails at its start rather than hours in (contents are `verify`'s job)."""
    if fmt not in SHARD_READERS:
        raise StorageError(f"format must be one of {list(SHARD_READERS)}, got {fmt!r}")
    for manifest in manifests:
        for entry in manifest.shards:
            present_file(manifest.dir, entry, fmt)


class ZarrShard:
    """A zarr shard opened read-only; sample arrays, the instance table and (v2) the plans
    are in memory."""

    def __init__(self, dataset_dir: Path, entry: dict):
        self.name = entry["name"]
        self.path = present_file(dataset_dir, entry, "zarr")
        self.where = f"shard {self.name!r} ({self.path})"
        try:
            group = zarr_sync(zarr.AsyncGroup.open(LocalStore(self.path, read_only=True), zarr_format=3))
            self.attrs = dict(group.attrs)
        except Exception as error:  # zarr raises many types for a damaged group
            raise ShardError(f"{self.where}: unreadable zarr group ({error})") from None
        schema.check_schema_version(self.attrs.get("schema_version"), self.where)
        self.schema_version = self.attrs["schema_version"]
        if entry.get("schema_version") != self.schema_version:
            raise ShardError(f"{self.where}: schema version {self.schema_version}, the manifest "
                             f"says {entry.get('schema_version')}")
        specs = schema.STORED_ARRAYS[self.schema_version]
        # Every zarr call costs ~1 ms of Python, far more than a small shard's bytes: the
        # arrays are opened, and read whole, in one gathered call each (3x less CPU a shard).
        opened = zarr_sync(_gathered(group.getitem(name) for name in specs))
        for name, array in zip(specs, opened):
            if isinstance(array, KeyError):
                raise ShardError(f"{self.where}: array {name!r} missing") from None
            if isinstance(array, Exception):
                raise ShardError(f"{self.where}: cannot open {name} ({array})") from None
        self._async_arrays = dict(zip(specs, opened))
        self.arrays = {name: zarr.Array(array) for name, array in self._async_arrays.items()}
        for name, array in self.arrays.items():
            spec = specs[name]
            if array.dtype != spec.dtype or array.shape[1:] != spec.row_shape:
                raise ShardError(f"{self.where}: {name} is {array.dtype}{list(array.shape)}, "
                                 f"schema says {spec.dtype}[n{''.join(f', {d}' for d in spec.row_shape)}]")
        self.sample_ptr, self.sample_instance, self.sample_t = self._read_whole(
            "sample_ptr", "sample_instance", "sample_t")
        self.num_samples = len(self.sample_t)
        self.num_agent_rows = int(self.arrays["action"].shape[0])
        counts = self.attrs.get("counts", {})
        expected = {"samples": entry["samples"], "agent_rows": entry["agent_rows"]}
        actual = {"samples": self.num_samples, "agent_rows": self.num_agent_rows}
        if actual != expected or counts.get("samples") != self.num_samples:
            raise ShardError(f"{self.where}: holds {actual}, the manifest says {expected}")
        if len(self.sample_ptr) != self.num_samples + 1 or self.sample_ptr[-1] != self.num_agent_rows:
            raise ShardError(f"{self.where}: sample_ptr does not cover the {self.num_agent_rows} rows")
        self.instances = schema.instance_rows(self.attrs.get(schema.INSTANCES_KEY), self.where)
        self._sha256 = entry.get("sha256", {})  # of every stored array: checked as v2's are read whole
        self._plans = None
        self.action: np.ndarray | None = None  # v2: every label, loaded with the plans
        if self.schema_version == schema.PLANS_VERSION:
            from storage import plans  # imports the tokenizer: only for v2 shards

            try:
                plans.check_tokenizer_version(self.attrs.get("tokenizer_version"), self.where)
            except StorageError as error:
                raise ShardError(str(error)) from None

    @property
    def plans(self) -> PlanTable | None:
        """v2: the shard's storage.plans.PlanTable, decoded on first use (opening a shard
        to check or count it needs none of it); None for v1."""
        if self._plans is None and self.schema_version == schema.PLANS_VERSION:
            from storage import plans

            # every label (1 byte a row) with the plans: a block read decodes nothing
            self.action, *plan_arrays = self._read_whole("action", *schema.PLAN_ARRAYS)
            self._check_sha256({"action": self.action, **dict(zip(schema.PLAN_ARRAYS, plan_arrays)),
                                "sample_ptr": self.sample_ptr, "sample_instance": self.sample_instance,
                                "sample_t": self.sample_t})
            if schema.instances_sha256(self.instances) != self._sha256.get(schema.INSTANCES_KEY):
                raise ShardError(f"{self.where}: instance table: SHA-256 differs from the manifest's")
            try:
                self._plans = plans.PlanTable(dict(zip(schema.PLAN_ARRAYS, plan_arrays)), self.instances, self.where,
                                              plans.neighbour_rule(self.attrs, self.where))
            except StorageError as error:  # ShardErrors too: re-raised alike
                raise ShardError(str(error)) from None
        return self._plans

    def _check_sha256(self, arrays: dict[str, np.ndarray]) -> None:
        """ShardError naming the first array whose bytes are not those the manifest recorded: a
        v2 shard is read whole, so its checksums cost one hash of ~3 bytes a row (a shard damaged
        after `pipeline verify` passed stops training instead of feeding it)."""
        for name, array in arrays.items():
            if schema.array_sha256(array) != self._sha256.get(name):
                raise ShardError(f"{self.where}: {name}: SHA-256 differs from the manifest's: the shard is damaged")

    def _read_whole(self, *names: str) -> list[np.ndarray]:
        """These arrays, whole, read in one gathered zarr call."""
        read = zarr_sync(_gathered(self._async_arrays[name].getitem(slice(None)) for name in names))
        for name, array in zip(names, read):
            if isinstance(array, Exception):
                raise ShardError(f"{self.where}: cannot decode {name} ({array})") from None
        return read

    def read(self, s0: int, s1: int, future_steps: int = 0) -> Block:
        """Samples s0..s1. future_steps K (v2 only): also the moves a_{t+1..t+K} of every row
        (-1 past the plan's end); -K: the same shape, every label unknown (-1)."""
        r0, r1 = int(self.sample_ptr[s0]), int(self.sample_ptr[s1])
        ptr = self.sample_ptr[s0:s1 + 1] - r0
        if self.plans is not None:
            instances, steps = self.sample_instance[s0:s1], self.sample_t[s0:s1]
            try:
                obs, adj = self._plans.tokens(instances, steps)
            except StorageError as error:
                raise ShardError(str(error)) from None
            future = None
            if future_steps > 0:
                future = self._plans.future_moves(instances, steps, future_steps)
            elif future_steps < 0:
                future = np.full((r1 - r0, -future_steps), -1, dtype=np.int8)
            return Block(obs, self.action[r0:r1], adj, ptr, future)
        if future_steps:
            raise ShardError(f"{self.where}: future action labels need a schema-v2 shard")
        try:
            obs, action, adj = (self.arrays[name][r0:r1] for name in schema.ROW_ARRAYS)
        except Exception as error:
            raise ShardError(f"{self.where}: cannot decode rows {r0}:{r1} ({error})") from None
        return Block(obs, action, adj, ptr)


async def _gathered(calls: Iterable[Awaitable[Any]]) -> list[Any]:
    """Every call's result, or the exception it raised, in order."""
    return await asyncio.gather(*calls, return_exceptions=True)


def _load_npy(data: bytes, where: str) -> np.ndarray:
    try:
        return np.lib.format.read_array(io.BytesIO(data), allow_pickle=False)
    except Exception as error:
        raise ShardError(f"{where}: bad .npy member ({error})") from None


class TarShard:
    """A webdataset shard: an index of its members' offsets, read sample by sample."""

    def __init__(self, dataset_dir: Path, entry: dict):
        self.name = entry["name"]
        self.path = present_file(dataset_dir, entry, "webdataset")
        self.where = f"shard {self.name!r} ({self.path})"
        self.num_samples = entry["samples"]
        self._members: list[dict[str, tuple[int, int]]] | None = None

    def _index(self) -> list[dict[str, tuple[int, int]]]:
        """Per sample: member suffix -> (offset, size) in the tar; built on first use."""
        if self._members is None:
            records: dict[str, dict[str, tuple[int, int]]] = {}
            try:
                with tarfile.open(self.path, "r:") as tar:
                    for member in tar:
                        key, _, suffix = member.name.partition(".")
                        records.setdefault(key, {})[suffix] = (member.offset_data, member.size)
            except (tarfile.TarError, OSError) as error:
                raise ShardError(f"{self.where}: unreadable tar ({error})") from None
            keys = [f"{s:09d}" for s in range(self.num_samples)]
            if sorted(records) != keys:
                raise ShardError(f"{self.where}: records {len(records)}, expected samples "
                                 f"000000000..{self.num_samples - 1:09d}")
            for key in keys:
                if sorted(records[key]) != sorted(RECORD_MEMBERS):
                    raise ShardError(f"{self.where}: record {key} has members "
                                     f"{sorted(records[key])}, expected {list(RECORD_MEMBERS)}")
            self._members = [records[key] for key in keys]
        return self._members

    def read_record(self, f, sample: int, suffix: str) -> bytes:
        offset, size = self._index()[sample][suffix]
        f.seek(offset)
        data = f.read(size)
        if len(data) != size:
            raise ShardError(f"{self.where}: record {sample:09d} is cut short")
        return data

    def read_samples(self, s0: int, s1: int, with_meta: bool = False):
        """Yields (obs, action, adj, meta or None) for samples s0..s1."""
        with open(self.path, "rb") as f:
            for sample in range(s0, s1):
                where = f"{self.where} record {sample:09d}"
                arrays = [_load_npy(self.read_record(f, sample, suffix), where)
                          for suffix in RECORD_MEMBERS[:3]]
                meta = None
                if with_meta:
                    try:
                        meta = json.loads(self.read_record(f, sample, "meta.json"))
                    except json.JSONDecodeError as error:
                        raise ShardError(f"{where}: bad meta.json ({error})") from None
                yield (*arrays, meta)

    def read(self, s0: int, s1: int) -> Block:
        samples = list(self.read_samples(s0, s1))
        for obs, action, adj, _ in samples:
            for name, array in (("obs", obs), ("action", action), ("adj", adj)):
                spec = schema.ARRAYS[name]
                if array.dtype != spec.dtype or array.shape[1:] != spec.row_shape \
                        or len(array) != len(action):
                    raise ShardError(f"{self.where}: a {name}.npy member is "
                                     f"{array.dtype}{list(array.shape)}")
        counts = [len(action) for _, action, _, _ in samples]
        ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        if not samples:
            return Block(np.zeros((0, schema.NUM_TOKENS), np.uint8), np.zeros(0, np.uint8),
                         np.zeros((0, schema.NUM_SLOTS), np.int16), ptr)
        return Block(*(np.concatenate([s[i] for s in samples]) for i in range(3)), ptr)


SHARD_READERS = {"zarr": ZarrShard, "webdataset": TarShard}


def open_shard(dataset_dir: Path, entry: dict, fmt: str):
    if fmt not in SHARD_READERS:
        raise StorageError(f"format must be one of {list(SHARD_READERS)}, got {fmt!r}")
    return SHARD_READERS[fmt](dataset_dir, entry)

