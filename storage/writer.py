"""ShardWriter: one shard of schema v1 or v2, as a zarr group and/or a webdataset tar.

A v1 shard takes token rows (add_trajectory, add_sample) or plans (add_plan, tokenized
here); a v2 shard takes plans only and stores them in zarr as they are, while its webdataset
records hold the tokens regenerated from them, so both formats read into identical batches.

Both are written under a temporary name (`.<name>.tmp-<pid>-<token>`) and renamed into
place by close() once complete and checksummed, so a crash never leaves a shard a reader
would take as whole; the manifest lists a shard only after that (Manifest.add_shard).
"""

from __future__ import annotations

import hashlib
import os
import re
import secrets
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import webdataset
import zarr
from zarr.codecs import BloscCodec

from mapf.io_util import TMP_MARK, package_version
from storage import schema
from storage.schema import StorageError

from storage.schema import FORMATS  # noqa: E402  (defined beside the schema, read by --help)
ZARR_DIR, WDS_DIR = "zarr", "wds"
REQUIRED_ATTRS = {"tokenizer_version": int, "config_hash": str}
RESERVED_ATTRS = ("schema_version", "shard", "counts", "sha256", "instances", "package_version")
SHARD_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")

# Chosen by measurement (docs/benchmarks/storage.md): Blosc with zstd level 5 is as small as
# plain zstd level 9 on token rows, encodes as fast and decodes ~1.5x faster; zstd 16+ is ~13%
# smaller but encodes 15x slower; lz4 is twice the size. 16384-row chunks (4 MiB of tokens)
# decode faster than 4096-row ones at the same ratio. Byte shuffle only acts on the int arrays.
DEFAULT_CHUNK_ROWS = 16384
DEFAULT_LEVEL = 5


def _compressor(level: int) -> BloscCodec:
    return BloscCodec(cname="zstd", clevel=level, shuffle="shuffle")


def shard_paths(dataset_dir: str | os.PathLike, name: str) -> dict[str, Path]:
    """Where each format of shard `name` lives inside a dataset folder."""
    root = Path(dataset_dir)
    return {"zarr": root / ZARR_DIR / f"{name}.zarr", "webdataset": root / WDS_DIR / f"{name}.tar"}


def path_bytes(path: Path) -> int:
    """Size on disk of a file, or of every file under a folder. Every shard read checks it: a
    scandir walk, ~8x less CPU than Path.rglob on a zarr shard's 50 files."""
    if path.is_file():
        return path.stat().st_size
    total, folders = 0, [os.fspath(path)]
    while folders:
        with os.scandir(folders.pop()) as entries:
            for entry in entries:
                if entry.is_dir(follow_symlinks=False):
                    folders.append(entry.path)
                elif entry.is_file():
                    total += entry.stat().st_size
    return total


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path, ignore_errors=True)
    elif path.exists():
        path.unlink()


def _replace(temporary: Path, final: Path) -> None:
    """Move a finished file or folder into place, replacing an older one of the same name."""
    if final.exists():
        aside = final.with_name(f".{final.name}{TMP_MARK}old-{os.getpid()}")
        os.replace(final, aside)
        os.replace(temporary, final)
        _remove(aside)
    else:
        os.replace(temporary, final)


class ShardWriter:
    """Writes one shard; add instances and samples, then close() (or abort()).

    attrs must hold `tokenizer_version` (int) and `config_hash` (str, the manifest's); any
    other JSON values in it are kept in the zarr attributes and the manifest entry. attrs'
    `neighbours` ('path' when absent) is the tokenizer's neighbour rule of the shard's tokens:
    add_plan tokenizes with it, and a v2 read regenerates them with it.
    schema_version: 1 (token rows) or 2 (plans; attrs' tokenizer_version must then be the
    installed tokenizer's, the one that will regenerate the tokens).
    """

    def __init__(self, dataset_dir: str | os.PathLike, shard_name: str,
                 formats: tuple[str, ...] | list[str] = FORMATS, attrs: dict | None = None, *,
                 chunk_rows: int = DEFAULT_CHUNK_ROWS, compression_level: int = DEFAULT_LEVEL,
                 schema_version: int = schema.SCHEMA_VERSION):
        self.name = shard_name
        self._where = f"shard {shard_name!r}"
        if schema_version not in schema.KNOWN_SCHEMA_VERSIONS:
            raise StorageError(f"{self._where}: schema_version must be one of "
                               f"{list(schema.KNOWN_SCHEMA_VERSIONS)}, got {schema_version!r}")
        self.schema_version = schema_version
        if not isinstance(shard_name, str) or not SHARD_NAME.fullmatch(shard_name) \
                or TMP_MARK in shard_name:
            raise StorageError(f"{self._where}: a shard name is letters, digits, '_', '-', '.' "
                               "and starts with a letter or digit")
        self.formats = tuple(formats)
        if not self.formats or len(set(self.formats)) != len(self.formats) \
                or not set(self.formats) <= set(FORMATS):
            raise StorageError(f"{self._where}: formats {list(self.formats)} must be a non-empty "
                               f"selection of {list(FORMATS)}")
        self.attrs = self._checked_attrs(attrs or {})
        self._neighbours = self.attrs.get(schema.NEIGHBOURS_KEY, schema.DEFAULT_NEIGHBOURS)
        if schema_version == schema.PLANS_VERSION or schema.NEIGHBOURS_KEY in self.attrs:
            from storage import plans  # imports the tokenizer: only for plans or a recorded rule

            if schema_version == schema.PLANS_VERSION:
                plans.check_tokenizer_version(self.attrs["tokenizer_version"], self._where)
            plans.neighbour_rule(self.attrs, self._where)
        if chunk_rows < 1:
            raise StorageError(f"{self._where}: chunk_rows must be positive, got {chunk_rows}")
        self._chunk_rows = chunk_rows
        self._final = shard_paths(dataset_dir, shard_name)
        token = f"{os.getpid()}-{secrets.token_hex(4)}"
        self._temporary = {fmt: path.with_name(f".{path.name}{TMP_MARK}{token}")
                           for fmt, path in self._final.items() if fmt in self.formats}
        for path in self._temporary.values():
            path.parent.mkdir(parents=True, exist_ok=True)

        self._instances: list[dict] = []
        self._sample_ptr = [0]
        self._sample_instance: list[int] = []
        self._sample_t: list[int] = []
        self._row_names = schema.STORED_ROW_ARRAYS[schema_version]
        self._plans: list = []  # v2: one storage.plans.Plan per instance
        self._pending: dict[str, list[np.ndarray]] = {name: [] for name in self._row_names}
        self._pending_rows = 0
        self._row_digests = {name: hashlib.sha256() for name in self._row_names}
        self._closed = False
        self._group = None
        self._tar = None
        if "zarr" in self.formats:
            self._group = zarr.open_group(self._temporary["zarr"], mode="w", zarr_format=3)
            self._zarr_rows = {
                name: self._group.create_array(
                    name, shape=(0,) + spec.row_shape, dtype=spec.dtype,
                    chunks=(chunk_rows,) + spec.row_shape, fill_value=0,
                    compressors=[_compressor(compression_level)])
                for name, spec in schema.ROW_ARRAYS.items() if name in self._row_names}
            self._compression_level = compression_level
        if "webdataset" in self.formats:
            self._tar = webdataset.TarWriter(str(self._temporary["webdataset"]), mtime=0)

    def _checked_attrs(self, attrs: dict) -> dict:
        clash = sorted(set(attrs) & set(RESERVED_ATTRS))
        if clash:
            raise StorageError(f"{self._where}: attrs may not set reserved keys {clash}")
        for key, kind in REQUIRED_ATTRS.items():
            if not isinstance(attrs.get(key), kind) or isinstance(attrs.get(key), bool):
                raise StorageError(f"{self._where}: attrs[{key!r}] must be a {kind.__name__}, "
                                   f"got {attrs.get(key)!r}")
        try:
            schema.canonical_json(attrs)
        except (TypeError, ValueError) as error:
            raise StorageError(f"{self._where}: attrs are not JSON-serialisable ({error})")
        return dict(attrs)

    # -- adding data ---------------------------------------------------------------------

    @property
    def num_samples(self) -> int:
        return len(self._sample_t)

    @property
    def num_agent_rows(self) -> int:
        return self._sample_ptr[-1]

    def add_instance(self, instance: dict) -> int:
        """Adds one row to the instance table; returns its index for add_sample."""
        self._check_tokens_taken("add_instance")
        return self._new_instance(instance)

    def _new_instance(self, instance: dict) -> int:
        self._instances.append(schema.normalize_instance(
            instance, f"{self._where} instance {len(self._instances)}"))
        return len(self._instances) - 1

    def _check_tokens_taken(self, method: str) -> None:
        self._check_open()
        if self.schema_version != 1:
            raise StorageError(f"{self._where}: a schema v{self.schema_version} shard stores "
                               f"plans, not token rows: use add_plan, not {method}")

    def add_plan(self, grid_obstacles: Any, starts: Any, goals: Any, moves: Any, action: Any,
                 keep: Any, instance: dict) -> int:
        """Adds one solved instance from its plan; returns its instance index.

        grid_obstacles bool [H, W]; starts, goals int [N, 2] (row, col); moves [T, N]: the
        executed action ids (agent a moves by moves[t, a] from step t to t + 1); action
        [T, N]: the labels (the expert's, equal to moves for expert data); keep: the rising
        steps that become samples. v1 stores their tokens, v2 the plan and their labels.
        """
        self._check_open()
        from storage import plans  # imports the tokenizer: only for plans

        where = f"{self._where} instance {len(self._instances)}"
        plans.check_tokenizer_version(self.attrs["tokenizer_version"], self._where)
        plan = plans.checked_plan(grid_obstacles, starts, goals, moves, where)
        action = np.asarray(action)
        if action.shape != plan.moves.shape:
            raise StorageError(f"{where}: action has shape {action.shape}, moves "
                               f"{plan.moves.shape}; both are [T, N]")
        keep = np.asarray(keep)
        if keep.ndim != 1 or (keep.size and (keep.dtype.kind not in "iu" or keep[0] < 0
                                             or keep[-1] >= plan.steps
                                             or (np.diff(keep) <= 0).any())):
            raise StorageError(f"{where}: keep must be rising distinct steps in "
                               f"0..{plan.steps - 1}, got {keep.tolist()[:8]}...")
        keep = keep.astype(np.int64)
        obs = adj = None
        if self.schema_version == 1 or self._tar is not None:
            try:
                obs, adj = plans.tokenize(plan, keep, self._neighbours)
            except ValueError as error:  # what the plan checks leave to the tokenizer
                raise StorageError(f"{where}: {error}") from None
            obs, adj = obs.reshape(-1, schema.NUM_TOKENS), adj.reshape(-1, schema.NUM_SLOTS)
        index = self._new_instance(instance)
        agents = len(plan.starts)
        try:
            if self._instances[index]["agents"] != agents:
                raise StorageError(f"{where}: instance says agents="
                                   f"{self._instances[index]['agents']} but the plan has {agents}")
            self._add_samples(obs, action[keep].reshape(-1), adj, [agents] * len(keep),
                              [index] * len(keep), keep.tolist())
        except StorageError:
            self._instances.pop()
            raise
        if self.schema_version == schema.PLANS_VERSION:
            self._plans.append(plan)
        return index

    def add_trajectory(self, obs: Any, action: Any, adj: Any, instance: dict) -> int:
        """Adds the T samples of one solved instance (obs [T,N,256], action [T,N],
        adj [T,N,13]) and its instance row; returns the instance index."""
        self._check_tokens_taken("add_trajectory")
        obs, action, adj = np.asarray(obs), np.asarray(action), np.asarray(adj)
        if obs.ndim != 3 or action.shape != obs.shape[:2] or adj.shape[:2] != obs.shape[:2]:
            raise StorageError(f"{self._where}: trajectory shapes obs {obs.shape}, action "
                               f"{action.shape}, adj {adj.shape} do not agree on [T, N]")
        steps, agents = obs.shape[:2]
        index = self._new_instance(instance)
        if self._instances[index]["agents"] != agents:
            self._instances.pop()
            raise StorageError(f"{self._where}: instance says agents="
                               f"{instance['agents']} but the trajectory has {agents}")
        try:
            self._add_samples(obs.reshape(-1, *obs.shape[2:]), action.reshape(-1),
                              adj.reshape(-1, *adj.shape[2:]), [agents] * steps,
                              [index] * steps, list(range(steps)))
        except StorageError:
            self._instances.pop()
            raise
        return index

    def add_sample(self, obs: Any, action: Any, adj: Any, instance_index: int, t: int) -> None:
        """Adds one sample: the n agent rows of step t of instance `instance_index`."""
        self._check_tokens_taken("add_sample")
        rows = len(np.asarray(action))
        self._add_samples(obs, action, adj, [rows], [instance_index], [t])

    def _add_samples(self, obs: Any, action: Any, adj: Any, counts: list[int],
                     instance_indices: list[int], steps: list[int]) -> None:
        """obs and adj are None for a v2 shard without webdataset: nothing needs its tokens."""
        first = self.num_samples
        where = f"{self._where} sample {first}"
        total = sum(counts)
        arrays = {name: schema.as_rows(name, values, total, where)
                  for name, values in (("obs", obs), ("action", action), ("adj", adj))
                  if values is not None}
        for index, t, n in zip(instance_indices, steps, counts):
            if not 0 <= index < len(self._instances):
                raise StorageError(f"{where}: instance index {index} not in the table "
                                   f"({len(self._instances)} instances)")
            if self._instances[index]["agents"] != n:
                raise StorageError(f"{where}: {n} agent rows but instance {index} has "
                                   f"{self._instances[index]['agents']} agents")
            if not 0 <= t <= np.iinfo(np.int16).max:
                raise StorageError(f"{where}: step t={t} outside 0..32767")
        problems = (schema.check_arrays(arrays["obs"], arrays["action"], arrays["adj"],
                                        np.concatenate([[0], np.cumsum(counts)]))
                    if "obs" in arrays else schema.check_actions(arrays["action"], "row"))
        if problems:
            raise StorageError(f"{where}: {problems[0]}")
        if self._tar is not None:
            self._write_records(arrays, counts, instance_indices, steps)
        for name in self._row_names:
            self._row_digests[name].update(arrays[name].data)
            self._pending[name].append(arrays[name])
        self._pending_rows += total
        self._sample_ptr.extend((self.num_agent_rows + np.cumsum(counts)).tolist())
        self._sample_instance.extend(instance_indices)
        self._sample_t.extend(steps)
        if self._group is not None and self._pending_rows >= self._chunk_rows:
            self._flush(whole_chunks_only=True)

    def _write_records(self, arrays: dict, counts: list[int], instance_indices: list[int],
                       steps: list[int]) -> None:
        start = 0
        for offset, (n, index, t) in enumerate(zip(counts, instance_indices, steps)):
            sample = self.num_samples + offset
            rows = slice(start, start + n)
            self._tar.write({
                "__key__": f"{sample:09d}",
                "obs.npy": arrays["obs"][rows], "action.npy": arrays["action"][rows],
                "adj.npy": arrays["adj"][rows],
                "meta.json": {"schema_version": self.schema_version, "shard": self.name,
                              "sample": sample, "instance_index": index, "t": t,
                              "instance": self._instances[index]},
            })
            start += n

    def _flush(self, whole_chunks_only: bool) -> None:
        """Appends buffered rows to the zarr arrays (whole chunks only while writing)."""
        keep = self._pending_rows % self._chunk_rows if whole_chunks_only else 0
        if self._pending_rows - keep == 0:
            return
        for name, parts in self._pending.items():
            rows = np.concatenate(parts)
            cut = len(rows) - keep
            self._zarr_rows[name].append(rows[:cut], axis=0)
            self._pending[name] = [rows[cut:]] if keep else []
        self._pending_rows = keep

    def _check_open(self) -> None:
        if self._closed:
            raise StorageError(f"{self._where}: writer is already closed")

    # -- finishing -----------------------------------------------------------------------

    def close(self) -> dict:
        """Finishes, checksums and renames the shard; returns its manifest entry."""
        self._check_open()
        self._closed = True
        try:
            sample_arrays = {
                "sample_ptr": np.asarray(self._sample_ptr, dtype=np.int64),
                "sample_instance": np.asarray(self._sample_instance, dtype=np.int32),
                "sample_t": np.asarray(self._sample_t, dtype=np.int16),
            }
            if self.schema_version == schema.PLANS_VERSION:
                from storage import plans

                sample_arrays.update(plans.plan_arrays(self._plans))
            sha = {name: digest.hexdigest() for name, digest in self._row_digests.items()}
            sha.update({name: schema.array_sha256(a) for name, a in sample_arrays.items()})
            sha[schema.INSTANCES_KEY] = schema.instances_sha256(self._instances)
            counts = {"samples": self.num_samples, "agent_rows": self.num_agent_rows,
                      "instances": len(self._instances)}
            if self._group is not None:
                self._finish_zarr(sample_arrays, counts, sha)
            if self._tar is not None:
                self._tar.close()
            entry = {"name": self.name, "schema_version": self.schema_version,
                     "formats": list(self.formats), **counts, "attrs": self.attrs,
                     "sha256": sha, "files": {}, "statistics": statistics(self._instances,
                                                                          sample_arrays)}
            for fmt, temporary in self._temporary.items():
                entry["files"][fmt] = {
                    "path": self._final[fmt].relative_to(self._final[fmt].parent.parent).as_posix(),
                    "bytes": path_bytes(temporary)}
            if self._tar is not None:
                entry["files"]["webdataset"]["sha256"] = file_sha256(self._temporary["webdataset"])
            for fmt, temporary in self._temporary.items():
                _replace(temporary, self._final[fmt])
            return entry
        except BaseException:
            self._discard()
            raise

    def _finish_zarr(self, whole_arrays: dict, counts: dict, sha: dict) -> None:
        """Row arrays flushed; the sample (and v2 plan) arrays written whole."""
        self._flush(whole_chunks_only=False)
        for name, array in whole_arrays.items():
            self._group.create_array(name, data=array,
                                     chunks=(max(1, min(len(array), 1 << 20)),) + array.shape[1:],
                                     compressors=[_compressor(self._compression_level)])
        self._group.attrs.update({
            "schema_version": self.schema_version, "shard": self.name,
            "package_version": package_version(), "counts": counts, "sha256": sha,
            "instances": schema.instance_columns(self._instances), **self.attrs})

    def abort(self) -> None:
        """Drops everything written so far; the dataset is as if this shard never started."""
        if not self._closed:
            self._closed = True
            self._discard()

    def _discard(self) -> None:
        if self._tar is not None:
            try:
                self._tar.close()
            except Exception:  # the tar is thrown away anyway
                pass
        for path in self._temporary.values():
            _remove(path)

    def __enter__(self) -> "ShardWriter":
        return self

    def __exit__(self, kind, value, traceback) -> None:
        """An exception aborts the shard; a clean exit closes it (entry in `.entry`)."""
        if kind is not None:
            self.abort()
        elif not self._closed:
            self.entry = self.close()


def statistics(instances: list[dict], sample_arrays: dict) -> dict[str, dict]:
    """Per map type: instances, samples, agent rows, optimal count and expert cost sums."""
    counts = np.diff(sample_arrays["sample_ptr"])
    samples_of = np.bincount(sample_arrays["sample_instance"], minlength=len(instances))
    rows_of = np.bincount(sample_arrays["sample_instance"], weights=counts,
                          minlength=len(instances))
    table: dict[str, dict] = {}
    for index, row in enumerate(instances):
        entry = table.setdefault(row["map_type"], {
            "instances": 0, "samples": 0, "agent_rows": 0, "optimal": 0, "agents": 0,
            "cost": 0, "lower_bound": 0, "solve_ms": 0.0})
        entry["instances"] += 1
        entry["samples"] += int(samples_of[index])
        entry["agent_rows"] += int(rows_of[index])
        entry["optimal"] += int(row["optimal"])
        for key in ("agents", "cost", "lower_bound", "solve_ms"):
            entry[key] += row[key]
    return table
