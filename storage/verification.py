"""verify(path): re-check every checksum and schema invariant of a dataset folder.

Reports, never raises, for bad data: each problem is one line naming the shard, the format
and what is wrong; `report.errors[0]` is the first broken shard and why.
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from storage import schema
from storage.manifest import Manifest, shard_split
from storage.schema import StorageError
from storage.shards import TarShard, ZarrShard

if TYPE_CHECKING:
    from storage.plans import PlanTable
from mapf.io_util import TMP_MARK
from storage.writer import WDS_DIR, ZARR_DIR, file_sha256


@dataclass
class VerifyReport:
    path: Path
    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    shards_checked: int = 0
    samples_checked: int = 0

    @property
    def ok(self) -> bool:
        return not self.errors

    @property
    def checked(self) -> str:
        """What was checked, e.g. "2 shards, 1,024 samples"."""
        return f"{plural(self.shards_checked, 'shard')}, {plural(self.samples_checked, 'sample')}"

    @property
    def verdict(self) -> str:
        return "OK" if self.ok else plural(len(self.errors), "error")

    def findings(self) -> list[str]:
        """One line per error, then one per warning."""
        return [f"error: {e}" for e in self.errors] + [f"warning: {w}" for w in self.warnings]

    def __str__(self) -> str:
        return "\n".join([f"{self.path}: {self.verdict} ({self.checked})", *self.findings()])


def plural(count: int, noun: str) -> str:
    """`count` and `noun`, made plural unless the count is one: "1 shard", "1,024 samples"."""
    return f"{count:,} {noun}" if count == 1 else f"{count:,} {noun}s"


def check_samples(arrays: dict[str, np.ndarray], instances: list[dict]) -> list[str]:
    """Sample-level invariants: instance index in the table, one row per agent, t >= 0."""
    index, steps = arrays["sample_instance"], arrays["sample_t"]
    counts = np.diff(arrays["sample_ptr"])
    if len(index) != len(counts) or len(steps) != len(counts):
        return [f"sample arrays disagree: {plural(len(counts), 'sample')} in sample_ptr, "
                f"{len(index)} in sample_instance, {len(steps)} in sample_t"]
    problems = []
    outside = (index < 0) | (index >= len(instances))
    if outside.any():
        bad = int(np.flatnonzero(outside)[0])
        problems.append(f"sample {bad}: instance {int(index[bad])} not in the table "
                        f"({plural(len(instances), 'instance')})")
        return problems
    agents = np.array([row["agents"] for row in instances], dtype=np.int64)
    wrong = counts != agents[index] if len(index) else np.zeros(0, bool)
    if wrong.any():
        bad = int(np.flatnonzero(wrong)[0])
        problems.append(f"sample {bad}: {plural(int(counts[bad]), 'row')} but instance "
                        f"{int(index[bad])} has {plural(int(agents[index[bad]]), 'agent')}")
    if (steps < 0).any():
        bad = int(np.flatnonzero(steps < 0)[0])
        problems.append(f"sample {bad}: step t={int(steps[bad])} is negative")
    return problems


def _plan_problems(arrays: dict[str, np.ndarray], instances: list[dict],
                   table: PlanTable) -> list[str]:
    """v2: the samples fit the plans, and every plan obeys its invariants."""
    from storage import plans

    problems = schema.check_pointer(arrays["sample_ptr"], len(arrays["action"]), "sample_ptr",
                                    "sample", strict=True)
    problems = problems or check_samples(arrays, instances)
    if problems:
        return problems
    late = arrays["sample_t"] >= table.steps[arrays["sample_instance"]]
    if late.any():
        bad = int(np.flatnonzero(late)[0])
        index = int(arrays["sample_instance"][bad])
        problems.append(f"sample {bad}: step t={int(arrays['sample_t'][bad])} but instance "
                        f"{index} has {plural(int(table.steps[index]), 'step')}")
    for i in range(len(table)):
        plan = table.plan(i)
        found = schema.check_actions(plan.moves.reshape(-1), "move") or plans.plan_problems(plan)
        problems += [f"instance {i}: {problem}" for problem in found]
    return problems


def _check_content(arrays: dict[str, np.ndarray], instances: list[dict] | None,
                   entry: dict, table: PlanTable | None = None) -> list[str]:
    """Checksums of the stored arrays, then every invariant of the rows (for v2: of the
    plans, then of the tokens regenerated from them, given `table`)."""
    problems = []
    stored = schema.STORED_ARRAYS[entry["schema_version"]]
    for name, array in arrays.items():
        if name in stored and schema.array_sha256(array) != entry["sha256"].get(name):
            problems.append(f"{name}: SHA-256 differs from the manifest's")
    if instances is not None and schema.instances_sha256(instances) != \
            entry["sha256"].get(schema.INSTANCES_KEY):
        problems.append("instance table: SHA-256 differs from the manifest's")
    if table is not None:
        problems += _plan_problems(arrays, instances, table)
        if problems:
            return problems
        arrays = dict(arrays)
        arrays["obs"], arrays["adj"] = table.tokens(arrays["sample_instance"], arrays["sample_t"])
    problems += schema.check_arrays(arrays["obs"], arrays["action"], arrays["adj"],
                                    arrays["sample_ptr"])
    if instances is not None and not problems:
        problems += check_samples(arrays, instances)
    return problems


def _verify_zarr(root: Path, entry: dict, manifest: Manifest) -> list[str]:
    shard = ZarrShard(root, entry)
    problems = []
    for key, expected in (("config_hash", manifest.config_hash),
                          ("tokenizer_version", entry["attrs"].get("tokenizer_version"))):
        if shard.attrs.get(key) != expected:
            problems.append(f"attribute {key}={shard.attrs.get(key)!r}, expected {expected!r}")
    rule = shard.attrs.get(schema.NEIGHBOURS_KEY, schema.DEFAULT_NEIGHBOURS)
    if rule != manifest.neighbours:  # the shard's tokens must be of the dataset's rule
        problems.append(f"attribute {schema.NEIGHBOURS_KEY}={rule!r}, the dataset's rule is {manifest.neighbours!r}")
    if shard.attrs.get("sha256") != entry["sha256"]:
        problems.append("SHA-256 attributes differ from the manifest's")
    try:
        arrays = {name: shard.arrays[name][:] for name in shard.arrays}
    except Exception as error:
        return problems + [f"cannot decode ({error})"]
    return problems + _check_content(arrays, shard.instances, entry, shard.plans)


def _verify_webdataset(root: Path, entry: dict) -> list[str]:
    shard = TarShard(root, entry)
    if file_sha256(shard.path) != entry["files"]["webdataset"].get("sha256"):
        return ["tar file SHA-256 differs from the manifest's"]
    rows: dict[str, list[np.ndarray]] = {name: [] for name in schema.ROW_ARRAYS}
    sample_instance, sample_t, instances = [], [], {}
    problems = []
    for sample, (obs, action, adj, meta) in enumerate(shard.read_samples(
            0, shard.num_samples, with_meta=True)):
        for name, array in (("obs", obs), ("action", action), ("adj", adj)):
            spec = schema.ARRAYS[name]
            if array.dtype != spec.dtype or array.shape[1:] != spec.row_shape:
                return [f"record {sample:09d}: {name}.npy is {array.dtype}{list(array.shape)}"]
            rows[name].append(array)
        expected = {"schema_version": entry["schema_version"], "shard": entry["name"],
                    "sample": sample}
        if any(meta.get(key) != value for key, value in expected.items()):
            problems.append(f"record {sample:09d}: meta.json says "
                            f"{ {key: meta.get(key) for key in expected} }, expected {expected}")
        index = meta.get("instance_index")
        row = schema.normalize_instance(meta.get("instance"), f"record {sample:09d}")
        if instances.setdefault(index, row) != row:
            problems.append(f"record {sample:09d}: instance {index} differs from an earlier record's")
        sample_instance.append(index)
        sample_t.append(meta.get("t"))
    counts = [len(a) for a in rows["action"]]
    arrays = {name: np.concatenate(parts) if parts else
              np.zeros((0,) + schema.ARRAYS[name].row_shape, schema.ARRAYS[name].dtype)
              for name, parts in rows.items()}
    arrays["sample_ptr"] = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    arrays["sample_instance"] = np.asarray(sample_instance, dtype=np.int32)
    arrays["sample_t"] = np.asarray(sample_t, dtype=np.int16)
    table = None  # only checkable when every instance has a sample in the tar
    if sorted(instances) == list(range(entry["instances"])):
        table = [instances[i] for i in range(entry["instances"])]
    return problems + _check_content(arrays, table, entry)


def _check_manifest(manifest: Manifest, report: VerifyReport) -> None:
    names = [entry["name"] for entry in manifest.shards]
    if len(set(names)) != len(names):
        report.errors.append(f"{manifest.path}: shard names repeat")
    for entry in manifest.shards:
        if entry.get("split") != shard_split(entry["name"], manifest.val_fraction):
            report.errors.append(f"shard {entry['name']!r}: split {entry.get('split')!r} "
                                 "breaks the manifest's split rule")
    recomputed = Manifest(manifest.dir, copy.deepcopy(manifest.data))
    recomputed._recompute()
    if recomputed.totals != manifest.totals:
        report.errors.append(f"{manifest.path}: totals {manifest.totals} disagree with its "
                             f"shards {recomputed.totals}")


def _check_leftovers(manifest: Manifest, report: VerifyReport) -> None:
    listed = {info["path"] for entry in manifest.shards for info in entry["files"].values()}
    for folder in (ZARR_DIR, WDS_DIR):
        directory = manifest.dir / folder
        if not directory.is_dir():
            continue
        for item in sorted(os.listdir(directory)):
            relative = f"{folder}/{item}"
            if TMP_MARK in item:
                report.warnings.append(f"{relative}: unfinished shard of a writer that was killed or "
                                       "is still running (ignored by readers; safe to delete when "
                                       "no run writes this dataset)")
            elif relative not in listed:
                report.warnings.append(f"{relative}: not in the manifest (ignored by readers)")


def verify(path: str | os.PathLike, shards: list[str] | None = None) -> VerifyReport:
    """Checks manifest, checksums and invariants of every shard in every format it has
    (or only of the named shards, e.g. to decide whether a finished shard can be kept)."""
    report = VerifyReport(Path(path))
    try:
        manifest = Manifest.load(path)
    except StorageError as error:
        report.errors.append(str(error))
        return report
    _check_manifest(manifest, report)
    _check_leftovers(manifest, report)
    entries = manifest.shards
    if shards is not None:
        known = {entry["name"] for entry in entries}
        report.errors += [f"shard {name!r}: not in the manifest" for name in shards
                          if name not in known]
        entries = [entry for entry in entries if entry["name"] in set(shards)]
    for entry in entries:
        for fmt in entry["formats"]:
            where = f"shard {entry['name']!r} ({fmt})"
            try:
                problems = (_verify_zarr(manifest.dir, entry, manifest) if fmt == "zarr"
                            else _verify_webdataset(manifest.dir, entry))
                report.errors += [f"{where}: {p}" for p in problems]
            except StorageError as error:
                message = str(error)
                report.errors.append(message if entry["name"] in message else f"{where}: {message}")
            except Exception as error:  # damaged data can make any decoder fail
                report.errors.append(f"{where}: unreadable ({type(error).__name__}: {error})")
        report.shards_checked += 1
        report.samples_checked += entry["samples"]
    return report
